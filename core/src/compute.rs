//! The compute trait: the two things a faster backend replaces (matrix products and parallel
//! loops over disjoint chunks), and [`Scalar`], the single-threaded reference.

use crate::ops::activation::Activation;
use crate::ops::norm::{GroupNorm, GroupStats};
use crate::tensor::Weight;

/// A read-only strided matrix inside a slice: element `(i, j)` is
/// `data[offset + i * rs + j * cs]`.
#[derive(Clone, Copy, Debug)]
pub struct MatRef<'a> {
    pub data: &'a [f32],
    pub offset: usize,
    pub rs: usize,
    pub cs: usize,
}

/// A writable strided matrix inside a slice, addressed like [`MatRef`].
/// Distinct `(i, j)` in range must map to distinct elements.
#[derive(Debug)]
pub struct MatMut<'a> {
    pub data: &'a mut [f32],
    pub offset: usize,
    pub rs: usize,
    pub cs: usize,
}

impl<'a> MatRef<'a> {
    /// A contiguous row-major `[rows, cols]` matrix starting at `data[0]`.
    pub fn rows(data: &'a [f32], cols: usize) -> Self {
        MatRef { data, offset: 0, rs: cols, cs: 1 }
    }

    /// The transpose of a row-major `[rows, cols]` matrix (a `[cols, rows]` view).
    pub fn transposed(data: &'a [f32], cols: usize) -> Self {
        MatRef { data, offset: 0, rs: 1, cs: cols }
    }

    /// Index of the last element of an `m × n` view, for bounds checks.
    pub fn last(&self, m: usize, n: usize) -> usize {
        self.offset + (m - 1) * self.rs + (n - 1) * self.cs
    }
}

impl<'a> MatMut<'a> {
    /// A contiguous row-major `[rows, cols]` matrix starting at `data[0]`.
    pub fn rows(data: &'a mut [f32], cols: usize) -> Self {
        MatMut { data, offset: 0, rs: cols, cs: 1 }
    }
}

/// A weight matrix `B` (`k × n`) inside a weight tensor: element `(p, j)` is the stored value at
/// `offset + p·rs + j·cs`, times `scale[j]` for int8 (column `j` is an output channel).
/// `slot`: which of its model's matrices this is ([`crate::tensor::Numbered`]), for a backend
/// that packed them at load; `None` for one that is not a numbered layer's.
#[derive(Clone, Copy, Debug)]
pub struct WeightMat<'a> {
    pub weight: Weight<'a>,
    pub offset: usize,
    pub rs: usize,
    pub cs: usize,
    pub slot: Option<u32>,
}

impl<'a> WeightMat<'a> {
    /// An unnumbered view.
    pub fn new(weight: Weight<'a>, offset: usize, rs: usize, cs: usize) -> Self {
        WeightMat { weight, offset, rs, cs, slot: None }
    }
}

impl WeightMat<'_> {
    /// Element `(p, j)` as f32 (dequantised: the same product for every backend).
    #[inline]
    pub fn at(&self, p: usize, j: usize) -> f32 {
        let i = self.offset + p * self.rs + j * self.cs;
        match self.weight {
            Weight::F32(d) => d[i],
            Weight::F16(d) => d[i].to_f32(),
            Weight::I8 { q, scale } => q[i] as f32 * scale[j],
        }
    }
}

/// One matrix product as a layer hands it to a backend: `C ← A·B`, or `C ← C + A·B` when
/// `accumulate`, with `A` `m × k`, `B` `k × n`, `C` `m × n`; then, when there is one, `bias`
/// (`[n]`) added to every row of C (`c = (c + a·b) + bias`, the bits of the product and then
/// that pass, which a backend may fold into its product's last write of C). `B` is a weight in
/// any stored type ([`WeightMat`], the default) or an activation ([`MatRef`]). `C` must not
/// alias `A` or `B` (the borrow rules see to it).
#[derive(Debug)]
pub struct Product<'a, B = WeightMat<'a>> {
    pub m: usize,
    pub k: usize,
    pub n: usize,
    pub a: MatRef<'a>,
    pub b: B,
    pub c: MatMut<'a>,
    pub accumulate: bool,
    pub bias: Option<&'a [f32]>,
}

impl<'a, B> Product<'a, B> {
    /// `C ← A·B` (`accumulate` false, no bias).
    pub fn new(m: usize, k: usize, n: usize, a: MatRef<'a>, b: B, c: MatMut<'a>) -> Self {
        Product { m, k, n, a, b, c, accumulate: false, bias: None }
    }

