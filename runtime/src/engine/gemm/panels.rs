//! B's panels: `NR` columns × a k block, p-major (`[kc, NR]`), zero past the last column;
//! packed per use from a strided view, or once at load ([`Packed`]) in the stored type.

use super::arena::{self, Arena, Buf};
use super::isa::Isa;
use super::kernels::Elem;
use super::KC;
use core::mem::MaybeUninit;
use half::f16;
use mofusion_core::compute::WeightMat;
use mofusion_core::tensor::Weight;
use mofusion_core::MatRef;
use std::sync::Arc;

/// Where a product's B panels come from.
pub trait Panels<T: Elem>: Sync {
    /// Rows `k0..k0 + kc` of panel `panel` (columns `panel·nr ..`): `kc · nr` elements, in
    /// place or packed into `buf` (at least `kc · nr` long).
    fn panel(&self, panel: usize, k0: usize, kc: usize, buf: &mut [MaybeUninit<T>]) -> *const T;
}

/// B read through strides: element (p, j) at `data[offset + p·rs + j·cs]`.
pub struct Strided<'a, T> {
    pub data: &'a [T],
    pub offset: usize,
    pub rs: usize,
    pub cs: usize,
    pub n: usize,
    pub nr: usize,
}

impl<'a> Strided<'a, f32> {
    pub fn f32(b: MatRef<'a>, n: usize, nr: usize) -> Self {
        Strided { data: b.data, offset: b.offset, rs: b.rs, cs: b.cs, n, nr }
    }
}

impl<T: Elem> Panels<T> for Strided<'_, T> {
    fn panel(&self, panel: usize, k0: usize, kc: usize, buf: &mut [MaybeUninit<T>]) -> *const T {
        let (nr, j0) = (self.nr, panel * self.nr);
        let cols = nr.min(self.n - j0);
        let buf = &mut buf[..kc * nr];
        if kc > 0 && cols > 0 {
            // every element read lies in `data` (one check for the panel, not one each)
            let last = self.offset + (k0 + kc - 1) * self.rs + (j0 + cols - 1) * self.cs;
            assert!(last < self.data.len(), "gemm: B out of bounds");
        }
        if self.cs == 1 {
            // rows of B in place: a copy per row, zeros past the last column
            for (p, row) in buf.chunks_exact_mut(nr).enumerate() {
                let base = self.offset + (k0 + p) * self.rs + j0;
                for (v, &x) in row.iter_mut().zip(&self.data[base..base + cols]) {
                    *v = MaybeUninit::new(x);
                }
                row[cols..].iter_mut().for_each(|v| *v = MaybeUninit::new(T::ZERO));
            }
        } else {
            // columns of B in place (a transposed view: kᵀ of attention): a column at a time,
            // its kc elements contiguous when rs = 1
            for jj in 0..nr {
                if jj < cols {
                    let base = self.offset + k0 * self.rs + (j0 + jj) * self.cs;
                    for p in 0..kc {
                        buf[p * nr + jj] = MaybeUninit::new(self.data[base + p * self.rs]);
                    }
                } else {
                    (0..kc).for_each(|p| buf[p * nr + jj] = MaybeUninit::new(T::ZERO));
                }
            }
        }
        buf.as_ptr() as *const T
    }
}

/// A weight matrix packed once for one instruction set's panel width: f32 and f16 in their
/// stored type ([`InPlace`]'s layout); int8 in the int8 kernels' pairs, the same way.
#[derive(Debug)]
pub struct Packed {
    pub isa: Isa,
    pub k: usize,
    pub n: usize,
    pub data: PackedData,
}

#[derive(Debug)]
pub enum PackedData {
    F32(Buf<f32>),
    F16(Buf<f16>),
    /// int8 in pairs for the [`super::int8`] kernels (`[k blocks][panels][kc rounded up to
    /// even][nr]`), with the per-channel scales padded to whole panels.
    Int8 {
        q: Buf<i8>,
        scale: Vec<f32>,
    },
}

/// `b` packed into `out` (`panels · k · nr` elements).
fn pack_into<T: Elem>(data: &[T], b: &WeightMat, k: usize, n: usize, nr: usize, out: &mut [T]) {
    let panels = n.div_ceil(nr);
    let src = Strided { data, offset: b.offset, rs: b.rs, cs: b.cs, n, nr };
    for k0 in (0..k).step_by(KC) {
        let kc = KC.min(k - k0);
        for panel in 0..panels {
            let at = InPlace::<T>::start(panels, nr, panel, k0, kc);
            // SAFETY: MaybeUninit<T> has T's layout and every element is initialised already
            let buf = unsafe { &mut *(&mut out[at..at + kc * nr] as *mut [T] as *mut [MaybeUninit<T>]) };
            src.panel(panel, k0, kc, buf);
        }
    }
}

