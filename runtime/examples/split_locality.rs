//! What it costs a thread to read rows of activations the other thread wrote: a chain of
//! `LAYERS` products `[M, C] × [C, C]` on two threads, each product cut into two row bands,
//! each thread keeping its band from product to product ("local") or taking the other
//! thread's band at every product ("swapped"). Medians of 10 rounds, µs a product.
//! `cargo run --release -p mofusion-runtime --example split_locality [M C LAYERS]`
//! (default 120 64 20: the small model's 120-frame products); read it beside
//! `--example core_latency`, which tells whether the two vCPUs share an L3.
use mofusion::engine::gemm::{self, Isa, Packed};
use mofusion::engine::pool::Pool;
use mofusion_core::compute::WeightMat;
use mofusion_core::{MatMut, MatRef, Product, Weight};
use std::time::Instant;

/// A buffer's pointer, shared by the two tasks that each take a disjoint band of its rows.
#[derive(Clone, Copy)]
struct Rows(*mut f32);
// SAFETY: each task reads and writes only its own band of rows
unsafe impl Send for Rows {}
unsafe impl Sync for Rows {}

impl Rows {
    fn at(self, i: usize) -> *mut f32 {
        self.0.wrapping_add(i)
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let args: Vec<usize> = std::env::args().skip(1).map(|s| s.parse().expect("M C LAYERS")).collect();
    let (m, c, layers) = match args[..] {
        [m, c, l] => (m, c, l),
        _ => (120, 64, 20),
    };
    let isa = Isa::detect();
    let pool = Pool::new(2);
    let w: Vec<f32> = (0..c * c).map(|i| ((i * 7919 % 1000) as f32) * 1e-5 - 0.005).collect();
    let list = vec![(WeightMat::new(Weight::F32(&w), 0, c, 1), c, c); layers];
    let packs: Vec<Packed> = Packed::all_in_arena(isa, &list);
    let mut bufs = [vec![0.5f32; m * c], vec![0.5f32; m * c]];
    let ptrs = [Rows(bufs[0].as_mut_ptr()), Rows(bufs[1].as_mut_ptr())];
    let half = m / 2;
    let mut times = [Vec::new(), Vec::new()];
    for round in 0..12 {
        for swap in [0usize, 1] {
            let reps = 200;
            let t0 = Instant::now();
            for _ in 0..reps {
                for (l, b) in packs.iter().enumerate() {
                    let (src, dst) = (ptrs[l % 2], ptrs[(l + 1) % 2]);
                    pool.run(2, &|t| {
                        // the pool's caller takes task 0 and its worker task 1 (see `pool`)
                        let rows = if (t + l * swap) % 2 == 0 { 0..half } else { half..m };
                        let n = rows.len();
                        // SAFETY: the band lies in both buffers, which outlive the job, and
                        // no other task touches it
                        let (a, o) = unsafe {
                            (
                                std::slice::from_raw_parts(src.at(rows.start * c), n * c),
                                std::slice::from_raw_parts_mut(dst.at(rows.start * c), n * c),
                            )
                        };
                        // inside a job the product runs on this thread alone
                        let a = MatRef { data: a, offset: 0, rs: c, cs: 1 };
                        gemm::gemm_packed(&pool, Product::new(n, b.k, b.n, a, b, MatMut::rows(o, c)));
                    });
                }
            }
            if round >= 2 {
                times[swap].push(t0.elapsed().as_secs_f64() / (reps * layers) as f64 * 1e6);
            }
        }
    }
    drop(bufs);
    let (local, swapped) = (median(times[0].clone()), median(times[1].clone()));
    println!("{m}x{c}x{c}, {layers} products, 2 threads: local {local:.2} µs, swapped {swapped:.2} µs a product");
}
