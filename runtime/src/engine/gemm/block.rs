//! One row block of C over some column panels: the loop every product runs, k block by k
//! block, panel by panel, strip by strip (see the module above for the order of the sums).
//! What differs between products is the row block's A side ([`RowBlock`]): f32 rows read in
//! place or packed ([`Rows`]), in place in strips of two heights ([`MixedRows`]), or quantised
//! for int8 B ([`QuantisedRows`]).

use super::int8::{self, PairPanels, Regroup, REGROUP_MAX};
use super::isa::{KernelFor, Strips};
use super::kernels::{Kernel, Strip};
use super::panels::{pack_strip, Panels};
use super::{Isa, Out, KC, MC_STRIPS, MR_MAX, NR_MAX};
use core::mem::MaybeUninit;
use core::ops::Range;
use mofusion_core::MatRef;

/// A row block's A side and B's panels, as the loop of [`run`] asks for them.
pub(super) trait RowBlock {
    /// B's element in a kernel's panel.
    type E;
    /// Strips of the block (each one kernel call a panel).
    fn strips(&self) -> usize;
    /// The strips' columns `k0 .. k0 + kc` made ready (packed, quantised, or nothing to do).
    fn prepare(&mut self, k0: usize, kc: usize);
    /// Rows `k0 .. k0 + kc` of B's panel `panel` as the kernels read it.
    fn panel(&mut self, panel: usize, k0: usize, kc: usize) -> *const Self::E;
    /// Strip `s` times the panel `bp` (rows `k0 .. k0 + kc`) into C's columns `j0 .. j0 + cols`.
    ///
    /// # Safety
    /// `bp` is the panel [`RowBlock::panel`] gave for this k block; C (`out`) holds the
    /// strip's rows and these columns, which belong to this task alone.
    unsafe fn multiply(
        &self,
        s: usize,
        bp: *const Self::E,
        k: (usize, usize),
        out: Out,
        cols: (usize, usize),
        add: bool,
    );
}

/// The loop: for each k block of [`KC`], the strips made ready, then for each panel every
/// strip's kernel; the first block sets C (or adds to it when `accumulate`), the others add,
/// the last adds the bias.
pub(super) fn run(
    rb: &mut impl RowBlock,
    out: Out,
    panels: Range<usize>,
    (k, n, nr): (usize, usize, usize),
    accumulate: bool,
) {
    debug_assert!(k > 0, "a product with k = 0 only sets C (gemm's `zero`)");
    for (kb, k0) in (0..k).step_by(KC).enumerate() {
        let kc = KC.min(k - k0);
        let add = accumulate || kb > 0;
        let out = out.for_block(k0, k);
        rb.prepare(k0, kc);
        for panel in panels.clone() {
            let j0 = panel * nr;
            let bp = rb.panel(panel, k0, kc);
            for s in 0..rb.strips() {
                // SAFETY: the panel is this k block's; C holds the block's rows and the
                // panel's columns, and they belong to this task (the caller's split)
                unsafe { rb.multiply(s, bp, (k0, kc), out, (j0, nr.min(n - j0)), add) };
            }
        }
    }
}

/// f32 rows in strips of `mr`: read in place when A's rows are contiguous (a last strip short
/// of `mr` read from `mr` rows before the block's end, its first sums skipped, when A has
/// them), else packed per k block.
pub(super) struct Rows<'a, T> {
    pub a: &'a MatRef<'a>,
    pub b: &'a dyn Panels<T>,
    pub kernel: Kernel<T>,
    pub mr: usize,
    pub rows: Range<usize>,
    /// The block's strips (kept: a division per kernel call costs a few percent of a small
    /// product), and the first one packed.
    pub strips: usize,
    pub packed_from: usize,
    /// A's packed strips and B's panel (the caller's stack: a row block's buffers are never
    /// moved).
    pub abuf: &'a mut [MaybeUninit<f32>],
    pub bbuf: &'a mut [MaybeUninit<T>],
}

impl<'a, T: KernelFor> Rows<'a, T> {
    pub fn new(
        isa: Isa,
        mr: usize,
        (a, b): (&'a MatRef<'a>, &'a dyn Panels<T>),
        rows: Range<usize>,
        (abuf, bbuf): (&'a mut [MaybeUninit<f32>], &'a mut [MaybeUninit<T>]),
    ) -> Self {
        let strips = rows.len().div_ceil(mr);
        let in_place = a.cs == 1;
        let packed_from = if in_place && rows.end >= mr {
            strips
        } else if in_place {
            rows.len() / mr
        } else {
            0
        };
        Rows { a, b, kernel: T::kernel(isa, mr), mr, rows, strips, packed_from, abuf, bbuf }
    }
}

impl<T: KernelFor> RowBlock for Rows<'_, T> {
    type E = T;