    /// The same product adding into C when `accumulate`.
    pub fn accumulate(self, accumulate: bool) -> Self {
        Product { accumulate, ..self }
    }

    /// The same product with `bias` added to every row after it.
    pub fn bias(self, bias: Option<&'a [f32]>) -> Self {
        Product { bias, ..self }
    }

    /// The same product with `b` read as B (another form of the same matrix: a packed copy).
    pub fn with_b<C>(self, b: C) -> Product<'a, C> {
        let Product { m, k, n, a, c, accumulate, bias, .. } = self;
        Product { m, k, n, a, b, c, accumulate, bias }
    }

    /// The product alone, without its bias, and the bias: for a backend that adds the bias
    /// as a pass of its own ([`add_bias`]) on the C it gets back.
    pub fn split_bias(self) -> (Self, Option<&'a [f32]>) {
        let bias = self.bias;
        (Product { bias: None, ..self }, bias)
    }
}

/// A convolution's taps as one call ([`Compute::gemm_taps`]): `C ← C + Σ_t A_t·B_t` over `terms`
/// (at most [`MAX_TERMS`]), each term adding its `m × k · k × n` product into C's rows
/// `c_row0 ..` (C `[rows, n]` row-major, all of `c`). Before the terms, every row of C is set
/// to `bias` (`[n]`) — or has it added when `accumulate` — when there is one, and is zeroed
/// when there is none and not `accumulate`.
#[derive(Debug)]
pub struct Taps<'a> {
    pub k: usize,
    pub n: usize,
    pub terms: &'a [Term<'a>],
    pub c: &'a mut [f32],
    pub accumulate: bool,
    pub bias: Option<&'a [f32]>,
}

impl Taps<'_> {
    /// What C holds before the terms add into it (the bits of [`set_bias_rows`], or zeros).
    pub fn start(&mut self) {
        match self.bias {
            Some(bias) => set_bias_rows(bias, self.accumulate, self.c),
            None if !self.accumulate => self.c.fill(0.0),
            None => {}
        }
    }
}

/// The scalar reference product for any weight type: `C ← (C +) A·B (+ bias)`, dequantising
/// `B` one element at a time.
pub fn gemm_weight_scalar(p: Product) {
    let Product { m, k, n, a, b, c, accumulate, bias } = p;
    if m == 0 || n == 0 {
        return;
    }
    check_gemm_weight(m, k, n, &a, &b, &c);
    for i in 0..m {
        for j in 0..n {
            let mut acc = 0.0f32;
            for p in 0..k {
                acc += a.data[a.offset + i * a.rs + p * a.cs] * b.at(p, j);
            }
            let dst = &mut c.data[c.offset + i * c.rs + j * c.cs];
            *dst = if accumulate { *dst + acc } else { acc };
        }
    }
    if let Some(bias) = bias {
        add_bias(m, n, bias, c);
    }
}

/// [`check_gemm`] for a weight B.
pub fn check_gemm_weight(m: usize, k: usize, n: usize, a: &MatRef, b: &WeightMat, c: &MatMut) {
    if m == 0 || n == 0 {
        return;
    }
    assert!(c.offset + (m - 1) * c.rs + (n - 1) * c.cs < c.data.len(), "gemm: C out of bounds");
    if k > 0 {
        assert!(a.last(m, k) < a.data.len(), "gemm: A out of bounds");
        assert!(b.offset + (k - 1) * b.rs + (n - 1) * b.cs < b.weight.len(), "gemm: B out of bounds");
    }
}

/// Panics unless the `m × k · k × n → m × n` views lie inside their slices. A failure here is
/// a bug in the caller inside this crate, never a consequence of user input.
pub fn check_gemm(m: usize, k: usize, n: usize, a: &MatRef, b: &MatRef, c: &MatMut) {
    if m == 0 || n == 0 {
        return;
    }
    assert!(c.offset + (m - 1) * c.rs + (n - 1) * c.cs < c.data.len(), "gemm: C out of bounds");
    if k > 0 {
        assert!(a.last(m, k) < a.data.len(), "gemm: A out of bounds");
        assert!(b.last(k, n) < b.data.len(), "gemm: B out of bounds");
    }
}

/// What the layers need from a backend.
///
/// Implementations must give results that do not depend on the number of threads, so that a
/// seed gives the same motion everywhere.
pub trait Compute: Sync {
    /// A product of two activations (`B` a [`MatRef`]), as [`Product`] says.
    fn gemm(&self, p: Product<MatRef>);

