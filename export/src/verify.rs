//! `verify`: a model file against reference vectors of the PyTorch reference run on the
//! original checkpoint. Every layer and ε̂ by NMSE (judged), max-abs and cosine; the data
//! statistics (judged: a swapped mean and std fail); then a DDIM-20 generation with the same
//! noise, by mean per-joint position error (judged relative to the motion's spread).

use crate::convert::WeightType;
use crate::tolerance::{for_weight_type, WeightTolerance};
use crate::vectors::Vectors;
use mofusion_core::diffusion::{sample, Method, NoTrace, Sampling};
use mofusion_core::motion::decode;
use mofusion_core::plan::Workspace;
use mofusion_core::{Context, Plan, Probe, Rng, Spacing};
use mofusion_runtime::{Model, Threaded};
use std::collections::BTreeMap;
use std::fmt::Write;
use std::path::Path;

/// The weight type a model file was written with (from its tensors' data types).
pub fn weight_type_of(model: &Model) -> WeightType {
    let has = |d: &str| model.tensors().values().any(|t| t.dtype == d);
    if has("I8") {
        WeightType::Int8
    } else if has("F16") {
        WeightType::F16
    } else {
        WeightType::F32
    }
}

#[derive(Clone, Debug)]
pub struct Row {
    pub name: String,
    pub nmse: f64,
    pub max_abs: f64,
    pub cosine: f64,
}

/// Why a model could not be compared with its reference.
#[derive(Debug)]
pub enum VerifyError {
    /// The reference file cannot be read or is not a reference vector file.
    Reference(String),
    /// The model and the reference disagree on a shape (`what` has `got` values, `want` expected).
    Shape { what: String, got: usize, want: usize },
    /// The model refused the reference's input.
    Run(mofusion_core::Error),
}

impl std::fmt::Display for VerifyError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            VerifyError::Reference(e) => write!(f, "reference: {e}"),
            VerifyError::Shape { what, got, want } => {
                write!(f, "{what}: the model gives {got} values, the reference has {want}")
            }
            VerifyError::Run(e) => write!(f, "running the model on the reference input: {e}"),
        }
    }
}

impl std::error::Error for VerifyError {}

impl From<mofusion_core::Error> for VerifyError {
    fn from(e: mofusion_core::Error) -> Self {
        VerifyError::Run(e)
    }
}

