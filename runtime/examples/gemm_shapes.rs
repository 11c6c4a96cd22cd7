//! Packed f32/int8 products of the deep U-Net levels' shapes, B hot (one matrix) or cold
//! (cycling through 32 MB of matrices, as a step does; `COLD_MB=N` for N MB: 256 is past this
//! machine's 32 MB L3, as the `paper` model's weights are); `INT8=1` for int8 weights.
//! `cargo run --release -p mofusion-runtime --example gemm_shapes [THREADS [M,K,N ...]]`
use mofusion::engine::gemm::{self, Isa, Packed};
use mofusion::engine::pool::Pool;
use mofusion_core::compute::WeightMat;
use mofusion_core::{MatMut, MatRef, Product, Weight};
use std::time::Instant;

fn main() {
    let isa = Isa::detect();
    let threads: usize = std::env::args().nth(1).map_or(1, |s| s.parse().unwrap());
    let pool = Pool::new(threads);
    // shapes as M,K,N arguments after the thread count, or the small model's deep levels
    let given: Vec<(usize, usize, usize)> = std::env::args()
        .skip(2)
        .map(|s| {
            let v: Vec<usize> = s.split(',').map(|x| x.parse().unwrap()).collect();
            (v[0], v[1], v[2])
        })
        .collect();
    let default =
        [(15usize, 256usize, 256usize), (15, 1024, 256), (30, 128, 128), (60, 64, 64), (120, 32, 32), (120, 128, 128)];
    for &(m, k, n) in if given.is_empty() { &default[..] } else { &given[..] } {
        let bytes = 4 * k * n;
        let copies = (std::env::var("COLD_MB").map_or(32, |s| s.parse().unwrap()) << 20) / bytes;
        let w: Vec<f32> = (0..k * n).map(|i| ((i * 7919 % 1000) as f32) * 1e-3 - 0.5).collect();
        let q: Vec<i8> = w.iter().map(|v| (v * 254.0) as i8).collect();
        let scale = vec![1.0f32 / 127.0; n];
        let int8 = std::env::var("INT8").is_ok();
        let weight = if int8 { Weight::I8 { q: &q, scale: &scale } } else { Weight::F32(&w) };
        // in one arena, as a model's packs are (huge pages where the system gives them)
        let list = vec![(WeightMat::new(weight, 0, n, 1), k, n); copies];
        let packs: Vec<Packed> = Packed::all_in_arena(isa, &list);
        let a: Vec<f32> = (0..m * k).map(|i| ((i * 31 % 97) as f32) * 0.01).collect();
        let mut c = vec![0.0f32; m * n];
        for (label, count) in [("hot", 1), ("cold", copies)] {
            // about 4 G multiply-adds a measurement (20000 calls of the small shapes; a
            // paper-size product no longer runs for minutes), every copy used 4 times at least
            let reps = (4_000_000_000 / (m * k * n).max(1)).clamp(1, 20000).max(copies * 4);
            let t0 = Instant::now();
            for r in 0..reps {
                let b = &packs[r % count];
                let a = MatRef { data: &a, offset: 0, rs: k, cs: 1 };
                gemm::gemm_packed(&pool, Product::new(m, k, n, a, b, MatMut::rows(&mut c, n)));
            }
            let dt = t0.elapsed().as_secs_f64() / reps as f64;
            println!(
                "{m}x{k}x{n} {label}: {:.2} µs, {:.1} GFLOP/s, B {:.1} GB/s",
                dt * 1e6,
                2.0 * (m * k * n) as f64 / dt * 1e-9,
                bytes as f64 / dt * 1e-9
            );
        }
    }
}
