//! `mofusion generate`: one request from the command line to a motion file.

use super::Failure;
use clap::Args;
use mofusion::io::{audio, npy};
use mofusion::{Condition, Generator, GeneratorOptions, KnownMotion, Model, Request, Threaded};
use mofusion_core::{Method, Spacing};
use std::path::PathBuf;
use std::time::Instant;

/// `--spacing`: the names of [`Spacing::as_str`].
fn spacing(name: &str) -> Result<Spacing, String> {
    Spacing::parse(name).ok_or_else(|| {
        let names: Vec<&str> = Spacing::ALL.iter().map(|s| s.as_str()).collect();
        format!("`{name}` is not one of {}", names.join(", "))
    })
}

#[derive(Args, Debug)]
#[command(
    allow_negative_numbers = true,
    after_help = "Examples:\n  mofusion generate --prompt \"a person walks happily\" --seconds 4 --steps 20 -o walk.npy\n  mofusion generate --prompt \"a person bows sadly\" --seconds 3 -o bow.bvh\n  mofusion generate MODEL --music song.mp3 --guidance 2.5 -o dance.json\n  mofusion generate --known walk.npy --forecast 30 --seconds 4 -o continued.csv"
)]
pub struct GenerateArgs {
    /// A model file (default: the shipped model, `models/bandai-text-int8.safetensors`).
    model: Option<String>,
    /// Where to write the motion, metres, y up, by extension: `.npy` (float32 [frames, joints,
    /// 3]), `.json`, `.csv` (frame, joint, x, y, z) or `.bvh` (rotations solved from the
    /// positions on the model's rest skeleton). A model with contact channels also writes
    /// NAME.contacts.npy beside it (float32 [frames, contact joints]; above 0.5: planted).
    #[arg(short, long)]
    output: PathBuf,
    /// Length in seconds (at the model's fps).
    #[arg(long, conflicts_with = "frames")]
    seconds: Option<f64>,
    /// Length in frames.
    #[arg(long)]
    frames: Option<usize>,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// DDIM steps (ignored with --ddpm; default: the model file's recommended sampler, else 20).
    #[arg(long)]
    steps: Option<u32>,
    /// DDIM η: 0 deterministic, 1 DDPM-like (default: the model's recommendation, else 0).
    #[arg(long)]
    eta: Option<f32>,
    /// DDIM timestep spacing: linspace, leading or trailing.
    #[arg(long, value_parser = spacing, default_value = "trailing")]
    spacing: Spacing,
    /// Ancestral DDPM over all T steps instead of DDIM.
    #[arg(long)]
    ddpm: bool,
    /// Hold each foot still where it is planted (the model's predicted contacts, else contacts
    /// detected on the motion), by IK on the leg blended over 5 frames. On by default for
    /// `.bvh`; `--foot-lock` turns it on for the other formats.
    #[arg(long, conflicts_with = "no_foot_lock")]
    foot_lock: bool,
    /// Write the motion as the model made it, feet unlocked (also for `.bvh`).
    #[arg(long)]
    no_foot_lock: bool,
    /// Give every bone the skeleton's rest length, keeping its direction (the model predicts
    /// joints one by one, so its bones stretch by millimetres to centimetres). Before the foot
    /// lock. A `.bvh` is rigid by construction; this makes `.npy` and `.json` positions so.
    #[arg(long)]
    rigid: bool,
    /// Classifier-free guidance weight (default: the model's recommendation, else 1: none; 1
    /// without a condition).
    #[arg(long)]
    guidance: Option<f32>,
    /// Conditioning features, float32 `.npy` [tokens, features]: log-mel frames for an audio
    /// model, text-encoder token features for a text model.
    #[arg(long, conflicts_with = "music")]
    condition: Option<PathBuf>,
    /// A prompt of the model file's prompt bank (`mofusion-export prompt-bank`), for a text model.
    #[arg(long, conflicts_with_all = ["condition", "text"])]
    prompt: Option<String>,
    /// Text to encode on the device with --text-encoder, for a text model.
    #[arg(long, requires = "text_encoder", conflicts_with = "condition")]
    text: Option<String>,
    /// A text-encoder file (`mofusion-export text-encoder … --vocab`).
    #[arg(long)]
    text_encoder: Option<PathBuf>,
    /// Music for an audio model (WAV, FLAC, OGG/Vorbis, MP3): decoded, resampled and turned
    /// into log-mel frames on the device. Without a length, the motion lasts as long as it.
    #[arg(long)]
    music: Option<PathBuf>,
    /// Known motion, float32 `.npy` [frames, joints, 3] in metres or a `.bvh` with the model's
    /// joint names, with --forecast, --keyframes or --joints saying which parts are held.
    #[arg(long)]
    known: Option<PathBuf>,
    /// Hold the first N frames of --known (forecasting from a seed motion).
    #[arg(long, requires = "known")]
    forecast: Option<usize>,
    /// Hold these frames of --known (in-betweening), e.g. 0,60,119.
    #[arg(long, requires = "known", value_delimiter = ',')]
    keyframes: Vec<usize>,
    /// Hold these joints of --known in every frame (include the root, joint 0).
    #[arg(long, requires = "known", value_delimiter = ',')]
    joints: Vec<usize>,
    /// Units of a BVH --known: auto (cm when bones are longer than 2 units), m or cm.
    #[arg(long, value_parser = super::units, default_value = "auto")]
    bvh_units: mofusion::io::bvh::Units,
    /// A `.bvh` output with rotations only (rest bone lengths; the file then gives the
    /// positions back only to within the motion's bone-length variation).
    #[arg(long)]
    bvh_rigid: bool,
    /// Threads (default: MOFUSION_THREADS, else one per core).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=256))]
    threads: Option<u32>,
    /// Print nothing on stderr.
    #[arg(long, short)]
    quiet: bool,
    /// Print the summary (frames, seconds of motion, wall time, real-time factor) as JSON.
    #[arg(long)]
    json: bool,
    /// K motions from seeds seed … seed+K−1: one `.npy` of [K, frames, joints, 3], or
    /// NAME-0.ext … NAME-(K−1).ext for .json and .csv.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=10_000))]
    samples: u32,
    /// Retarget to a robot (`g1`, `h1` or a URDF) and write its joint trajectory to -o
    /// (`.csv`, `.npy`, `.json`; as `mofusion retarget`, feet locked unless --no-foot-lock).
    #[arg(long)]
    robot: Option<String>,
    /// The mapping of the model's joints to the robot's bodies (built in for g1 and h1).
    #[arg(long, requires = "robot")]
    robot_map: Option<PathBuf>,
    /// The robot's control rate, frames per second.
    #[arg(long, requires = "robot", default_value_t = 50.0)]
    rate: f64,
}