fn compare(name: &str, got: &[f32], want: &[f32]) -> Result<Row, VerifyError> {
    if got.len() != want.len() {
        return Err(VerifyError::Shape { what: name.to_string(), got: got.len(), want: want.len() });
    }
    let (mut num, mut den, mut dot, mut gg, mut max) = (0.0f64, 0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for (&a, &b) in got.iter().zip(want) {
        let (a, b) = (a as f64, b as f64);
        num += (a - b) * (a - b);
        den += b * b;
        dot += a * b;
        gg += a * a;
        max = max.max((a - b).abs());
    }
    let nmse = if den == 0.0 { num } else { num / den };
    let cosine = if den == 0.0 || gg == 0.0 { 1.0 } else { dot / (den.sqrt() * gg.sqrt()) };
    Ok(Row { name: name.to_string(), nmse, max_abs: max, cosine })
}

/// A DDIM-20 generation against the reference's, same noise.
#[derive(Clone, Copy, Debug)]
pub struct MotionCheck {
    /// Mean per-joint position error, millimetres.
    pub mpjpe_mm: f64,
    /// The reference motion's spread: RMS distance of its joints from their mean, millimetres.
    pub spread_mm: f64,
}

impl MotionCheck {
    pub fn relative(&self) -> f64 {
        if self.spread_mm > 0.0 {
            self.mpjpe_mm / self.spread_mm
        } else {
            self.mpjpe_mm
        }
    }
}

pub struct Report {
    pub weight_type: WeightType,
    pub tolerance: WeightTolerance,
    pub layers: Vec<Row>,
    pub eps: Row,
    /// The model's `stats.mean` and `stats.std` against the checkpoint's: the largest
    /// difference of each (when the vectors hold them).
    pub stats: Option<(f64, f64)>,
    pub motion: Option<MotionCheck>,
}

impl Report {
    fn layer_ok(&self, r: &Row) -> bool {
        r.nmse <= self.tolerance.layers.nmse && r.nmse.is_finite()
    }

    /// Statistics equal to the checkpoint's (to f32 rounding of what was written).
    fn stats_ok(&self) -> bool {
        self.stats.is_some_and(|(m, s)| m <= 1e-6 && s <= 1e-6)
    }

    fn motion_ok(&self) -> bool {
        self.motion.is_some_and(|m| m.relative() <= self.tolerance.motion && m.mpjpe_mm.is_finite())
    }

    /// Every layer and ε̂ within the weight type's NMSE, the statistics equal, the motion
    /// within its bound. A reference without statistics or motion fails: it cannot prove them.
    pub fn pass(&self) -> bool {
        self.layers.iter().chain(std::iter::once(&self.eps)).all(|r| self.layer_ok(r))
            && self.stats_ok()
            && self.motion_ok()
    }

    pub fn table(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(s, "{:<18} {:>12} {:>12} {:>12}", "layer", "NMSE", "max-abs", "cosine");
        for r in self.layers.iter().chain(std::iter::once(&self.eps)) {
            let flag = if self.layer_ok(r) { "" } else { "  over the bound" };
            let _ = writeln!(s, "{:<18} {:>12.3e} {:>12.3e} {:>12.9}{flag}", r.name, r.nmse, r.max_abs, r.cosine);
        }
        let t = &self.tolerance;
        match self.stats {
            Some((m, sd)) => {
                let _ =
                    writeln!(s, "stats.mean / stats.std vs the checkpoint's: max-abs {m:.3e} / {sd:.3e} (bound 1e-6)");
            }
            None => {
                let _ = writeln!(s, "stats: the reference holds none (write it with dump_reference.py --checkpoint)");
            }
        }
        match self.motion {
            Some(m) => {
                let _ = writeln!(
                    s,
                    "DDIM-20 motion vs PyTorch, same noise: MPJPE {:.4} mm = {:.2e} of its spread {:.1} mm (bound {:.0e})",
                    m.mpjpe_mm,
                    m.relative(),
                    m.spread_mm,
                    t.motion
                );
            }
            None => {
                let _ = writeln!(s, "motion: the reference holds no DDIM-20 motion");
            }
        }
        let verdict = if self.pass() { "PASS" } else { "FAIL" };
        let worst = self.layers.iter().chain(std::iter::once(&self.eps)).map(|r| r.nmse).fold(0.0, f64::max);
        let _ = writeln!(
            s,
            "{verdict}: worst NMSE {worst:.3e} (ε̂ {:.3e}) against the {} bound {:.0e} ({})",
            self.eps.nmse,
            self.weight_type.as_str(),
            t.layers.nmse,
            t.layers.name
        );
        s
    }
}

/// A probe that keeps every layer's output by name.
#[derive(Default)]
pub struct Collect(pub BTreeMap<String, Vec<f32>>);

impl Probe for Collect {
    fn layer(&mut self, name: &str, output: &[f32]) {
        self.0.insert(name.to_string(), output.to_vec());
    }
}

/// The reference's timestep: one whole number in `0..steps` (NaN once became 0 and 1e30
/// became 4294967295, and the run ended in a bare FAIL).
fn timestep_of(t: &[f32], steps: u32) -> Result<u32, String> {
    match t {
        [v] if v.fract() == 0.0 && *v >= 0.0 && *v < steps as f32 => Ok(*v as u32),
        [v] => Err(format!("input.t is {v}: a timestep is a whole number in 0..{steps}")),
        _ => Err(format!("input.t holds {} values: a timestep is one number", t.len())),
    }
}

/// The most frames or tokens a reference case may hold: the longest window a model file takes.
const MAX_ROWS: usize = 100_000;

/// The rows of a reference tensor that must be `[rows, width]` with its values all there (its
/// shape alone once asked for 2.2 PB: `[2^40, 0]`), at most [`MAX_ROWS`].
fn rows_of(v: &Vectors, name: &str, values: usize, width: usize) -> Result<usize, String> {
    let shape = v.shape(name);
    match shape[..] {
        [rows, w] if w == width && rows.checked_mul(w) == Some(values) && (1..=MAX_ROWS).contains(&rows) => Ok(rows),
        _ => Err(format!(
            "{name} has shape {shape:?}: the model needs [rows, {width}] with 1 to {MAX_ROWS} rows, all stored"
        )),
    }
}

/// Run `model` on the vectors at `path` and compare.
pub fn verify(model: &Model, path: &Path) -> Result<Report, VerifyError> {
    let v = Vectors::read(path).map_err(VerifyError::Reference)?;
    let need = |n: &str| {
        v.try_get(n).ok_or_else(|| {
            VerifyError::Reference(format!("{}: no tensor `{n}` (not a reference vector file?)", path.display()))
        })
    };
    let cfg = model.core_config();
    let x_t = need("input.x_t")?;
    let frames = rows_of(&v, "input.x_t", x_t.len(), cfg.channels)
        .map_err(|e| VerifyError::Reference(format!("{}: {e}", path.display())))?;
    let t = timestep_of(need("input.t")?, cfg.diffusion.steps)
        .map_err(|e| VerifyError::Reference(format!("{}: {e}", path.display())))?;
    let features = need("input.context")?;
    let tokens = match features.len() {
        0 => 0,
        n => rows_of(&v, "input.context", n, cfg.conditioning.input_dim)
            .map_err(|e| VerifyError::Reference(format!("{}: {e}", path.display())))?,
    };
    let mask: Vec<bool> = need("input.mask")?.iter().map(|&m| m != 0.0).collect();
    let unet = model.unet()?;
    let plan = Plan::sampling(cfg, frames, tokens.max(1), false)?;
    let mut buf = vec![0.0f32; plan.floats];
    let mut ws = Workspace::new(plan, &mut buf)?;
    let cx = Threaded::global();
    let context = (tokens > 0).then(|| Context { features, tokens, mask: Some(&mask) });
    let mut probe = Collect::default();
    unet.set_context(cx, &mut ws, context, &mut probe)?;
    let mut eps = vec![0.0f32; frames * cfg.channels];
    unet.denoise(cx, &mut ws, x_t, frames, t, &mut eps, &mut probe)?;
    let mut layers = Vec::new();
    for (name, want) in v.layers() {
        let got = probe.0.get(name).ok_or_else(|| {
            VerifyError::Reference(format!("the model has no layer `{name}` that the reference probes"))
        })?;
        layers.push(compare(name, got, want)?);
    }
    let stats = match (v.try_get("stats.mean"), v.try_get("stats.std")) {
        (Some(mean), Some(std)) => {
            let m = compare("stats.mean", model.stats_mean(), mean)?;
            let s = compare("stats.std", model.stats_std(), std)?;
            Some((m.max_abs, s.max_abs))
        }
        _ => None,
    };
    let eps_row = compare("eps", &eps, need("output.eps")?)?;

    let motion = match (v.try_get("ddim20.motion"), v.meta::<u64>("seed")) {
        (Some(want), Some(seed)) => {
            let s = Sampling {
                method: Method::Ddim { steps: 20, eta: 0.0, spacing: Spacing::Trailing },
                guidance: 1.0,
                known: None,
            };
            let mut x = vec![0.0f32; frames * cfg.channels];
            sample(&unet, cx, &mut ws, frames, &s, &mut Rng::new(seed), &mut x, &mut NoTrace)?;
            let mut p = vec![0.0f32; frames * 3 * cfg.joints()];
            let mut contacts = vec![0.0f32; frames * cfg.contacts().len()];
            decode(cfg, &x, model.stats_mean(), model.stats_std(), &mut p, &mut contacts)?;
            if want.len() != p.len() {
                return Err(VerifyError::Shape { what: "ddim20.motion".into(), got: p.len(), want: want.len() });
            }
            Some(motion_check(&p, want))
        }
        _ => None,
    };
    let weight_type = weight_type_of(model);
    Ok(Report { weight_type, tolerance: for_weight_type(weight_type), layers, eps: eps_row, stats, motion })
}

/// MPJPE of `got` against `want` (`[frames·joints, 3]` metres) and `want`'s spread, in mm.
fn motion_check(got: &[f32], want: &[f32]) -> MotionCheck {
    let joints = (want.len() / 3).max(1) as f64;
    let dist = |a: &[f32], b: &[f64]| (0..3).map(|i| (a[i] as f64 - b[i]).powi(2)).sum::<f64>();
    let total: f64 = got
        .chunks_exact(3)
        .zip(want.chunks_exact(3))
        .map(|(a, b)| dist(a, &[b[0] as f64, b[1] as f64, b[2] as f64]).sqrt())
        .sum();
    let mut mean = [0.0f64; 3];
    for p in want.chunks_exact(3) {
        (0..3).for_each(|i| mean[i] += p[i] as f64 / joints);
    }
    let spread = (want.chunks_exact(3).map(|p| dist(p, &mean)).sum::<f64>() / joints).sqrt();
    MotionCheck { mpjpe_mm: 1000.0 * total / joints, spread_mm: 1000.0 * spread }
}

#[cfg(test)]
mod timestep_tests {
    #[test]
    fn a_reference_timestep_is_a_whole_number_in_range() {
        assert_eq!(super::timestep_of(&[17.0], 1000), Ok(17));
        for (t, want) in [
            (vec![f32::NAN], "input.t is NaN: a timestep is a whole number in 0..1000"),
            (vec![1e30], "input.t is 1000000000000000000000000000000: a timestep is a whole number in 0..1000"),
            (vec![1000.0], "input.t is 1000: a timestep is a whole number in 0..1000"),
            (vec![-1.0], "input.t is -1: a timestep is a whole number in 0..1000"),
            (vec![2.5], "input.t is 2.5: a timestep is a whole number in 0..1000"),
            (vec![], "input.t holds 0 values: a timestep is one number"),
        ] {
            assert_eq!(super::timestep_of(&t, 1000).unwrap_err(), want);
        }
    }
}
