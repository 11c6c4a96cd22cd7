//! [`mofusion_core::Compute::gemm_taps`] as one parallel job: a convolution's taps, each
//! task taking a band of C's rows (or, when the bands would be uneven, a group of column
//! panels) and running every term over it, terms in order (the same bits as one product after
//! another, with one hand-off instead of one per tap).

use super::panels::{InPlace, Packed, PackedData, Strided};
use super::split::Split;
use super::taps::{add_band, tap_rows};
use super::{block, block_int8, int8, Isa, Out, MC_STRIPS};
use crate::engine::pool::Pool;
use core::ops::Range;
use half::f16;
use mofusion_core::compute::{check_gemm_weight, set_bias_rows, Taps, WeightMat, MAX_TERMS};
use mofusion_core::tensor::Weight;
use mofusion_core::{MatMut, MatRef};

/// An int8 B of no columns: the filler of unused term slots (never read).
static NONE: int8::InPlace<'static> = int8::InPlace { data: &[], scale: &[], panels: 0, nr: 0 };

/// A term's B in its kernel family: packed per use, or packed at load.
enum TermB<'a> {
    F32(Strided<'a, f32>),
    F32Packed(InPlace<'a, f32>),
    F16(Strided<'a, f16>),
    F16Packed(InPlace<'a, f16>),
    Int8(int8::Strided<'a>),
    Int8Packed(int8::InPlace<'a>),
}

impl<'a> TermB<'a> {
    fn new(isa: Isa, b: &WeightMat<'a>, k: usize, n: usize, packed: Option<&'a Packed>) -> TermB<'a> {
        let nr = isa.nr();
        let (offset, rs, cs) = (b.offset, b.rs, b.cs);
        match (packed.filter(|p| p.isa == isa && p.k == k && p.n == n).map(|p| &p.data), b.weight) {
            (Some(PackedData::F32(data)), _) => TermB::F32Packed(InPlace { data, panels: n.div_ceil(nr), nr }),
            (Some(PackedData::F16(data)), _) => TermB::F16Packed(InPlace { data, panels: n.div_ceil(nr), nr }),
            (Some(PackedData::Int8 { q, scale }), _) => {
                TermB::Int8Packed(int8::InPlace { data: q, scale, panels: n.div_ceil(nr), nr })
            }
            (None, Weight::F32(data)) => TermB::F32(Strided { data, offset, rs, cs, n, nr }),
            (None, Weight::F16(data)) => TermB::F16(Strided { data, offset, rs, cs, n, nr }),
            (None, Weight::I8 { q, scale }) => TermB::Int8(int8::Strided { q, scale, offset, rs, cs, k, n, nr }),
        }
    }

    /// Rows `rows` × column panels `panels` of this term's product added into C (from the
    /// term's first row), in row blocks the kernels' buffers hold.
    fn add(
        &self,
        isa: Isa,
        mr: usize,
        a: &MatRef,
        out: Out,
        rows: Range<usize>,
        panels: Range<usize>,
        k: usize,
        n: usize,
    ) {
        let mc = mr * MC_STRIPS;
        for r0 in rows.clone().step_by(mc) {
            let r = r0..(r0 + mc).min(rows.end);
            match self {
                TermB::F32(b) => block(isa, mr, a, b, out, r, panels.clone(), k, n, true),
                TermB::F32Packed(b) => block(isa, mr, a, b, out, r, panels.clone(), k, n, true),
                TermB::F16(b) => block(isa, mr, a, b, out, r, panels.clone(), k, n, true),
                TermB::F16Packed(b) => block(isa, mr, a, b, out, r, panels.clone(), k, n, true),
                TermB::Int8(b) => block_int8(isa, mr, a, b, out, r, panels.clone(), k, n, true),
                TermB::Int8Packed(b) => block_int8(isa, mr, a, b, out, r, panels.clone(), k, n, true),
            }
        }
    }
}

/// A convolution's taps, as [`Taps`] says, B of each term packed at load when `packed` has
/// it; each task sets its own part of C (the bias, or zeros) before its products.
pub fn gemm_taps<'a>(pool: &Pool, isa: Isa, t: Taps<'a>, packed: &dyn Fn(&WeightMat<'a>) -> Option<&'a Packed>) {
    let Taps { k, n, terms, c, accumulate, bias } = t;
    let bias = match bias {
        Some(b) => Some((b, accumulate)),
        None if !accumulate => {
            // no bias and nothing to add to: C starts at zero
            c.fill(0.0);
            None
        }
        None => None,
    };
    assert!(terms.len() <= MAX_TERMS, "gemm_taps: {} terms", terms.len());
    for t in terms {
        check_gemm_weight(t.m, k, n, &t.a, &t.b, &MatMut { data: &mut *c, offset: t.c_row0 * n, rs: n, cs: 1 });
    }
    if n == 0 {
        return;
    }
    if let Some((b, _)) = bias {
        assert!(b.len() >= n && c.len().is_multiple_of(n), "gemm_taps: a bias of {} for {n} columns", b.len());
    }
    let rows = terms.iter().map(|t| t.c_row0 + t.m).max().unwrap_or(0);
    // C's rows past every term's (none for a convolution, which its centre tap covers) take
    // the bias with the last band or with every column group
    let all_rows = if bias.is_some() { rows.max(c.len() / n) } else { rows };
    let work: usize = terms.iter().map(|t| t.m * k.max(1) * n).sum();
    let bs: [Option<TermB>; MAX_TERMS] =
        core::array::from_fn(|i| terms.get(i).map(|t| TermB::new(isa, &t.b, k, n, packed(&t.b))));
    let (mr, panels, nr) = (isa.mr_for(rows), n.div_ceil(isa.nr()), isa.nr());
    let out = Out { ptr: c.as_mut_ptr(), rs: n, cs: 1, bias: core::ptr::null() };
    // each task sets its part of C first: the bias (C's rows past the terms' with the last
    // row block), or nothing
    let first = |r: &Range<usize>, cols: &Range<usize>| {
        if let Some((b, accumulate)) = bias {
            let r = if r.end == rows { r.start..all_rows } else { r.clone() };
            set_bias(out, b, accumulate, r, (cols.start * nr).min(n)..(cols.end * nr).min(n));
        }
    };
    if rows == 0 {
        return first(&(0..0), &(0..panels));
    }
    // int8 taps of one convolution: the input quantised once for all taps
    let int8: [Option<&dyn int8::PairPanels>; MAX_TERMS] = core::array::from_fn(|i| match &bs[i] {
        Some(TermB::Int8(b)) => Some(b as &dyn int8::PairPanels),
        Some(TermB::Int8Packed(b)) => Some(b as &dyn int8::PairPanels),
        _ => None,
    });
    let all_int8 = int8[..terms.len()].iter().all(Option::is_some);
    if let Some(taps) = tap_rows(terms, k, mr).filter(|_| all_int8) {
        let bs: [&dyn int8::PairPanels; MAX_TERMS] = core::array::from_fn(|i| int8[i].unwrap_or(&NONE));
        let (bs, taps) = (&bs[..terms.len()], &taps[..terms.len()]);
        // the input rows a task takes are quantised by it: whole rows where they split evenly
        let split = Split::new(pool, isa, mr, rows, panels, work, true);
        return split.run(pool, mr, rows, panels, &|r, cols, mr| {
            first(&r, &cols);
            add_band(isa, mr, terms, taps, bs, out, r, cols, k, n);
        });
    }
    let split = Split::new(pool, isa, mr, rows, panels, work, false);
    split.run(pool, mr, rows, panels, &|r, cols, mr| {
        first(&r, &cols);
        for (t, b) in terms.iter().zip(bs.iter().flatten()) {
            let (lo, hi) = (r.start.max(t.c_row0), r.end.min(t.c_row0 + t.m));
            if lo < hi {
                let at = out.shifted(t.c_row0 * n);
                b.add(isa, mr, &t.a, at, lo - t.c_row0..hi - t.c_row0, cols.clone(), k, n);
            }
        }
    });
}

/// C's `rows × cols` (C `[_, n]` row-major, at `out`) set to the bias of their columns, or the
/// bias added when `accumulate`.
fn set_bias(out: Out, bias: &[f32], accumulate: bool, rows: Range<usize>, cols: Range<usize>) {
    let bias = &bias[cols.clone()];
    for i in rows {
        // SAFETY: row i's columns `cols` lie inside C (the caller's rows and columns are C's)
        // and belong to this task alone
        let row = unsafe { core::slice::from_raw_parts_mut(out.ptr.add(i * out.rs + cols.start), cols.len()) };
        set_bias_rows(bias, accumulate, row);
    }
}
