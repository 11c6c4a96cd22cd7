//! The element-wise norms and GELU timed alone on the threaded backend (one thread, the
//! detected instruction set), at a deep level's shape (15 frames × 128 channels):
//! `cargo run --release -p mofusion-runtime --example norm_bench [REPS]`
use mofusion::Threaded;
use mofusion_core::nn::{Activation, GroupNorm, LayerNorm};
use mofusion_core::Compute;
use std::time::Instant;

fn time(what: &str, reps: usize, mut f: impl FnMut()) {
    let t0 = Instant::now();
    for _ in 0..reps {
        f();
    }
    println!("{what}: {:.3} µs", t0.elapsed().as_secs_f64() / reps as f64 * 1e6);
}

fn main() {
    let reps: usize = std::env::args().nth(1).map_or(200_000, |s| s.parse().unwrap());
    let cx = Threaded::new(1);
    let (frames, w) = (15, 128);
    let g: Vec<f32> = (0..w).map(|i| 1.0 + i as f32 * 1e-3).collect();
    let b: Vec<f32> = (0..w).map(|i| i as f32 * -1e-3).collect();
    let x: Vec<f32> = (0..frames * w).map(|i| ((i * 37 % 101) as f32) * 0.01 - 0.5).collect();
    let ln = LayerNorm { weight: &g, bias: &b, eps: 1e-5 };
    let gn = GroupNorm { weight: &g, bias: &b, groups: 8, eps: 1e-5 };
    let mut y = x.clone();
    time("LayerNorm 15 x 128", reps, || {
        y.copy_from_slice(&x);
        cx.activation(Activation::LayerNorm(ln), &mut y);
    });
    time("GroupNorm statistics 15 x 128, 8 groups", reps, || {
        std::hint::black_box(cx.group_stats(&gn, &x, frames));
    });
    time("GELU 1920", reps, || {
        y.copy_from_slice(&x);
        cx.activation(Activation::Gelu, &mut y);
    });
}
