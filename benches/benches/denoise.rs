//! One denoiser call (one diffusion step) at 304 frames (10 s at 30 fps) with the context
//! prepared once, per backend. Runs on the committed `tiny` models; with
//! `MOFUSION_REFERENCE_DIR` pointing at locally written vectors, also on `small`.
//!
//!     cargo bench -p mofusion-benches --bench denoise

use criterion::{criterion_group, criterion_main, Criterion};
use mofusion_core::plan::Workspace;
use mofusion_core::{Compute, Context, NoProbe, Plan, Scalar};
use mofusion_runtime::{Model, Threaded};
use std::path::{Path, PathBuf};

const FRAMES: usize = 304;

fn models() -> Vec<PathBuf> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let mut v: Vec<PathBuf> =
        ["none", "audio"].iter().map(|k| root.join(format!("tests/data/reference/tiny-{k}.safetensors"))).collect();
    if let Ok(dir) = std::env::var("MOFUSION_REFERENCE_DIR") {
        v.push(root.join(dir).join("small-audio.safetensors"));
    }
    v
}

fn bench(c: &mut Criterion) {
    for path in models() {
        let model = Model::load(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let cfg = model.core_config();
        let unet = model.unet().unwrap();
        let tokens = cfg.tokens_covering(FRAMES); // the mel frames of 10 s (audio models)
        let plan = Plan::new(cfg, FRAMES, tokens).unwrap();
        let mut buf = vec![0.0f32; plan.floats];
        let mut ws = Workspace::new(plan, &mut buf).unwrap();
        let features: Vec<f32> =
            (0..tokens * cfg.conditioning.input_dim).map(|i| ((i % 97) as f32 / 97.0) - 0.5).collect();
        let x: Vec<f32> = (0..FRAMES * cfg.channels).map(|i| ((i % 31) as f32 / 31.0) - 0.5).collect();
        let mut eps = vec![0.0f32; x.len()];
        let backends: [(&str, &dyn Compute); 2] = [("scalar", &Scalar), ("threaded", Threaded::global())];
        for (name, cx) in backends {
            let ctx = (tokens > 0).then(|| Context { features: &features, tokens, mask: None });
            unet.set_context(cx, &mut ws, ctx, &mut NoProbe).unwrap();
            let id = format!("denoise/{}/{name}/{FRAMES}f", model.config.file.name);
            c.bench_function(&id, |b| {
                b.iter(|| unet.denoise(cx, &mut ws, &x, FRAMES, 500, &mut eps, &mut NoProbe).unwrap())
            });
        }
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = bench
}
criterion_main!(benches);
