//! The threaded backend: `matrixmultiply` for the products and rayon for chunked loops.
//! Each product runs on one thread, so results do not depend on the thread count.

use mofusion_core::compute::check_gemm;
use mofusion_core::{Compute, MatMut, MatRef};
use rayon::prelude::*;

#[derive(Clone, Copy, Debug, Default)]
pub struct Threaded;

impl Compute for Threaded {
    fn gemm(&self, m: usize, k: usize, n: usize, a: MatRef, b: MatRef, c: MatMut, accumulate: bool) {
        check_gemm(m, k, n, &a, &b, &c);
        if m == 0 || n == 0 {
            return;
        }
        if k == 0 {
            if !accumulate {
                for i in 0..m {
                    for j in 0..n {
                        c.data[c.offset + i * c.rs + j * c.cs] = 0.0;
                    }
                }
            }
            return;
        }
        let beta = if accumulate { 1.0 } else { 0.0 };
        // SAFETY: check_gemm proved that every (i, j) of the three views lies inside its
        // slice; C is a unique borrow, so it aliases neither A nor B.
        unsafe {
            matrixmultiply::sgemm(
                m,
                k,
                n,
                1.0,
                a.data.as_ptr().add(a.offset),
                a.rs as isize,
                a.cs as isize,
                b.data.as_ptr().add(b.offset),
                b.rs as isize,
                b.cs as isize,
                beta,
                c.data.as_mut_ptr().add(c.offset),
                c.rs as isize,
                c.cs as isize,
            );
        }
    }

    fn for_each_chunk(&self, data: &mut [f32], chunk: usize, f: &(dyn Fn(usize, &mut [f32]) + Sync)) {
        data.par_chunks_mut(chunk.max(1)).enumerate().for_each(|(i, c)| f(i, c));
    }
}
