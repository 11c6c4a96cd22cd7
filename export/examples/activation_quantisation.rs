//! Experiment: the ε̂ NMSE of an int8 model when the activations feeding each weight product
//! are also quantised per row (symmetric, `bits` bits), against the PyTorch reference vectors.
//!     cargo run --release -p mofusion-export --example activation_quantisation -- MODEL REF...
use mofusion_core::compute::gemm_weight_scalar;
use mofusion_core::plan::Workspace;
use mofusion_core::{Compute, Context, MatRef, NoProbe, Plan, Product};
use mofusion_export::tolerance::nmse;
use mofusion_export::vectors::Vectors;
use mofusion_runtime::{Model, Threaded};
use std::path::Path;

struct Quantised<'a> {
    inner: &'a Threaded,
    bits: u32,
}

impl Compute for Quantised<'_> {
    fn gemm(&self, p: Product<MatRef>) {
        self.inner.gemm(p)
    }
    fn gemm_weight(&self, p: Product) {
        let (m, k, a) = (p.m, p.k, p.a);
        let qmax = ((1i32 << (self.bits - 1)) - 1) as f32;
        let mut q = vec![0.0f32; m * k];
        for i in 0..m {
            let row: Vec<f32> = (0..k).map(|p| a.data[a.offset + i * a.rs + p * a.cs]).collect();
            let amax = row.iter().fold(0.0f32, |s, v| s.max(v.abs()));
            let s = if amax > 0.0 { amax / qmax } else { 1.0 };
            for p in 0..k {
                q[i * k + p] = (row[p] / s).round().clamp(-qmax, qmax) * s;
            }
        }
        gemm_weight_scalar(Product { a: MatRef { data: &q, offset: 0, rs: k, cs: 1 }, ..p })
    }
    fn for_each_chunk(&self, data: &mut [f32], chunk: usize, f: &(dyn Fn(usize, &mut [f32]) + Sync)) {
        self.inner.for_each_chunk(data, chunk, f)
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let model = Model::load(&args[0]).unwrap();
    let cfg = model.core_config();
    let unet = model.unet().unwrap();
    for r in &args[1..] {
        let v = Vectors::read(Path::new(r)).unwrap();
        let frames = v.shape("input.x_t")[0];
        let tokens = v.shape("input.context")[0];
        let t = v.get("input.t")[0] as u32;
        let mask: Vec<bool> = v.get("input.mask").iter().map(|&m| m != 0.0).collect();
        let plan = Plan::sampling(cfg, frames, tokens.max(1), false).unwrap();
        let mut buf = vec![0.0f32; plan.floats];
        let mut ws = Workspace::new(plan, &mut buf).unwrap();
        let context = (tokens > 0).then(|| Context { features: v.get("input.context"), tokens, mask: Some(&mask) });
        let mut line = format!("{r} t={t}:");
        for bits in [32, 16, 8] {
            let th = Threaded::global();
            let qc = Quantised { inner: th, bits };
            let cx: &dyn Compute = if bits == 32 { th } else { &qc };
            let mut eps = vec![0.0f32; frames * cfg.channels];
            unet.set_context(cx, &mut ws, context, &mut NoProbe).unwrap();
            unet.denoise(cx, &mut ws, v.get("input.x_t"), frames, t, &mut eps, &mut NoProbe).unwrap();
            line += &format!("  {bits}-bit acts {:.3e}", nmse(&eps, v.get("output.eps")));
        }
        println!("{line}");
    }
}