pub fn run(a: GenerateArgs) -> Result<String, Failure> {
    let path = match &a.model {
        Some(m) => PathBuf::from(m),
        None => super::default_model::find()?,
    };
    mofusion::io::motion::check_output(&a.output)?;
    let model = Model::load(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    let fps = model.core_config().fps;
    let music = music_of(&a, &model)?;
    let frames = length(&a, music.as_ref(), fps)?;
    let advice = model.config.sampler();
    let mut req = Request::new(frames);
    req.seed = a.seed;
    req.guidance = a.guidance.unwrap_or(advice.guidance);
    let (steps, eta) = (a.steps.unwrap_or(advice.steps), a.eta.unwrap_or(advice.eta));
    req.method = if a.ddpm { Method::Ddpm } else { Method::Ddim { steps, eta, spacing: a.spacing } };
    let file = a.condition.as_ref().map(|p| npy::read(p)).transpose().map_err(|e| e.to_string())?;
    let mut computed = vec![];
    req.condition = condition(&a, &model, music.as_ref(), file.as_ref(), &mut computed, &mut req.guidance)?;
    let joints = model.core_config().joints();
    let skeleton = &model.config.file.skeleton;
    let (known, mask) = known_parts(&a, skeleton, fps, frames, joints)?.unzip();
    if let (Some(positions), Some(mask)) = (&known, &mask) {
        req.known = Some(KnownMotion { positions, mask });
    }
    // memory for this request, not for the model's longest window: a motion shorter than the
    // window is one window of its own (padded) length either way, so the bits are the same
    let multiple = model.core_config().frame_multiple();
    let window = (frames < model.config.file.window_frames).then(|| frames.div_ceil(multiple) * multiple);
    let options = GeneratorOptions { guidance: req.guidance != 1.0, window_frames: window, ..Default::default() };
    let threads;
    let compute: &Threaded = match a.threads {
        Some(n) => {
            threads = Threaded::new(n as usize);
            &threads
        }
        None => Threaded::global(),
    };
    let mut generator = Generator::new(&model, compute, options).map_err(|e| e.to_string())?;
    let k = a.samples as usize;
    let is_bvh = a.output.extension().is_some_and(|e| e.eq_ignore_ascii_case("bvh"));
    let robot = match &a.robot {
        Some(r) if k > 1 || is_bvh => {
            return Err(format!("--robot {r}: one motion, written as .csv, .npy or .json").into());
        }
        Some(r) => Some(super::retarget::robot_and_mapping(r, a.robot_map.as_deref())?),
        None => None,
    };
    let lock = a.foot_lock || ((is_bvh || robot.is_some()) && !a.no_foot_lock);
    let mut out = Samples { a: &a, skeleton, lock, k, all: Vec::new(), all_contacts: Vec::new(), last: None };
    let start = Instant::now();
    let mut bar = super::progress::Bar::new(!a.quiet);
    let lanes = compute.threads().min(k);
    if lanes > 1 {
        // samples side by side, one per thread, each on a one-thread generator: the same
        // bits as one after another (results never depend on the thread count)
        let results = samples_in_parallel(&model, compute, options, &req, a.seed, k, lanes, &mut bar);
        for (i, m) in results.into_iter().enumerate() {
            let m = m.inspect_err(|_| bar.finish())?;
            out.keep(i, m)?;
        }
    } else {
        for i in 0..k {
            req.seed = a.seed.wrapping_add(i as u64);
            bar.sample(i, k);
            let m = generator.generate_with(&req, &mut |p| bar.update(p)).map_err(|e| {
                bar.finish();
                e.to_string()
            })?;
            out.keep(i, m)?;
        }
    }
    bar.finish();
    let seconds = start.elapsed().as_secs_f64();
    let motion = out.finish(robot.as_ref())?;
    Ok(format!("{}{}", summary(&a, &motion.0, k, fps, seconds), motion.1))
}

/// The motions of one `generate` call as they come, each made rigid and foot-locked as asked,
/// then written: one file, NAME-i.ext for each sample, one `.npy` of all, or a robot trajectory.
struct Samples<'a> {
    a: &'a GenerateArgs,
    skeleton: &'a mofusion::model::config::Skeleton,
    lock: bool,
    k: usize,
    /// the samples' positions and contacts, for one `.npy` of [K, frames, joints, 3]
    all: Vec<f32>,
    all_contacts: Vec<f32>,
    last: Option<mofusion::Motion>,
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
    fn keep(&mut self, i: usize, mut m: mofusion::Motion) -> Result<(), Failure> {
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
    fn finish(
        mut self,
        robot: Option<&(mofusion::robot::Robot, mofusion::robot::Mapping)>,
    ) -> Result<(mofusion::Motion, String), Failure> {
        let motion = self.last.take().expect("at least one sample");
        let a = self.a;
        if let Some((robot, mapping)) = robot {
            let line = super::retarget::write_trajectory(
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

/// The request's condition: `--condition`'s array, the music's log-mel, a prompt of the bank,
/// `--text` through `--text-encoder` (its features into `computed`), or for a text model given
/// none of these the null condition condition dropout trained (zero features in `computed`;
/// every token embeds alike, so one token stands for any number), which takes guidance 1.
fn condition<'a>(
    a: &GenerateArgs,
    model: &'a Model,
    music: Option<&'a Music>,
    file: Option<&'a (Vec<usize>, Vec<f32>)>,
    computed: &'a mut Vec<f32>,
    guidance: &mut f32,
) -> Result<Condition<'a>, Failure> {
    let kind = model.core_config().conditioning.kind;
    let mut condition = Condition::None;
    if let Some((shape, values)) = file {
        if shape.len() != 2 {
            return Err(format!("--condition: shape {shape:?}, expected [tokens, features]").into());
        }
        condition = match kind {
            mofusion_core::Conditioning::Audio => Condition::Audio { mel: values, tokens: shape[0] },
            mofusion_core::Conditioning::Text => Condition::Text { features: values, tokens: shape[0], mask: None },
            mofusion_core::Conditioning::None => return Err("--condition: this model has no conditioning".into()),
        };
    }
    if let Some((mel, tokens, _)) = music {
        condition = Condition::Audio { mel, tokens: *tokens };
    }
    match (&a.prompt, &a.text, &a.text_encoder) {
        (Some(name), _, _) => {
            let (features, tokens) = model.prompt(name).map_err(|e| e.to_string())?;
            condition = Condition::Text { features, tokens, mask: None };
        }
        (None, Some(text), Some(path)) => {
            let enc =
                mofusion::model::text_encoder::TextModel::load(path).map_err(|e| format!("{}: {e}", path.display()))?;
            let (f, tokens, cut) = enc.encode_text(mofusion::Threaded::global(), text).map_err(|e| e.to_string())?;
            if cut {
                eprintln!("warning: the text was cut at the encoder's {} tokens", enc.core_config().max_positions);
            }
            *computed = f;
            condition = Condition::Text { features: computed, tokens, mask: None };
        }
        _ if file.is_none() && kind == mofusion_core::Conditioning::Text => {
            if a.guidance.is_some_and(|g| g != 1.0) {
                return Err("--guidance needs a condition (--prompt, --text or --condition)".into());
            }
            *guidance = 1.0;
            computed.resize(model.core_config().conditioning.input_dim, 0.0);
            condition = Condition::Text { features: computed, tokens: 1, mask: None };
            if !a.quiet {
                eprintln!("no prompt: sampling the unconditional model (the null condition)");
            }
        }
        _ => {}
    }
    Ok(condition)
}

/// Log-mel frames `[tokens, n_mels]`, their count and the music's length in seconds.
type Music = (Vec<f32>, usize, f64);

/// Known positions `[frames, joints, 3]` and their mask `[frames, joints]`.
type Known = (Vec<f32>, Vec<bool>);

/// The music of `--music`, as log-mel frames, their count and its length in seconds.
fn music_of(a: &GenerateArgs, model: &Model) -> Result<Option<Music>, Failure> {
    let Some(p) = &a.music else { return Ok(None) };
    if model.core_config().conditioning.kind != mofusion_core::Conditioning::Audio {
        return Err("--music: this model is not conditioned on audio".into());
    }
    let audio = audio::decode_file(p).map_err(|e| format!("{}: {e}", p.display()))?;
    let seconds = audio.samples.len() as f64 / audio.sample_rate as f64;
    let (mel, tokens) =
        audio::log_mel(&audio, model.core_config().audio).map_err(|e| format!("{}: {e}", p.display()))?;
    Ok(Some((mel, tokens, seconds)))
}

/// Frames of the request: `--frames`, `--seconds`, or the music's length.
fn length(a: &GenerateArgs, music: Option<&Music>, fps: f64) -> Result<usize, Failure> {
    Ok(match (a.frames, a.seconds, music) {
        (Some(f), _, _) => f,
        (None, Some(s), _) if s.is_finite() && s > 0.0 => Request::frames_for(s, fps),
        (None, Some(s), _) => return Err(format!("--seconds {s}: must be a positive number").into()),
        (None, None, Some((_, _, seconds))) => ((seconds * fps).floor() as usize).max(1),
        (None, None, None) => return Err("give the length with --seconds or --frames".into()),
    })
}

/// `--known` and the mask its `--forecast`, `--keyframes` or `--joints` make, every index
/// checked against the motion.
fn known_parts(
    a: &GenerateArgs,
    skeleton: &mofusion::model::config::Skeleton,
    fps: f64,
    frames: usize,
    joints: usize,
) -> Result<Option<Known>, Failure> {
    let Some(path) = &a.known else { return Ok(None) };
    let positions =
        mofusion::io::motion::read(path, skeleton, fps, a.bvh_units).map_err(|e| format!("--known: {e}"))?;
    if positions.len() != frames * joints * 3 {
        return Err(format!(
            "--known: {} frames, the motion is {frames} (give --frames {} or a matching --seconds)",
            positions.len() / (joints * 3),
            positions.len() / (joints * 3)
        )
        .into());
    }
    if let Some(&f) = a.keyframes.iter().find(|&&f| f >= frames) {
        return Err(format!("--keyframes {f}: the motion has frames 0..{frames} ({frames} frames)").into());
    }
    if let Some(&j) = a.joints.iter().find(|&&j| j >= joints) {
        return Err(format!("--joints {j}: the model has joints 0..{joints} ({joints} joints)").into());
    }
    if let Some(n) = a.forecast.filter(|&n| n > frames) {
        return Err(format!("--forecast {n}: more seed frames than the motion's {frames}").into());
    }
    let mask = match (a.forecast, a.keyframes.is_empty(), a.joints.is_empty()) {
        (Some(k), true, true) => KnownMotion::forecast_mask(frames, joints, k),
        (None, false, true) => KnownMotion::inbetween_mask(frames, joints, &a.keyframes),
        (None, true, false) => KnownMotion::joint_mask(frames, joints, &a.joints),
        _ => return Err("--known takes exactly one of --forecast, --keyframes, --joints".into()),
    };
    Ok(Some((positions, mask)))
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

/// What `generate` prints: the output, its length and the real-time factor (or as JSON).
fn summary(a: &GenerateArgs, motion: &mofusion::Motion, k: usize, fps: f64, seconds: f64) -> String {
    let motion_seconds = k as f64 * motion.frames as f64 / fps;
    let rtf = motion_seconds / seconds.max(1e-9);
    if a.json {
        let summary = serde_json::json!({
            "output": a.output.display().to_string(),
            "samples": a.samples,
            "frames": motion.frames,
            "joints": motion.joints,
            "fps": fps,
            "seconds_of_motion": motion_seconds,
            "wall_seconds": seconds,
            "real_time_factor": rtf,
        });
        return format!("{summary}\n");
    }
    let samples = if k > 1 { format!("{k} samples × ") } else { String::new() };
    format!(
        "{}: {samples}{} frames ({motion_seconds:.2} s at {fps} fps), {} joints, in {seconds:.2} s ({rtf:.1}× real time)\n",
        a.output.display(),
        motion.frames,
        motion.joints,
    )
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
fn samples_in_parallel(
    model: &mofusion::Model,
    compute: &Threaded,
    options: GeneratorOptions,
    req: &mofusion::Request,
    seed: u64,
    k: usize,
    lanes: usize,
    bar: &mut super::progress::Bar,
) -> Vec<Result<mofusion::Motion, String>> {
    use std::sync::atomic::{AtomicUsize, Ordering};
    use std::sync::Mutex;
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let results: Vec<Mutex<Option<Result<mofusion::Motion, String>>>> = (0..k).map(|_| Mutex::new(None)).collect();
    std::thread::scope(|s| {
        for _ in 0..lanes {
            s.spawn(|| {
                let one = Threaded::with_isa(1, compute.isa()).expect("the same CPU");
                let mut g = Generator::new(model, &one, options).map_err(|e| e.to_string());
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