    fn strips(&self) -> usize {
        self.strips
    }

    fn prepare(&mut self, k0: usize, kc: usize) {
        let mr = self.mr;
        for s in self.packed_from..self.strips {
            let r0 = self.rows.start + s * mr;
            let r = r0..(r0 + mr).min(self.rows.end);
            pack_strip(self.a, &mut self.abuf[s * mr * kc..(s + 1) * mr * kc], r, k0, kc, mr);
        }
    }

    fn panel(&mut self, panel: usize, k0: usize, kc: usize) -> *const T {
        self.b.panel(panel, k0, kc, self.bbuf)
    }

    unsafe fn multiply(
        &self,
        s: usize,
        bp: *const T,
        (k0, kc): (usize, usize),
        out: Out,
        (j0, cols): (usize, usize),
        add: bool,
    ) {
        let (a, mr) = (self.a, self.mr);
        let i0 = self.rows.start + s * mr;
        let sr = mr.min(self.rows.end - i0);
        let (strip, skip) = if s < self.packed_from {
            let from = i0 + sr - mr;
            (Strip { a: a.data[a.offset + from * a.rs + k0..].as_ptr(), rs: a.rs, ps: 1 }, mr - sr)
        } else {
            (Strip { a: self.abuf[s * mr * kc..].as_ptr() as *const f32, rs: 1, ps: mr }, 0)
        };
        let tile = super::kernels::Tile {
            skip,
            phase: s,
            every: self.strips,
            ..out.tile(i0, j0, sr, cols, add, core::ptr::null())
        };
        // SAFETY: the strip holds mr × kc floats (in place: rows of A, all inside it by the
        // caller's bounds check; packed: written by `prepare`), the panel kc × nr elements,
        // and the tile lies inside C and belongs to this task alone
        unsafe { (self.kernel)(&strip, bp, kc, &tile) };
    }
}

/// f32 rows read in place in strips of two heights ([`Isa::mixed_strips`]), which cover the
/// rows exactly where one height would compute rows only to drop them (38 rows as 3 × 6 +
/// 4 × 5 rather than 7 × 6). Each element's chain is the same in either kernel: the same bits
/// as [`Rows`].
pub(super) struct MixedRows<'a, T> {
    pub a: &'a MatRef<'a>,
    pub b: &'a dyn Panels<T>,
    pub plan: Strips,
    pub kernels: (Kernel<T>, Kernel<T>),
    pub rows: Range<usize>,
    pub bbuf: &'a mut [MaybeUninit<T>],
}

impl<'a, T: KernelFor> MixedRows<'a, T> {
    pub fn new(
        isa: Isa,
        plan: Strips,
        (a, b): (&'a MatRef<'a>, &'a dyn Panels<T>),
        (rows, k): (Range<usize>, usize),
        bbuf: &'a mut [MaybeUninit<T>],
    ) -> Self {
        // every row read lies in A (one check for the block, not one a strip)
        let last = a.offset + (rows.end - 1) * a.rs + k - 1;
        assert!(last < a.data.len(), "gemm: A out of bounds");
        let kernels = (T::kernel(isa, plan.big), T::kernel(isa, plan.small));
        MixedRows { a, b, plan, kernels, rows, bbuf }
    }
}

impl<T: KernelFor> RowBlock for MixedRows<'_, T> {
    type E = T;

    fn strips(&self) -> usize {
        self.plan.count()
    }

    fn prepare(&mut self, _k0: usize, _kc: usize) {}

    fn panel(&mut self, panel: usize, k0: usize, kc: usize) -> *const T {
        self.b.panel(panel, k0, kc, self.bbuf)
    }

    unsafe fn multiply(
        &self,
        s: usize,
        bp: *const T,
        (k0, kc): (usize, usize),
        out: Out,
        (j0, cols): (usize, usize),
        add: bool,
    ) {
        let (a, plan) = (self.a, &self.plan);
        let (i0, sr) = (self.rows.start + plan.above(s), plan.height(s));
        let strip = Strip { a: a.data[a.offset + i0 * a.rs + k0..].as_ptr(), rs: a.rs, ps: 1 };
        let tile = super::kernels::Tile {
            phase: s,
            every: plan.count(),
            ..out.tile(i0, j0, sr, cols, add, core::ptr::null())
        };
        let kernel = if s < plan.bigs { self.kernels.0 } else { self.kernels.1 };
        // SAFETY: the strip's sr rows × kc columns lie in A (checked in `new`), the panel
        // holds kc × nr elements, and the tile lies inside C and belongs to this task
        unsafe { kernel(&strip, bp, kc, &tile) };
    }
}