impl Packed {
    /// Elements of `b`'s packed copy for `isa` (int8: the pairs, not the scales) and one
    /// element's bytes.
    fn elements(isa: Isa, b: &WeightMat, k: usize, n: usize) -> (usize, usize) {
        let cols = n.div_ceil(isa.nr()) * isa.nr();
        match b.weight {
            Weight::F32(_) => (cols * k, 4),
            Weight::F16(_) => (cols * k, 2),
            Weight::I8 { .. } => (cols * 2 * k.div_ceil(2), 1),
        }
    }

    /// `b` (`k × n`) packed for `isa`'s kernels, in an arena of its own.
    pub fn new(isa: Isa, b: &WeightMat, k: usize, n: usize) -> Packed {
        let mut one = Self::all_in_arena(isa, &[(*b, k, n)]);
        one.pop().expect("one matrix packed")
    }

    /// Every matrix of `list` (`(b, k, n)`) packed for `isa`, their elements in one
    /// [`Arena`] (huge pages where the system gives them).
    pub fn all_in_arena(isa: Isa, list: &[(WeightMat, usize, usize)]) -> Vec<Packed> {
        let sizes: Vec<(usize, usize)> = list.iter().map(|(b, k, n)| Self::elements(isa, b, *k, *n)).collect();
        let (at, len) = arena::layout(sizes.iter().map(|&(count, size)| count * size));
        let mut memory = Arena::new(len);
        for ((&(ref b, k, n), &(count, _)), &at) in list.iter().zip(&sizes).zip(&at) {
            match b.weight {
                Weight::F32(d) => pack_into(d, b, k, n, isa.nr(), memory.slice_mut(at, count)),
                Weight::F16(d) => pack_into(d, b, k, n, isa.nr(), memory.slice_mut(at, count)),
                Weight::I8 { q, scale } => Self::pack_int8(isa, q, scale, b, k, n, memory.slice_mut(at, count)),
            }
        }
        let memory = Arc::new(memory);
        list.iter()
            .zip(&sizes)
            .zip(&at)
            .map(|((&(ref b, k, n), &(count, _)), &at)| {
                let arena = memory.clone();
                let data = match b.weight {
                    Weight::F32(_) => PackedData::F32(Buf { arena, at, count, elem: core::marker::PhantomData }),
                    Weight::F16(_) => PackedData::F16(Buf { arena, at, count, elem: core::marker::PhantomData }),
                    Weight::I8 { scale, .. } => PackedData::Int8 {
                        q: Buf { arena, at, count, elem: core::marker::PhantomData },
                        scale: Self::scales(isa, scale, n),
                    },
                };
                Packed { isa, k, n, data }
            })
            .collect()
    }

    /// int8 `b` packed into `out` in the int8 kernels' pairs.
    fn pack_int8(isa: Isa, q: &[i8], scale: &[f32], b: &WeightMat, k: usize, n: usize, out: &mut [i8]) {
        let nr = isa.nr();
        let src = super::int8::Strided { q, scale, offset: b.offset, rs: b.rs, cs: b.cs, k, n, nr };
        super::int8::pack_into(&src, out);
    }

    /// int8 B's column scales padded with zeros to whole panels.
    fn scales(isa: Isa, scale: &[f32], n: usize) -> Vec<f32> {
        let mut s = scale[..n].to_vec();
        s.resize(n.div_ceil(isa.nr()) * isa.nr(), 0.0);
        s
    }

    /// Bytes held.
    pub fn bytes(&self) -> usize {
        match &self.data {
            PackedData::F32(d) => 4 * d.len(),
            PackedData::F16(d) => 2 * d.len(),
            PackedData::Int8 { q, scale } => q.len() + 4 * scale.len(),
        }
    }
}

/// A [`Packed`] matrix's panels, in place: k block by k block ([`KC`] rows), each block's
/// panels one after another (`[k blocks][panels][kc][nr]`), so a product reads B as one
/// sequential stream per k block (the prefetcher's best case: a panel-major layout jumped
/// k · nr elements from panel to panel).
pub struct InPlace<'a, T> {
    pub data: &'a [T],
    pub panels: usize,
    pub nr: usize,
}

impl<T> InPlace<'_, T> {
    /// Where rows `k0..k0 + kc` of panel `panel` start (k0 a multiple of [`KC`], kc the
    /// block's rows).
    pub fn start(panels: usize, nr: usize, panel: usize, k0: usize, kc: usize) -> usize {
        k0 * panels * nr + panel * kc * nr
    }
}