    /// A product by a weight in any stored type, as [`Product`] says. The default sends f32
    /// weights to [`Compute::gemm`] and runs the scalar reference for f16 and int8.
    fn gemm_weight(&self, p: Product) {
        match p.b.weight {
            Weight::F32(data) => {
                let b = MatRef { data, offset: p.b.offset, rs: p.b.rs, cs: p.b.cs };
                self.gemm(p.with_b(b))
            }
            _ => gemm_weight_scalar(p),
        }
    }

    /// A convolution's taps, as [`Taps`] says: for every element the terms are added in order,
    /// so the bits are those of [`Taps::start`] and then the terms' [`Compute::gemm_weight`]
    /// calls (accumulating) one after another — one call a backend may run as one parallel
    /// job, its start inside it.
    fn gemm_taps(&self, mut t: Taps) {
        t.start();
        let (k, n) = (t.k, t.n);
        for term in t.terms {
            let c = MatMut { data: &mut *t.c, offset: term.c_row0 * n, rs: n, cs: 1 };
            self.gemm_weight(Product::new(term.m, k, n, term.a, term.b, c).accumulate(true));
        }
    }

    /// Call `f(i, chunk)` for each `chunk`-long piece `i` of `data` (the last may be shorter),
    /// in any order and on any thread.
    fn for_each_chunk(&self, data: &mut [f32], chunk: usize, f: &(dyn Fn(usize, &mut [f32]) + Sync));

    /// `f(i, [a_i, b_i, c_i])` for each item `i < items`, where `x_i` is the `i`-th `len`-long
    /// piece of each `(x, len)` of `bufs` (each at least `items · len` long), in any order and
    /// on any thread: the items of a batched call side by side. Each item's result must not
    /// depend on where it runs.
    fn for_each_item(&self, items: usize, bufs: [(&mut [f32], usize); 3], f: &(dyn Fn(usize, [&mut [f32]; 3]) + Sync)) {
        for_each_item_in_order(items, bufs, f);
    }

    /// `xs ← f(xs)` on the calling thread. A backend may compile [`Activation::apply`] for
    /// wider vectors; the results must be its bits (the conformance suite compares them).
    fn activation(&self, f: Activation, xs: &mut [f32]) {
        f.apply(xs);
    }

    /// `norm`'s statistics over `x` `[frames, channels]` on the calling thread. A backend may
    /// compile [`GroupNorm::stats`] for wider vectors; the results must be its bits.
    fn group_stats(&self, norm: &GroupNorm, x: &[f32], frames: usize) -> GroupStats {
        norm.stats(x, frames)
    }

    /// One attention head on the calling thread: `out ← softmax(q·kᵀ) · v`, `scores` at least
    /// `queries × keys` floats of scratch, `out` `[queries, dh]` row-major. The default is
    /// [`attention_head_unfused`]; a backend may run it in blocks of queries, but the bits
    /// must be those of its own products and activation run one after another.
    fn attention_head(&self, head: AttentionHead, scores: &mut [f32], out: &mut [f32]) {
        attention_head_unfused(self, head, scores, out);
    }
}

/// Every `bias.len()`-long row of `c` set to `bias`, or `bias` added to it ([`add_bias`])
/// when `accumulate`.
pub fn set_bias_rows(bias: &[f32], accumulate: bool, c: &mut [f32]) {
    let n = bias.len().max(1);
    if accumulate {
        add_bias(c.len() / n, bias.len(), bias, MatMut::rows(c, n));
    } else {
        c.chunks_exact_mut(n).for_each(|row| row.copy_from_slice(bias));
    }
}

/// `c ← c + bias` on every one of C's `m` rows (`bias` `[n]`), element by element (a row
/// at a time when its elements are contiguous, so the loop vectorises).
pub fn add_bias(m: usize, n: usize, bias: &[f32], c: MatMut) {
    let bias = &bias[..n];
    if n == 0 {
        return;
    }
    for i in 0..m {
        let row = c.offset + i * c.rs;
        if c.cs == 1 {
            c.data[row..row + n].iter_mut().zip(bias).for_each(|(v, b)| *v += b);
        } else {
            bias.iter().enumerate().for_each(|(j, b)| c.data[row + j * c.cs] += b);
        }
    }
}

/// One head of [`crate::nn::attention::attend`]: `q` `[queries, dh]`, `k` and `v`
/// `[keys, dh]` (strided views into the projections), `softmax` an [`Activation::Softmax`]
/// over `keys`-long rows.
#[derive(Clone, Copy, Debug)]
pub struct AttentionHead<'a> {
    pub q: MatRef<'a>,
    pub k: MatRef<'a>,
    pub v: MatRef<'a>,
    pub queries: usize,
    pub keys: usize,
    pub dh: usize,
    pub softmax: Activation<'a>,
}

