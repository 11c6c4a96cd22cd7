//! The products a denoiser step is made of, per backend and weight type, at the shipped
//! model's sizes (120 frames; 128 → 128 channels, 5 taps), a whole Conv1d and a whole
//! attention of those sizes, and whole generations of the shipped model: where the speed
//! issue's kernels are measured.
//!
//!     cargo bench -p mofusion-benches --bench kernels

use criterion::{criterion_group, criterion_main, Criterion};
use half::f16;
use mofusion_core::compute::WeightMat;
use mofusion_core::nn::{attend, attention_scratch, Conv1d};
use mofusion_core::tensor::Weight;
use mofusion_core::{Compute, MatMut, MatRef, Method, Product, Scalar, Spacing};
use mofusion_runtime::engine::gemm::{gemm_packed, Isa, Packed};
use mofusion_runtime::engine::pool::Pool;
use mofusion_runtime::{Condition, Generator, GeneratorOptions, Model, Request, Threaded};
use std::path::Path;

fn values(n: usize, seed: usize) -> Vec<f32> {
    (0..n).map(|i| (((i * 7919 + seed * 104729) % 1000) as f32 / 500.0) - 1.0).collect()
}

fn products(c: &mut Criterion) {
    // a convolution tap's product: frames × in → out (conv weights are [out, in, taps])
    let (m, k, n, taps) = (120, 128, 128, 5);
    let x = values(m * k, 1);
    let w32 = values(n * k * taps, 2);
    let w16: Vec<f16> = w32.iter().map(|&v| f16::from_f32(v)).collect();
    let q: Vec<i8> = w32.iter().map(|&v| (v * 127.0) as i8).collect();
    let scale = vec![1.0 / 127.0; n];
    let threaded1 = Threaded::new(1);
    let backends: [(&str, &dyn Compute); 3] =
        [("scalar", &Scalar), ("threaded-1", &threaded1), ("threaded", Threaded::global())];
    for (name, cx) in backends {
        for (wt, weight) in
            [("f32", Weight::F32(&w32)), ("f16", Weight::F16(&w16)), ("int8", Weight::I8 { q: &q, scale: &scale })]
        {
            let b = WeightMat::new(weight, 2, taps, k * taps);
            let mut out = vec![0.0f32; m * n];
            c.bench_function(&format!("gemm/{wt}/{name}/{m}x{k}x{n}"), |bench| {
                bench.iter(|| cx.gemm_weight(Product::new(m, k, n, MatRef::rows(&x, k), b, MatMut::rows(&mut out, n))))
            });
        }
    }
    // B packed once, as a model's weights are at load (int8: the int8 kernels' i16 pairs)
    let isa = Isa::detect();
    for (threads, pool) in [(1, Pool::new(1)), (2, Pool::new(2))] {
        for (wt, weight) in
            [("f32", Weight::F32(&w32)), ("f16", Weight::F16(&w16)), ("int8", Weight::I8 { q: &q, scale: &scale })]
        {
            let b = WeightMat::new(weight, 2, taps, k * taps);
            let packed = Packed::new(isa, &b, k, n);
            let mut out = vec![0.0f32; m * n];
            c.bench_function(&format!("gemm-packed/{wt}/{}-{threads}/{m}x{k}x{n}", isa.name()), |bench| {
                bench.iter(|| {
                    gemm_packed(&pool, Product::new(m, k, n, MatRef::rows(&x, k), &packed, MatMut::rows(&mut out, n)))
                })
            });
        }
    }
}

/// One Conv1d (120 frames, 128 → 128 channels, 5 taps, padding 2: the U-Net's convolutions)
/// per weight type, and one attention (120 queries × 120 keys, width 128, 4 heads).
fn layers(c: &mut Criterion) {
    let (frames, ch, taps) = (120, 128, 5);
    let x = values(frames * ch, 3);
    let w32 = values(ch * ch * taps, 4);
    let w16: Vec<f16> = w32.iter().map(|&v| f16::from_f32(v)).collect();
    let q: Vec<i8> = w32.iter().map(|&v| (v * 127.0) as i8).collect();
    let scale = vec![1.0 / 127.0; ch];
    let bias = values(ch, 5);
    let threaded1 = Threaded::new(1);
    let backends: [(&str, &dyn Compute); 2] = [("threaded-1", &threaded1), ("threaded", Threaded::global())];
    for (name, cx) in backends {
        for (wt, weight) in
            [("f32", Weight::F32(&w32)), ("f16", Weight::F16(&w16)), ("int8", Weight::I8 { q: &q, scale: &scale })]
        {
            let conv =
                Conv1d { weight, bias: &bias, input: ch, output: ch, kernel: taps, stride: 1, pad: 2, slot: None };
            let mut y = vec![0.0f32; frames * ch];
            c.bench_function(&format!("conv1d/{wt}/{name}/{frames}x{ch}x{ch}x{taps}"), |b| {
                b.iter(|| conv.forward(cx, &x, frames, &mut y, false))
            });
        }
        let (width, heads) = (128, 4);
        let (qm, km, vm) = (values(frames * width, 6), values(frames * width, 7), values(frames * width, 8));
        let mut scratch = vec![0.0f32; attention_scratch(frames, frames, width, heads)];
        let mut out = vec![0.0f32; frames * width];
        c.bench_function(&format!("attention/{name}/{frames}x{frames}x{width}/{heads}h"), |b| {
            b.iter(|| attend(cx, &qm, &km, &vm, frames, frames, width, heads, None, false, &mut scratch, &mut out))
        });
    }
}

fn generations(c: &mut Criterion) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/bandai-text-int8.safetensors");
    let model = Model::load(&path).unwrap();
    let (features, tokens) = model.prompt("a person walks happily").unwrap();
    for threads in [1, 2] {
        let cx = Threaded::new(threads);
        let mut g = Generator::new(&model, &cx, GeneratorOptions::default()).unwrap();
        let mut req = Request::new(300);
        req.method = Method::Ddim { steps: 20, eta: 0.0, spacing: Spacing::Trailing };
        req.condition = Condition::Text { features, tokens, mask: None };
        c.bench_function(&format!("generate/bandai-text-int8/ddim20/300f/{threads}t"), |b| {
            b.iter(|| g.generate(&req).unwrap())
        });
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = products, layers, generations
}
criterion_main!(benches);
