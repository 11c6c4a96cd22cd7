//! A convolution's int8 taps over one band of output rows with the input quantised once: the
//! taps read the same input rows shifted by one frame each, and a row's 16-bit quantisation
//! does not depend on which tap reads it, so each input row is quantised once for all taps
//! (the per-term path quantised it once per tap: a fifth of the work for kernel 5).
//!
//! The same kernels, the same quantised values and the same order of additions (term by
//! term, each added to C) as [`super::block_int8`] one term after another: the same bits.

use super::int8::{self, PairPanels};
use super::kernels::Tile;
use super::{Isa, Out, KC, MAX_TERMS, MC_STRIPS, MR_MAX, NR_MAX};
use core::mem::MaybeUninit;
use core::ops::Range;
use mofusion_core::compute::Term;

/// Input rows one row block may need: its rows, the taps' span and a strip's overhang.
const ROWS: usize = MR_MAX * MC_STRIPS + 32;

/// Each term's first input row (term `t`'s A row `r` is input row `tap_rows(..)[t] + r` of the
/// shared input) when `terms` are taps of one stride-1 convolution over one
/// contiguous input (every A the same slice, row stride `k`, unit column stride, starting on
/// a row), `k` fits one k block and a row block of `mr`-row strips with the taps' shifts fits
/// the buffer; else None (the per-term path runs).
pub fn tap_rows(terms: &[Term], k: usize, mr: usize) -> Option<[usize; MAX_TERMS]> {
    let first = terms.first()?;
    if k == 0 || k > KC {
        return None;
    }
    let mut rows = [0usize; MAX_TERMS];
    let (mut lo, mut hi) = (isize::MAX, isize::MIN);
    for (r, t) in rows.iter_mut().zip(terms) {
        let same = core::ptr::eq(t.a.data, first.a.data);
        if !same || t.a.cs != 1 || t.a.rs != k || t.a.offset % k != 0 {
            return None;
        }
        *r = t.a.offset / k;
        // input row of output row i: i + shift
        let shift = *r as isize - t.c_row0 as isize;
        (lo, hi) = (lo.min(shift), hi.max(shift));
    }
    let spread = (hi - lo) as usize;
    (mr * MC_STRIPS + spread + mr <= ROWS).then_some(rows)
}

/// C's rows `band` (row-major, `n` wide, at `out`), column panels `panels`, plus every term's
/// product over them, the terms' int8 B panels in `bs` (term order), their inputs at `rows`
/// ([`tap_rows`] for the same `mr`).
pub fn add_band(
    isa: Isa,
    mr: usize,
    terms: &[Term],
    rows: &[usize],
    bs: &[&dyn PairPanels],
    out: Out,
    band: Range<usize>,
    panels: Range<usize>,
    k: usize,
    n: usize,
) {
    let data = terms[0].a.data;
    let input_rows = data.len() / k;
    let nr = isa.nr();
    let len = 2 * k.div_ceil(2);
    let pairs = k.div_ceil(2);
    let mut qbuf = [MaybeUninit::<i16>::uninit(); ROWS * KC];
    let mut scale = [0.0f32; ROWS];
    let mut bbuf = [MaybeUninit::<i8>::uninit(); KC * NR_MAX];
    let (regroup, mut regrouped) = (isa.regroup_int8(), [MaybeUninit::<i8>::uninit(); int8::REGROUP_MAX]);
    let mut row = [0.0f32; KC];
    let block = mr * MC_STRIPS;
    for c0 in band.clone().step_by(block) {
        let c1 = (c0 + block).min(band.end);
        // the input rows this block's strips read (whole strips: up to mr − 1 past a term's end)
        let span = |i: usize| {
            let t = &terms[i];
            let (lo, hi) = (c0.max(t.c_row0), c1.min(t.c_row0 + t.m));
            (lo < hi).then(|| (rows[i] + lo - t.c_row0, rows[i] + hi - t.c_row0 + mr - 1))
        };
        let (mut x0, mut x1) = (usize::MAX, 0);
        for i in 0..terms.len() {
            if let Some((a, b)) = span(i) {
                (x0, x1) = (x0.min(a), x1.max(b));
            }
        }
        if x0 >= x1 {
            continue;
        }
        // each input row once: quantised, or zeros (scale 0) past the input's end
        let a = mofusion_core::MatRef { data, offset: 0, rs: k, cs: 1 };
        for x in x0..x1 {
            let q = &mut qbuf[(x - x0) * len..(x - x0 + 1) * len];
            let s = &mut scale[x - x0..x - x0 + 1];
            let valid = if x < input_rows { x..x + 1 } else { x..x };
            int8::quantise_strip(&a, q, s, valid, 0, k, 1, &mut row);
        }
        for (i, t) in terms.iter().enumerate() {
            let (lo, hi) = (c0.max(t.c_row0), c1.min(t.c_row0 + t.m));
            if lo >= hi {
                continue;
            }
            let b = bs[i];
            // strips of mr rows, or of two heights covering the term's rows exactly
            // ([`Isa::mixed_strips`]; the same integers either way)
            let plan = isa.strips(mr, hi - lo);
            let (big, small) = (isa.kernel_int8(plan.big), isa.kernel_int8(plan.small));
            for panel in panels.clone() {
                let j0 = panel * nr;
                let bp = int8::kernel_panel(b, regroup, (panel, 0, k), &mut bbuf, &mut regrouped);
                for s in 0..plan.count() {
                    let (i0, h) = (lo + plan.above(s), plan.height(s));
                    let kernel = if s < plan.bigs { big } else { small };
                    let x = rows[i] + i0 - t.c_row0 - x0;
                    let tile: Tile = out.tile(i0, j0, h.min(hi - i0), nr.min(n - j0), true, b.scale(j0));
                    let strip = qbuf[x * len..].as_ptr() as *const i16;
                    // SAFETY: input rows x0 + x .. + h lie in the block's quantised rows (its
                    // span counts a strip's overhang of up to mr − 1 rows; h ≤ mr or the strip
                    // ends at the term's last row), the panel holds pairs × nr int8, the scales
                    // cover the strip's rows and the panel's columns, and the tile lies inside
                    // C within this task's band
                    unsafe { kernel(strip, pairs, bp, pairs, &tile, scale[x..].as_ptr()) };
                }
            }
        }
    }
}