/// [`Compute::attention_head`] as three calls: the scores product (B = kᵀ), the softmax over
/// all the scores, the product by `v`.
pub fn attention_head_unfused<C: Compute + ?Sized>(cx: &C, h: AttentionHead, scores: &mut [f32], out: &mut [f32]) {
    let (queries, keys, dh) = (h.queries, h.keys, h.dh);
    let scores = &mut scores[..queries * keys];
    let kt = MatRef { data: h.k.data, offset: h.k.offset, rs: h.k.cs, cs: h.k.rs };
    cx.gemm(Product::new(queries, dh, keys, h.q, kt, MatMut::rows(scores, keys)));
    cx.activation(h.softmax, scores);
    cx.gemm(Product::new(queries, keys, dh, MatRef::rows(scores, keys), h.v, MatMut::rows(out, dh)));
}

/// The most terms of one [`Compute::gemm_taps`] (a convolution's taps: kernels are at
/// most 31).
pub const MAX_TERMS: usize = 32;

/// One term of [`Taps`]: `A` `m × k` times `B`, into C's rows
/// `c_row0 .. c_row0 + m`.
#[derive(Clone, Copy, Debug)]
pub struct Term<'a> {
    pub m: usize,
    pub a: MatRef<'a>,
    pub b: WeightMat<'a>,
    pub c_row0: usize,
}

/// [`Compute::for_each_item`] on the calling thread, items in order.
pub fn for_each_item_in_order(
    items: usize,
    bufs: [(&mut [f32], usize); 3],
    f: &(dyn Fn(usize, [&mut [f32]; 3]) + Sync),
) {
    let [(a, al), (b, bl), (c, cl)] = bufs;
    assert!(a.len() >= items * al && b.len() >= items * bl && c.len() >= items * cl, "for_each_item: short buffer");
    let (mut a, mut b, mut c) = (a, b, c);
    for i in 0..items {
        let (ai, ar) = core::mem::take(&mut a).split_at_mut(al);
        let (bi, br) = core::mem::take(&mut b).split_at_mut(bl);
        let (ci, cr) = core::mem::take(&mut c).split_at_mut(cl);
        f(i, [ai, bi, ci]);
        (a, b, c) = (ar, br, cr);
    }
}

/// The reference backend: one thread, a plain triple loop, f32 accumulation in `k` order.
#[derive(Clone, Copy, Debug, Default)]
pub struct Scalar;

impl Compute for Scalar {
    fn gemm(&self, p: Product<MatRef>) {
        let Product { m, k, n, a, b, c, accumulate, bias } = p;
        check_gemm(m, k, n, &a, &b, &c);
        for i in 0..m {
            for j in 0..n {
                let mut acc = 0.0f32;
                for p in 0..k {
                    acc += a.data[a.offset + i * a.rs + p * a.cs] * b.data[b.offset + p * b.rs + j * b.cs];
                }
                let dst = &mut c.data[c.offset + i * c.rs + j * c.cs];
                *dst = if accumulate { *dst + acc } else { acc };
            }
        }
        if let Some(bias) = bias {
            add_bias(m, n, bias, c);
        }
    }

    fn for_each_chunk(&self, data: &mut [f32], chunk: usize, f: &(dyn Fn(usize, &mut [f32]) + Sync)) {
        for (i, piece) in data.chunks_mut(chunk.max(1)).enumerate() {
            f(i, piece);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn strided_gemm_matches_hand_product() {
        // A = [[1,2,3],[4,5,6]], B = Aᵀ read through strides: A·Aᵀ = [[14,32],[32,77]]
        let a = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
        let mut c = [1.0f32; 4];
        Scalar.gemm(
            Product::new(2, 3, 2, MatRef::rows(&a, 3), MatRef::transposed(&a, 3), MatMut::rows(&mut c, 2))
                .accumulate(true),
        );
        assert_eq!(c, [15.0, 33.0, 33.0, 78.0]);
        Scalar.gemm(Product::new(2, 3, 2, MatRef::rows(&a, 3), MatRef::transposed(&a, 3), MatMut::rows(&mut c, 2)));
        assert_eq!(c, [14.0, 32.0, 32.0, 77.0]);
    }

    #[test]
    fn chunks_cover_everything_once() {
        let mut d = [0.0f32; 10];
        Scalar.for_each_chunk(&mut d, 4, &|i, c| c.iter_mut().for_each(|x| *x += i as f32 + 1.0));
        assert_eq!(d, [1.0, 1.0, 1.0, 1.0, 2.0, 2.0, 2.0, 2.0, 3.0, 3.0]);
    }
}