impl<T: Elem> Panels<T> for InPlace<'_, T> {
    fn panel(&self, panel: usize, k0: usize, kc: usize, _buf: &mut [MaybeUninit<T>]) -> *const T {
        let start = Self::start(self.panels, self.nr, panel, k0, kc);
        self.data[start..start + kc * self.nr].as_ptr()
    }
}

/// Rows `rows` (at most `mr`) of A's columns `k0..k0 + kc` as one `mr`-row strip, p-major,
/// zero past the last row; returns the packed `mr · kc` floats.
pub fn pack_strip<'p>(
    a: &MatRef,
    buf: &'p mut [MaybeUninit<f32>],
    rows: core::ops::Range<usize>,
    k0: usize,
    kc: usize,
    mr: usize,
) -> &'p [f32] {
    let (buf, n) = (&mut buf[..mr * kc], rows.len());
    assert!(n <= mr, "pack_strip: {n} rows for a strip of {mr}");
    if n > 0 && kc > 0 {
        // every element read lies in A (one check for the strip, not one each)
        let last = a.offset + (rows.end - 1) * a.rs + (k0 + kc - 1) * a.cs;
        assert!(last < a.data.len(), "gemm: A out of bounds");
    }
    let zero = MaybeUninit::new(0.0);
    if a.rs == 1 {
        // a transposed view (rows contiguous down a column): a column's rows at a time
        for (p, col) in buf.chunks_exact_mut(mr).enumerate() {
            let base = a.offset + rows.start + (k0 + p) * a.cs;
            for (v, &x) in col.iter_mut().zip(&a.data[base..base + n]) {
                *v = MaybeUninit::new(x);
            }
            col[n..].iter_mut().for_each(|v| *v = zero);
        }
    } else {
        for r in 0..mr {
            if r < n {
                let base = a.offset + (rows.start + r) * a.rs + k0 * a.cs;
                let row = &a.data[base..=base + (kc - 1) * a.cs];
                for (p, &x) in row.iter().step_by(a.cs).enumerate() {
                    buf[p * mr + r] = MaybeUninit::new(x);
                }
            } else {
                (0..kc).for_each(|p| buf[p * mr + r] = zero);
            }
        }
    }
    // SAFETY: the loops wrote all mr·kc elements (MaybeUninit<f32> has f32's layout)
    unsafe { &*(buf as *const [MaybeUninit<f32>] as *const [f32]) }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn same(a: &PackedData, b: &PackedData) -> bool {
        match (a, b) {
            (PackedData::F32(x), PackedData::F32(y)) => x.iter().map(|v| v.to_bits()).eq(y.iter().map(|v| v.to_bits())),
            (PackedData::F16(x), PackedData::F16(y)) => x.iter().map(|v| v.to_bits()).eq(y.iter().map(|v| v.to_bits())),
            (PackedData::Int8 { q: x, scale: s }, PackedData::Int8 { q: y, scale: t }) => **x == **y && s == t,
            _ => false,
        }
    }

    /// Matrices of every weight type, odd k and n (padded panels, an odd int8 pair) and a
    /// strided view, packed one by one and all into one arena: the same elements.
    #[test]
    fn an_arena_holds_what_each_matrix_packs_alone() {
        let f: Vec<f32> = (0..300 * 37).map(|i| (i as f32 * 0.37).sin()).collect();
        let h: Vec<f16> = f.iter().map(|&v| f16::from_f32(v)).collect();
        let q: Vec<i8> = (0..300 * 37).map(|i| (i * 7 % 255) as i8).collect();
        let scale: Vec<f32> = (0..300).map(|i| 1.0 + i as f32).collect();
        let row = |weight, rs, cs| WeightMat::new(weight, 0, rs, cs);
        let list = [
            (row(Weight::F32(&f), 37, 1), 300, 37),
            (row(Weight::I8 { q: &q, scale: &scale }, 1, 37), 37, 299),
            (row(Weight::F16(&h), 37, 1), 257, 19),
            (row(Weight::F32(&f), 1, 37), 37, 300),
            (row(Weight::I8 { q: &q, scale: &scale }, 37, 1), 299, 37),
        ];
        for isa in [Isa::Portable, Isa::detect()] {
            let together = Packed::all_in_arena(isa, &list);
            assert_eq!(together.len(), list.len());
            for ((b, k, n), p) in list.iter().zip(&together) {
                let alone = Packed::new(isa, b, *k, *n);
                assert!((p.k, p.n, p.bytes()) == (*k, *n, alone.bytes()), "{k} x {n}");
                assert!(same(&p.data, &alone.data), "{k} x {n} on {isa:?}");
            }
        }
    }
}
