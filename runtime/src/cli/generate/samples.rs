//! The samples of one `generate` call: made rigid and foot-locked as asked, written as they
//! come (or together), and run in parallel lanes.

use super::GenerateArgs;
use crate::cli::Failure;
use mofusion::engine::packs::Prepared;
use mofusion::io::npy;
use mofusion::{Generator, GeneratorOptions, Threaded};
use std::path::PathBuf;

/// The motions of one `generate` call as they come, each made rigid and foot-locked as asked,
/// then written: one file, NAME-i.ext for each sample, one `.npy` of all, or a robot trajectory.
pub(super) struct Samples<'a> {
    pub(super) a: &'a GenerateArgs,
    pub(super) skeleton: &'a mofusion::model::config::Skeleton,
    pub(super) lock: bool,
    pub(super) k: usize,
    /// the samples' positions and contacts, for one `.npy` of [K, frames, joints, 3]
    pub(super) all: Vec<f32>,
    pub(super) all_contacts: Vec<f32>,
    pub(super) last: Option<mofusion::Motion>,
}

impl Samples<'_> {
    fn write(&self, path: &std::path::Path, m: &mofusion::Motion) -> Result<(), Failure> {
        let bvh = mofusion::io::motion::BvhOptions { translations: !self.a.bvh_rigid };
        for w in mofusion::io::motion::write(path, m, self.skeleton, bvh).map_err(Failure::Run)? {
            if !self.a.quiet {
                eprintln!("warning: {w}");
            }
        }
        Ok(())
    }

    /// Sample `i` (seed + i).
    pub(super) fn keep(&mut self, i: usize, mut m: mofusion::Motion) -> Result<(), Failure> {
        if self.a.rigid {
            mofusion::generate::rigid_bones(&mut m, self.skeleton).map_err(Failure::Run)?;
        }
        if self.lock {
            mofusion::generate::lock_feet(&mut m, self.skeleton)
                .map_err(|e| Failure::Run(format!("foot lock: {e}")))?;
        }
        if self.k > 1 {
            if is_npy(&self.a.output) {
                self.all.extend_from_slice(&m.positions);
                self.all_contacts.extend_from_slice(&m.contacts);
            } else {
                self.write(&numbered(&self.a.output, i), &m)?;
            }
        }
        self.last = Some(m);
        Ok(())
    }

    /// What is left to write; the last motion, and the trajectory's line for a robot.
    pub(super) fn finish(
        mut self,
        robot: Option<&(mofusion::robot::Robot, mofusion::robot::Mapping)>,
    ) -> Result<(mofusion::Motion, String), Failure> {
        let motion = self.last.take().expect("at least one sample");
        let a = self.a;
        if let Some((robot, mapping)) = robot {
            let line = crate::cli::retarget::write_trajectory(
                robot,
                mapping,
                self.skeleton,
                &motion,
                a.rate,
                false,
                &a.output,
                None,
                None,
            )?;
            return Ok((motion, line));
        }
        if self.k == 1 {
            self.write(&a.output, &motion)?;
        } else if is_npy(&a.output) {
            write_samples(&a.output, &motion, self.k, &self.all, &self.all_contacts)?;
        }
        Ok((motion, String::new()))
    }
}

/// K samples into one `.npy` of `[K, frames, joints, 3]` (and their contacts beside it).
fn write_samples(
    path: &std::path::Path,
    m: &mofusion::Motion,
    k: usize,
    all: &[f32],
    contacts: &[f32],
) -> Result<(), Failure> {
    if !m.contact_joints.is_empty() {
        let side = mofusion::io::motion::contacts_path(path);
        npy::write(&side, &[k, m.frames, m.contact_joints.len()], contacts)
            .map_err(|e| Failure::Run(format!("cannot write {}: {e}", side.display())))?;
    }
    npy::write(path, &[k, m.frames, m.joints, 3], all)
        .map_err(|e| Failure::Run(format!("cannot write {}: {e}", path.display())))
}

fn is_npy(p: &std::path::Path) -> bool {
    p.extension().and_then(|e| e.to_str()).is_some_and(|e| e.eq_ignore_ascii_case("npy"))
}

/// `walk.json` → `walk-3.json`.
fn numbered(p: &std::path::Path, i: usize) -> PathBuf {
    let stem = p.file_stem().and_then(|s| s.to_str()).unwrap_or("motion");
    let ext = p.extension().and_then(|e| e.to_str()).unwrap_or("");
    p.with_file_name(format!("{stem}-{i}.{ext}"))
}

/// Samples `seed … seed + k − 1` of `req`, `lanes` at a time, each lane a one-thread generator
/// with `compute`'s kernels; results in sample order.
pub(super) fn samples_in_parallel(
    model: &mofusion::Model,
    compute: &Threaded,
    options: GeneratorOptions,
    req: &mofusion::Request,
    seed: u64,
    k: usize,
    lanes: usize,
    bar: &mut crate::cli::progress::Bar,
) -> Vec<Result<mofusion::Motion, String>> {
    use std::sync::atomic::{AtomicUsize, Ordering};
    use std::sync::Mutex;
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let results: Vec<Mutex<Option<Result<mofusion::Motion, String>>>> = (0..k).map(|_| Mutex::new(None)).collect();
    // the lanes share one copy of the packed weights
    let packs = mofusion::generate::packs_for(model, compute.isa());
    std::thread::scope(|s| {
        for _ in 0..lanes {
            s.spawn(|| {
                let one = Threaded::with_isa(1, compute.isa()).expect("the same CPU");
                let backend = Prepared { threaded: &one, packs: &packs };
                let mut g = Generator::new(model, &backend, options).map_err(|e| e.to_string());
                loop {
                    let i = next.fetch_add(1, Ordering::SeqCst);
                    if i >= k {
                        break;
                    }
                    let mut r = *req;
                    r.seed = seed.wrapping_add(i as u64);
                    let m = match &mut g {
                        Ok(g) => g.generate(&r).map_err(|e| e.to_string()),
                        Err(e) => Err(e.clone()),
                    };
                    *results[i].lock().unwrap_or_else(|e| e.into_inner()) = Some(m);
                    done.fetch_add(1, Ordering::SeqCst);
                }
            });
        }
        while done.load(Ordering::SeqCst) < k {
            let d = done.load(Ordering::SeqCst);
            bar.sample(d, k);
            bar.update(mofusion::Progress { window: 0, windows: 1, step: 0, steps: 1 });
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
    });
    results.into_iter().map(|r| r.into_inner().unwrap_or_else(|e| e.into_inner()).expect("every sample ran")).collect()
}