/// Rows of A quantised to 16 bits per row and k block for int8 B ([`int8`]), in strips of
/// `mr` rows (the last one short, padded) or of two heights covering the rows exactly
/// ([`Isa::mixed_strips`]: the same integers either way); strip s starts `plan.above(s)` rows
/// into the block and has `plan.height(s)` rows of the buffer.
pub(super) struct QuantisedRows<'a> {
    pub a: &'a MatRef<'a>,
    pub b: &'a dyn PairPanels,
    pub plan: Strips,
    pub kernels: (int8::KernelQ, int8::KernelQ),
    pub regroup: Option<Regroup>,
    pub rows: Range<usize>,
    /// Each row's k block as pairs (`2⌈kc/2⌉` a row).
    pub per_row: usize,
    pub bufs: &'a mut Int8Buffers,
}

/// A row block's quantised strips and their scales, a row's scratch, B's panel and its
/// regrouped copy: on the caller's stack, made where it is used (moving ~130 KB of buffers
/// by value would copy them).
pub(super) struct Int8Buffers {
    pub abuf: [MaybeUninit<i16>; MR_MAX * MC_STRIPS * KC],
    pub ascale: [f32; MR_MAX * MC_STRIPS],
    pub row: [f32; KC],
    pub bbuf: [MaybeUninit<i8>; KC * NR_MAX],
    pub regrouped: [MaybeUninit<i8>; REGROUP_MAX],
}

impl<'a> QuantisedRows<'a> {
    pub fn new(
        isa: Isa,
        mr: usize,
        (a, b): (&'a MatRef<'a>, &'a dyn PairPanels),
        rows: Range<usize>,
        bufs: &'a mut Int8Buffers,
    ) -> Self {
        let plan = isa.strips(mr, rows.len());
        QuantisedRows {
            a,
            b,
            kernels: (isa.kernel_int8(plan.big), isa.kernel_int8(plan.small)),
            plan,
            regroup: isa.regroup_int8(),
            rows,
            per_row: 0,
            bufs,
        }
    }
}

impl RowBlock for QuantisedRows<'_> {
    type E = i8;

    fn strips(&self) -> usize {
        self.plan.count()
    }

    fn prepare(&mut self, k0: usize, kc: usize) {
        self.per_row = 2 * kc.div_ceil(2);
        let (plan, per_row) = (self.plan, self.per_row);
        for s in 0..plan.count() {
            let (above, h) = (plan.above(s), plan.height(s));
            let r0 = self.rows.start + above;
            let r = r0..(r0 + h).min(self.rows.end);
            let b = &mut *self.bufs;
            let q = &mut b.abuf[above * per_row..(above + h) * per_row];
            int8::quantise_strip(self.a, q, &mut b.ascale[above..above + h], r, k0, kc, h, &mut b.row);
        }
    }

    fn panel(&mut self, panel: usize, k0: usize, kc: usize) -> *const i8 {
        let b = &mut *self.bufs;
        int8::kernel_panel(self.b, self.regroup, (panel, k0, kc), &mut b.bbuf, &mut b.regrouped)
    }

    unsafe fn multiply(
        &self,
        s: usize,
        bp: *const i8,
        (_k0, kc): (usize, usize),
        out: Out,
        (j0, cols): (usize, usize),
        add: bool,
    ) {
        let plan = &self.plan;
        let i0 = self.rows.start + plan.above(s);
        let tile = out.tile(i0, j0, plan.height(s).min(self.rows.end - i0), cols, add, self.b.scale(j0));
        let (strip, pairs) = (self.bufs.abuf[plan.above(s) * self.per_row..].as_ptr() as *const i16, kc.div_ceil(2));
        let kernel = if s < plan.bigs { self.kernels.0 } else { self.kernels.1 };
        // SAFETY: the strip (quantised by `prepare`) holds height(s) × 2·⌈kc/2⌉ i16, the panel
        // as many int8 per column, the scales cover the strip's rows and the panel's columns,
        // and the tile lies inside C and belongs to this task alone
        unsafe { kernel(strip, pairs, bp, pairs, &tile, self.bufs.ascale[plan.above(s)..].as_ptr()) };
    }
}
