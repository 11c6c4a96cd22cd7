//! Every layer's output and the final ε̂ of the Rust denoiser against the PyTorch reference
//! (`export/python/dump_reference.py`, float64 from the same f32 weights), for every committed
//! case: `tiny` × {none, audio, text} × {8, 64, 120, 304} frames, and `tinyskip` (the level-0
//! skip, x₀-prediction) × text × {8, 64, 120}. With
//! `MOFUSION_REFERENCE_DIR` set (e.g. to `target/reference`, written by
//! `python export/python/dump_reference.py --sizes small --out target/reference`) and
//! `-- --ignored`, the same check runs every case found there; no case found is a failure.

use mofusion_core::plan::Workspace;
use mofusion_core::{Compute, Context, Plan, Scalar};
use mofusion_runtime::{Model, Threaded};
use mofusion_tests::{max_abs, nmse, reference_dir, Collect, Vectors, F32_VS_REFERENCE};
use std::path::Path;

/// Worst NMSE over the layers and ε̂ of one case, with its layer and max-abs.
struct Outcome {
    worst_nmse: f64,
    worst_layer: String,
    max_abs: f64,
    layers: usize,
}

fn run_case(model: &Model, vectors: &Vectors, cx: &dyn Compute) -> Result<Outcome, String> {
    let cfg = model.core_config();
    let x_t = vectors.get("input.x_t");
    let frames = vectors.shape("input.x_t")[0];
    let t = vectors.get("input.t")[0] as u32;
    let features = vectors.get("input.context");
    let tokens = vectors.shape("input.context")[0];
    let mask: Vec<bool> = vectors.get("input.mask").iter().map(|&m| m != 0.0).collect();

    let unet = model.unet().map_err(|e| e.to_string())?;
    let plan = Plan::new(cfg, frames, tokens).map_err(|e| e.to_string())?;
    let mut buf = vec![0.0f32; plan.floats];
    let mut ws = Workspace::new(plan, &mut buf).map_err(|e| e.to_string())?;
    let mut probe = Collect::default();
    let context = (tokens > 0).then(|| Context { features, tokens, mask: Some(&mask) });
    unet.set_context(cx, &mut ws, context, &mut probe).map_err(|e| e.to_string())?;
    let mut eps = vec![0.0f32; frames * cfg.channels];
    unet.denoise(cx, &mut ws, x_t, frames, t, &mut eps, &mut probe).map_err(|e| e.to_string())?;

    let mut out = Outcome { worst_nmse: 0.0, worst_layer: String::new(), max_abs: 0.0, layers: 0 };
    let mut check = |name: &str, got: &[f32], want: &[f32]| -> Result<(), String> {
        if got.len() != want.len() {
            return Err(format!("{name}: {} values, reference has {}", got.len(), want.len()));
        }
        let e = nmse(got, want);
        let m = max_abs(got, want);
        if e > F32_VS_REFERENCE.nmse || e.is_nan() {
            return Err(format!(
                "{name}: NMSE {e:.3e} > {:.0e} ({}), max-abs {m:.3e}",
                F32_VS_REFERENCE.nmse, F32_VS_REFERENCE.name
            ));
        }
        if e >= out.worst_nmse {
            out.worst_nmse = e;
            out.worst_layer = name.to_string();
        }
        out.max_abs = out.max_abs.max(m);
        out.layers += 1;
        Ok(())
    };
    for (name, want) in vectors.layers() {
        let got = probe.0.get(name).ok_or_else(|| format!("the runtime never reported layer {name}"))?;
        check(name, got, want)?;
    }
    if probe.0.len() != vectors.layers().count() {
        return Err(format!(
            "the runtime reported {} layers, the reference {}",
            probe.0.len(),
            vectors.layers().count()
        ));
    }
    check("eps", &eps, vectors.get("output.eps"))?;
    Ok(out)
}

/// Run every `{size}-{kind}-{frames}.safetensors` case in `dir`; returns how many ran.
fn run_dir(dir: &Path, cx: &dyn Compute, backend: &str) -> usize {
    let mut cases: Vec<_> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.file_stem().and_then(|s| s.to_str()).is_some_and(|s| s.matches('-').count() == 2))
        .collect();
    cases.sort();
    let mut failures = Vec::new();
    for case in &cases {
        let stem = case.file_stem().unwrap().to_str().unwrap();
        let model_stem = stem.rsplit_once('-').unwrap().0;
        let model_path = dir.join(format!("{model_stem}.safetensors"));
        let model = Model::load(&model_path).unwrap_or_else(|e| panic!("{}: {e}", model_path.display()));
        let vectors = Vectors::read(case).unwrap();
        match run_case(&model, &vectors, cx) {
            Ok(o) => println!(
                "{backend:8} {stem:18} worst NMSE {:.3e} ({}), max-abs {:.3e} over {} layers + eps",
                o.worst_nmse,
                o.worst_layer,
                o.max_abs,
                o.layers - 1
            ),
            Err(e) => failures.push(format!("{stem}: {e}")),
        }
    }
    assert!(failures.is_empty(), "{backend}: {}", failures.join("\n"));
    cases.len()
}

#[test]
fn tiny_matches_pytorch_layer_by_layer_scalar() {
    assert_eq!(run_dir(&reference_dir(), &Scalar, "scalar"), 15);
}

#[test]
fn tiny_matches_pytorch_layer_by_layer_threaded() {
    assert_eq!(run_dir(&reference_dir(), Threaded::global(), "threaded"), 15);
}

/// Reported as ignored (skipped) in a plain `cargo test`: run it with `-- --ignored`.
#[test]
#[ignore = "needs MOFUSION_REFERENCE_DIR (dump_reference.py --sizes small), run with --ignored"]
fn local_reference_dir_matches_pytorch() {
    let dir = std::env::var("MOFUSION_REFERENCE_DIR").expect("MOFUSION_REFERENCE_DIR must name the vectors");
    // a relative path is taken from the repository root, where the README's commands run
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(&dir);
    let n = run_dir(&path, Threaded::global(), "threaded");
    assert!(n > 0, "MOFUSION_REFERENCE_DIR={dir} holds no reference case");
}
