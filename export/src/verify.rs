//! `verify`: a model file against reference vectors of the PyTorch reference run on the
//! original checkpoint. Layer by layer NMSE, max-abs and cosine; then a DDIM-20 generation with
//! the same noise, compared by mean per-joint position error.

use crate::convert::WeightType;
use crate::vectors::Vectors;
use mofusion_core::diffusion::{sample, Method, NoTrace, Sampling};
use mofusion_core::motion::to_positions;
use mofusion_core::plan::Workspace;
use mofusion_core::{Context, Plan, Probe, Rng, Spacing};
use mofusion_runtime::{Model, Threaded};
use std::collections::BTreeMap;
use std::fmt::Write;
use std::path::Path;

/// The ε̂ tolerance of each weight type (NMSE = Σ(a−b)²/Σb²).
pub fn tolerance(w: WeightType) -> f64 {
    match w {
        WeightType::F32 => 1e-9,
        WeightType::F16 => 1e-5,
        WeightType::Int8 => 5e-4,
    }
}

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

fn compare(name: &str, got: &[f32], want: &[f32]) -> Result<Row, String> {
    if got.len() != want.len() {
        return Err(format!("{name}: the model gives {} values, the reference has {}", got.len(), want.len()));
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

pub struct Report {
    pub weight_type: WeightType,
    pub tolerance: f64,
    pub layers: Vec<Row>,
    pub eps: Row,
    /// DDIM-20 motion against the reference's, millimetres (when the vectors hold one).
    pub mpjpe_mm: Option<f64>,
}

impl Report {
    pub fn pass(&self) -> bool {
        self.eps.nmse <= self.tolerance && self.eps.nmse.is_finite()
    }

    pub fn table(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(s, "{:<18} {:>12} {:>12} {:>12}", "layer", "NMSE", "max-abs", "cosine");
        for r in self.layers.iter().chain(std::iter::once(&self.eps)) {
            let _ = writeln!(s, "{:<18} {:>12.3e} {:>12.3e} {:>12.9}", r.name, r.nmse, r.max_abs, r.cosine);
        }
        if let Some(mm) = self.mpjpe_mm {
            let _ = writeln!(s, "DDIM-20 motion vs PyTorch, same noise: MPJPE {mm:.4} mm");
        }
        let verdict = if self.pass() { "PASS" } else { "FAIL" };
        let _ = writeln!(
            s,
            "{verdict}: ε̂ NMSE {:.3e} against the {} tolerance {:.0e}",
            self.eps.nmse,
            self.weight_type.as_str(),
            self.tolerance
        );
        s
    }
}

#[derive(Default)]
struct Collect(BTreeMap<String, Vec<f32>>);

impl Probe for Collect {
    fn layer(&mut self, name: &str, output: &[f32]) {
        self.0.insert(name.to_string(), output.to_vec());
    }
}

/// Run `model` on the vectors at `path` and compare.
pub fn verify(model: &Model, path: &Path) -> Result<Report, String> {
    let v = Vectors::read(path)?;
    let need = |n: &str| {
        v.try_get(n).ok_or_else(|| format!("{}: no tensor `{n}` (not a reference vector file?)", path.display()))
    };
    let cfg = model.core_config();
    let x_t = need("input.x_t")?;
    let frames = v.shape("input.x_t").first().copied().unwrap_or(0);
    let t = need("input.t")?.first().copied().unwrap_or(0.0) as u32;
    let features = need("input.context")?;
    let tokens = v.shape("input.context").first().copied().unwrap_or(0);
    let mask: Vec<bool> = need("input.mask")?.iter().map(|&m| m != 0.0).collect();
    let unet = model.unet().map_err(|e| e.to_string())?;
    let plan = Plan::sampling(cfg, frames, tokens.max(1), false).map_err(|e| e.to_string())?;
    let mut buf = vec![0.0f32; plan.floats];
    let mut ws = Workspace::new(plan, &mut buf).map_err(|e| e.to_string())?;
    let cx = Threaded::global();
    let context = (tokens > 0).then(|| Context { features, tokens, mask: Some(&mask) });
    let mut probe = Collect::default();
    unet.set_context(cx, &mut ws, context, &mut probe).map_err(|e| e.to_string())?;
    let mut eps = vec![0.0f32; frames * cfg.channels];
    unet.denoise(cx, &mut ws, x_t, frames, t, &mut eps, &mut probe).map_err(|e| e.to_string())?;
    let mut layers = Vec::new();
    for (name, want) in v.layers() {
        let got = probe.0.get(name).ok_or_else(|| format!("the model has no layer `{name}`"))?;
        layers.push(compare(name, got, want)?);
    }
    let eps_row = compare("eps", &eps, need("output.eps")?)?;

    let mpjpe_mm = match (v.try_get("ddim20.motion"), v.meta::<u64>("seed")) {
        (Some(want), Some(seed)) => {
            let s = Sampling {
                method: Method::Ddim { steps: 20, eta: 0.0, spacing: Spacing::Trailing },
                guidance: 1.0,
                known: None,
            };
            let mut x = vec![0.0f32; frames * cfg.channels];
            sample(&unet, cx, &mut ws, frames, &s, &mut Rng::new(seed), &mut x, &mut NoTrace)
                .map_err(|e| e.to_string())?;
            let mut p = vec![0.0f32; x.len()];
            to_positions(&x, model.stats_mean(), model.stats_std(), &mut p).map_err(|e| e.to_string())?;
            if want.len() != p.len() {
                return Err(format!("ddim20.motion has {} values, the model gives {}", want.len(), p.len()));
            }
            let joints = p.len() / 3;
            let total: f64 = p
                .chunks_exact(3)
                .zip(want.chunks_exact(3))
                .map(|(a, b)| (0..3).map(|i| (a[i] as f64 - b[i] as f64).powi(2)).sum::<f64>().sqrt())
                .sum();
            Some(1000.0 * total / joints as f64)
        }
        _ => None,
    };
    let weight_type = weight_type_of(model);
    Ok(Report { weight_type, tolerance: tolerance(weight_type), layers, eps: eps_row, mpjpe_mm })
}
