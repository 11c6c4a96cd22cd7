//! One attention head timed alone (the threaded backend's blocked path), shapes as arguments:
//! `cargo run --release -p mofusion-runtime --example head_bench -- QUERIES KEYS DH`
use mofusion::Threaded;
use mofusion_core::compute::AttentionHead;
use mofusion_core::nn::attention::head_scratch;
use mofusion_core::nn::Activation;
use mofusion_core::{Compute, MatRef};
use std::time::Instant;

fn main() {
    let a: Vec<usize> = std::env::args().skip(1).map(|s| s.parse().unwrap()).collect();
    let (queries, keys, dh) = (a[0], a[1], a[2]);
    let width = 4 * dh;
    let v = |n: usize| (0..n).map(|i| ((i * 37 % 101) as f32) * 0.01 - 0.5).collect::<Vec<f32>>();
    let (q, k, vv) = (v(queries * width), v(keys * width), v(keys * width));
    let cx = Threaded::new(1);
    let mut scores = vec![0.0f32; head_scratch(queries, keys, dh)];
    let mut out = vec![0.0f32; queries * dh];
    let view = |d: &'_ [f32]| MatRef { data: unsafe { &*(d as *const [f32]) }, offset: dh, rs: width, cs: 1 };
    let head = AttentionHead {
        q: view(&q),
        k: view(&k),
        v: view(&vv),
        queries,
        keys,
        dh,
        softmax: Activation::Softmax { keys, scale: 0.2, key_bias: None, causal: false },
    };
    let reps = 200_000_000 / (queries * keys * dh).max(1) + 100;
    let t0 = Instant::now();
    for _ in 0..reps {
        cx.attention_head(head, &mut scores, &mut out);
    }
    let dt = t0.elapsed().as_secs_f64() / reps as f64;
    println!(
        "{queries}x{keys}x{dh}: {:.2} µs, {:.1} GFLOP/s",
        dt * 1e6,
        4.0 * (queries * keys * dh) as f64 / dt * 1e-9
    );
}
