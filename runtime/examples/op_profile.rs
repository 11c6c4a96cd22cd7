//! Where a denoiser step's time goes: every backend call of one step timed and grouped by
//! kind and shape (products as `m×k×n`, activations by kind and length), the rest of the step
//! (the core's own loops: copies, adds, norms' statistics) as "other".
//!
//! `cargo run --release -p mofusion-runtime --example op_profile -- MODEL [FRAMES] [STEPS] [THREADS]`

use mofusion::engine::threaded::Threaded;
use mofusion::Backend;
use mofusion::Model;
use mofusion_core::nn::Activation;
use mofusion_core::plan::Workspace;
use mofusion_core::{Compute, MatRef, NoProbe, Plan, Product, Taps};
use std::collections::HashMap;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Instant;

struct Timed<'a> {
    inner: &'a dyn Compute,
    depth: AtomicUsize,
    table: Mutex<HashMap<String, (usize, f64, f64)>>,
}

impl Timed<'_> {
    /// Runs `f`, charging its time to `key` when it is not nested in another timed call.
    fn time(&self, key: impl FnOnce() -> String, flops: f64, f: impl FnOnce()) {
        let depth = self.depth.fetch_add(1, Ordering::SeqCst);
        let t0 = Instant::now();
        f();
        let dt = t0.elapsed().as_secs_f64();
        self.depth.fetch_sub(1, Ordering::SeqCst);
        // nested calls are listed too, marked, and not counted in the step's sum
        {
            let mut t = self.table.lock().unwrap();
            let key = if depth == 0 { key() } else { format!("  (inside) {}", key()) };
            let e = t.entry(key).or_insert((0, 0.0, 0.0));
            e.0 += 1;
            e.1 += dt;
            e.2 += flops;
        }
    }
}

fn act_name(f: &Activation) -> &'static str {
    match f {
        Activation::Mish => "mish",
        Activation::Gelu => "gelu",
        Activation::QuickGelu => "quick_gelu",
        Activation::Softmax { .. } => "softmax",
        Activation::LayerNorm(_) => "layernorm",
        _ => "groupnorm_mish",
    }
}

impl Compute for Timed<'_> {
    fn gemm(&self, p: Product<MatRef>) {
        let (m, k, n, cs) = (p.m, p.k, p.n, p.b.cs);
        self.time(|| format!("gemm {m}x{k}x{n} b.cs={cs}"), 2.0 * (m * k * n) as f64, || self.inner.gemm(p));
    }
    fn gemm_weight(&self, p: Product) {
        let (m, k, n) = (p.m, p.k, p.n);
        self.time(|| format!("weight {m}x{k}x{n}"), 2.0 * (m * k * n) as f64, || self.inner.gemm_weight(p));
    }
    fn for_each_chunk(&self, data: &mut [f32], chunk: usize, f: &(dyn Fn(usize, &mut [f32]) + Sync)) {
        let len = data.len();
        self.time(|| format!("chunks {len}/{chunk}"), 0.0, || self.inner.for_each_chunk(data, chunk, f));
    }
    fn gemm_taps(&self, t: Taps) {
        let (k, n, count) = (t.k, t.n, t.terms.len());
        let f: f64 = t.terms.iter().map(|term| 2.0 * (term.m * k * n) as f64).sum();
        let m = t.terms.first().map_or(0, |term| term.m);
        self.time(|| format!("conv {count}taps {m}x{k}x{n}"), f, || self.inner.gemm_taps(t));
    }
    fn for_each_item(&self, items: usize, bufs: [(&mut [f32], usize); 3], f: &(dyn Fn(usize, [&mut [f32]; 3]) + Sync)) {
        self.inner.for_each_item(items, bufs, f);
    }
    fn attention_head(&self, h: mofusion_core::compute::AttentionHead, scores: &mut [f32], out: &mut [f32]) {
        let f = 4.0 * (h.queries * h.keys * h.dh) as f64;
        let key = || format!("head {}x{}x{}", h.queries, h.keys, h.dh);
        self.time(key, f, || self.inner.attention_head(h, scores, out));
    }
    fn group_stats(
        &self,
        norm: &mofusion_core::nn::GroupNorm,
        x: &[f32],
        frames: usize,
    ) -> mofusion_core::nn::GroupStats {
        let mut st = None;
        self.time(|| format!("group_stats {}", x.len()), 0.0, || st = Some(self.inner.group_stats(norm, x, frames)));
        st.expect("ran")
    }
    fn activation(&self, f: Activation, xs: &mut [f32]) {
        let len = xs.len();
        self.time(|| format!("{} {len}", act_name(&f)), 0.0, || self.inner.activation(f, xs));
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let path = args.get(1).expect("usage: op_profile MODEL [FRAMES] [STEPS] [THREADS]");
    let frames: usize = args.get(2).map_or(120, |s| s.parse().unwrap());
    let steps: usize = args.get(3).map_or(200, |s| s.parse().unwrap());
    let threads: usize = args.get(4).map_or(1, |s| s.parse().unwrap());
    let model = Model::load(std::path::Path::new(path)).expect("model");
    let cfg = model.core_config();
    let threaded = Threaded::new(threads);
    let cx = threaded.for_model(&model);
    let unet = model.unet().expect("unet");
    let tokens = if cfg.conditioning.kind == mofusion_core::Conditioning::None { 0 } else { cfg.tokens_for(frames) };
    let plan = Plan::new(cfg, frames, tokens).and_then(Plan::with_frame_tables).expect("plan");
    let mut buf = vec![0.0f32; plan.floats];
    let mut ws = Workspace::new(plan, &mut buf).expect("workspace");
    let features = vec![0.0f32; tokens * cfg.conditioning.input_dim];
    let ctx = (tokens > 0).then(|| mofusion_core::Context { features: &features, tokens, mask: None });
    unet.set_context(&*cx, &mut ws, ctx, &mut NoProbe).expect("context");
    let x: Vec<f32> = (0..frames * cfg.channels).map(|i| ((i as f32) * 0.618).sin()).collect();
    let mut eps = vec![0.0f32; x.len()];
    let timed = Timed { inner: &*cx, depth: AtomicUsize::new(0), table: Mutex::new(HashMap::new()) };
    unet.denoise(&timed, &mut ws, &x, frames, 500, &mut eps, &mut NoProbe).expect("warm-up");
    timed.table.lock().unwrap().clear();
    let t0 = Instant::now();
    for _ in 0..steps {
        unet.denoise(&timed, &mut ws, &x, frames, 500, &mut eps, &mut NoProbe).expect("step");
    }
    let total = t0.elapsed().as_secs_f64() / steps as f64;
    let table = timed.table.into_inner().unwrap();
    let mut rows: Vec<_> = table.into_iter().collect();
    rows.sort_by(|a, b| b.1 .1.total_cmp(&a.1 .1));
    let mut covered = 0.0;
    println!("step {:.3} ms ({steps} steps, {frames} frames, {threads} threads)", total * 1e3);
    println!("{:>8} {:>6} {:>8}  call (count per step)", "µs/step", "%", "GFLOP/s");
    for (key, (count, secs, flops)) in &rows {
        let per = secs / steps as f64;
        if !key.starts_with("  (inside)") {
            covered += per;
        }
        let gf = if *flops > 0.0 { format!("{:.1}", flops / secs * 1e-9) } else { String::new() };
        println!("{:8.1} {:6.1} {:>8}  {key} ({})", per * 1e6, 100.0 * per / total, gf, count / steps);
    }
    println!("{:8.1} {:6.1} {:>8}  other", (total - covered) * 1e6, 100.0 * (total - covered) / total, "");
}
