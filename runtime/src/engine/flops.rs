//! A backend wrapper that counts the floating-point operations of the products it passes on
//! (2·m·k·n each: a multiply and an add), for `mofusion bench`'s GFLOP/s figure.

use mofusion_core::{Compute, MatRef, Product, Taps};
use std::sync::atomic::{AtomicU64, Ordering};

pub struct CountFlops<'a> {
    pub inner: &'a dyn Compute,
    flops: AtomicU64,
}

impl<'a> CountFlops<'a> {
    pub fn new(inner: &'a dyn Compute) -> Self {
        CountFlops { inner, flops: AtomicU64::new(0) }
    }

    /// Operations counted so far.
    pub fn flops(&self) -> u64 {
        self.flops.load(Ordering::Relaxed)
    }

    fn add(&self, m: usize, k: usize, n: usize) {
        self.flops.fetch_add(2 * (m * k * n) as u64, Ordering::Relaxed);
    }
}

impl Compute for CountFlops<'_> {
    fn gemm(&self, p: Product<MatRef>) {
        self.add(p.m, p.k, p.n);
        self.inner.gemm(p);
    }

    fn gemm_weight(&self, p: Product) {
        self.add(p.m, p.k, p.n);
        self.inner.gemm_weight(p);
    }

    fn for_each_chunk(&self, data: &mut [f32], chunk: usize, f: &(dyn Fn(usize, &mut [f32]) + Sync)) {
        self.inner.for_each_chunk(data, chunk, f);
    }

    fn activation(&self, f: mofusion_core::nn::Activation, xs: &mut [f32]) {
        self.inner.activation(f, xs);
    }

    fn gemm_taps(&self, t: Taps) {
        t.terms.iter().for_each(|term| self.add(term.m, t.k, t.n));
        self.inner.gemm_taps(t);
    }

    fn for_each_item(&self, items: usize, bufs: [(&mut [f32], usize); 3], f: &(dyn Fn(usize, [&mut [f32]; 3]) + Sync)) {
        self.inner.for_each_item(items, bufs, f);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mofusion_core::{MatMut, Scalar};

    #[test]
    fn counts_two_operations_per_multiply_add() {
        let (a, b) = ([1.0f32; 6], [1.0f32; 12]);
        let mut c = [0.0f32; 8];
        let cx = CountFlops::new(&Scalar);
        cx.gemm(Product::new(2, 3, 4, MatRef::rows(&a, 3), MatRef::rows(&b, 4), MatMut::rows(&mut c, 4)));
        assert_eq!(cx.flops(), 48);
        assert_eq!(c, [3.0; 8]);
    }
}
