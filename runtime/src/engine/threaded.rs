//! The threaded backend: the allocation-free blocked product of [`crate::engine::gemm`] and chunked
//! loops, both over the threads of a [`Pool`]. No product is split along k, so results do not
//! depend on the thread count.

use crate::engine::gemm::Isa;
use crate::engine::pool::Pool;
use mofusion_core::compute::{attention_head_unfused, AttentionHead};
use mofusion_core::nn::{Activation, GroupNorm, GroupStats};
use mofusion_core::{Compute, MatRef, Product, Taps};
use std::sync::OnceLock;

#[derive(Debug)]
pub struct Threaded {
    pool: Pool,
    isa: Isa,
}

/// `data`'s pointer, shared by tasks that each take a disjoint chunk.
#[derive(Clone, Copy)]
struct Chunks(*mut f32);
// SAFETY: task i touches only elements i·chunk .. (i+1)·chunk of the slice.
unsafe impl Send for Chunks {}
unsafe impl Sync for Chunks {}

impl Chunks {
    fn at(self, i: usize) -> *mut f32 {
        self.0.wrapping_add(i)
    }
}

impl Threaded {
    /// A backend on `threads` threads (the caller's included), 1 to `pool::MAX_THREADS`.
    pub fn new(threads: usize) -> Threaded {
        Threaded { pool: Pool::new(threads), isa: Isa::detect() }
    }

    /// A backend whose products run `isa`'s kernels (`None` when this CPU lacks it).
    pub fn with_isa(threads: usize, isa: Isa) -> Option<Threaded> {
        isa.supported().then(|| Threaded { pool: Pool::new(threads), isa })
    }

    /// The instruction set of the products' kernels.
    pub fn isa(&self) -> Isa {
        self.isa
    }

    pub fn pool(&self) -> &Pool {
        &self.pool
    }

    /// The process-wide backend: `MOFUSION_THREADS` threads, or one per core.
    pub fn global() -> &'static Threaded {
        static GLOBAL: OnceLock<Threaded> = OnceLock::new();
        GLOBAL.get_or_init(|| Threaded::new(default_threads()))
    }

    pub fn threads(&self) -> usize {
        self.pool.threads()
    }
}

/// `MOFUSION_THREADS` when it is a number, else the cores available.
pub fn default_threads() -> usize {
    std::env::var("MOFUSION_THREADS")
        .ok()
        .and_then(|v| v.trim().parse().ok())
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
}

impl Compute for Threaded {
    fn gemm(&self, p: Product<MatRef>) {
        crate::engine::gemm::sgemm(&self.pool, self.isa, p);
    }

    fn gemm_weight(&self, p: Product) {
        crate::engine::gemm::gemm_weight(&self.pool, self.isa, p);
    }

    fn activation(&self, f: Activation, xs: &mut [f32]) {
        crate::engine::gemm::activation(self.isa, f, xs);
    }

    fn group_stats(&self, norm: &GroupNorm, x: &[f32], frames: usize) -> GroupStats {
        crate::engine::gemm::group_stats(self.isa, norm, x, frames)
    }

    fn attention_head(&self, head: AttentionHead, scores: &mut [f32], out: &mut [f32]) {
        if !crate::engine::gemm::attention_head(self.isa, &head, scores, out) {
            attention_head_unfused(self, head, scores, out);
        }
    }

    fn gemm_taps(&self, t: Taps) {
        crate::engine::gemm::gemm_taps(&self.pool, self.isa, t, &|_| None);
    }

    fn for_each_item(&self, items: usize, bufs: [(&mut [f32], usize); 3], f: &(dyn Fn(usize, [&mut [f32]; 3]) + Sync)) {
        let [(a, al), (b, bl), (c, cl)] = bufs;
        assert!(a.len() >= items * al && b.len() >= items * bl && c.len() >= items * cl, "for_each_item: short buffer");
        let (pa, pb, pc) = (Chunks(a.as_mut_ptr()), Chunks(b.as_mut_ptr()), Chunks(c.as_mut_ptr()));
        self.pool.run(items, &|i| {
            // SAFETY: item i's pieces are disjoint from every other item's and inside the
            // buffers (checked above), which stay borrowed until the job returns
            let pieces = unsafe {
                [
                    std::slice::from_raw_parts_mut(pa.at(i * al), al),
                    std::slice::from_raw_parts_mut(pb.at(i * bl), bl),
                    std::slice::from_raw_parts_mut(pc.at(i * cl), cl),
                ]
            };
            f(i, pieces);
        });
    }

    fn for_each_chunk(&self, data: &mut [f32], chunk: usize, f: &(dyn Fn(usize, &mut [f32]) + Sync)) {
        let chunk = chunk.max(1);
        let len = data.len();
        let ptr = Chunks(data.as_mut_ptr());
        self.pool.run(len.div_ceil(chunk), &|i| {
            let start = i * chunk;
            let end = (start + chunk).min(len);
            // SAFETY: chunks of distinct tasks are disjoint and inside `data`, which outlives
            // the job
            let piece = unsafe { std::slice::from_raw_parts_mut(ptr.at(start), end - start) };
            f(i, piece);
        });
    }
}
