//! An f32 matrix product that allocates nothing: B in packed panels (packed per use into a
//! stack buffer, or once at load: [`Packed`]), A's rows read in place (or packed when they are
//! strided), an `MR × NR` SIMD kernel per instruction set ([`Isa`]), and the pool's threads
//! splitting the output (never the k axis).
//!
//! Element (i, j) is Σ over k blocks of [`KC`], each block a chain of fused multiply-adds in p
//! order from zero, added to C in block order: `c = ((c₀ + s₀) + s₁) + …`, then a bias when
//! the product has one, added by the last block's write: `(… + s_last) + b`. The same bits for
//! 1, 2 or 64 threads and for every instruction set; within `KC` of its own rounding of the
//! scalar reference, which multiplies and adds in separate roundings (the conformance suite
//! bounds the difference). int8 weights take the [`int8`] product instead (activations
//! quantised to 16 bits, exact integer sums): the same bits everywhere too.

pub mod arena;
mod attention;
mod attention_lanes;
mod block;
mod elementwise;
pub mod int8;
pub mod isa;
mod kernels;
pub mod panels;
mod split;
mod sum;
mod taps;
#[cfg(target_arch = "x86_64")]
mod vector;

pub use attention::attention_head;
pub(crate) use elementwise::{activation, group_stats};
pub use isa::Isa;
pub use panels::Packed;
pub use sum::gemm_taps;

use crate::engine::pool::Pool;
use core::mem::MaybeUninit;
use isa::KernelFor;
use kernels::Tile;
use mofusion_core::compute::{check_gemm, check_gemm_weight, Product, MAX_TERMS};
use mofusion_core::tensor::Weight;
use mofusion_core::{MatMut, MatRef};
use panels::{InPlace, PackedData, Panels, Strided};
use split::Split;

/// The k block: every element's sum restarts at each multiple of `KC`.
pub const KC: usize = 256;
/// Strips of A per row block (a row block is `MR · MC_STRIPS` rows).
const MC_STRIPS: usize = 10;
/// The largest tile of any kernel.
const MR_MAX: usize = 12;
const NR_MAX: usize = 32;
/// Tasks a product is cut into per thread, for balance.
const TASKS_PER_THREAD: usize = 2;
/// Below this many multiply-adds a product runs on the calling thread. 2¹⁵: the small
/// models' 30×64×64 and 60×32×32 products (a few µs each) gain more from a second thread
/// than the hand-off costs when the threads share an L3, and lose nothing when they do not
/// (docs/PERFORMANCE.md, "Two threads on a shared host").
const PARALLEL_WORK: usize = 1 << 15;

/// C's pointer, shared by the tasks that write its disjoint tiles, and the bias of its
/// columns (null: none), added by a product's last k block.
#[derive(Clone, Copy)]
struct Out {
    ptr: *mut f32,
    rs: usize,
    cs: usize,
    bias: *const f32,
}
// SAFETY: each task writes a distinct set of (i, j) (its row block × its column panels), and
// the caller's bounds check proved every (i, j) in range lies inside C.
unsafe impl Send for Out {}
unsafe impl Sync for Out {}

impl Out {
    /// C at `c`, with `bias` (at least `n` values, one a column) when given.
    fn new(c: MatMut, bias: Option<&[f32]>, n: usize) -> Out {
        if let Some(b) = bias {
            assert!(b.len() >= n, "gemm: a bias of {} for {n} columns", b.len());
        }
        let bias = bias.map_or(core::ptr::null(), <[f32]>::as_ptr);
        Out { ptr: c.data.as_mut_ptr().wrapping_add(c.offset), rs: c.rs, cs: c.cs, bias }
    }

    /// The same C from `by` elements further on (a term's first row).
    fn shifted(self, by: usize) -> Out {
        Out { ptr: self.ptr.wrapping_add(by), ..self }
    }

    /// The same C, its bias added only by the k block starting at `k0` when it is the last
    /// of `k`.
    fn for_block(self, k0: usize, k: usize) -> Out {
        if k0 + KC >= k {
            self
        } else {
            Out { bias: core::ptr::null(), ..self }
        }
    }

    /// The `rows × cols` tile of C at `(i0, j0)`, added into when `add`, with int8 column
    /// scales `scale` (null for f32 kernels).
    fn tile(self, i0: usize, j0: usize, rows: usize, cols: usize, add: bool, scale: *const f32) -> Tile {
        // (i0, j0) is inside C (the callers' bounds checks), so the offset stays in it
        let c = self.ptr.wrapping_add(i0 * self.rs + j0 * self.cs);
        let bias = if self.bias.is_null() { self.bias } else { self.bias.wrapping_add(j0) };
        Tile { c, rs: self.rs, cs: self.cs, rows, cols, add, scale, skip: 0, phase: 0, every: 1, bias }
    }
}

/// A product of two strided activations, as [`Product`] says (its bias added with the last k
/// block).
pub fn sgemm(pool: &Pool, isa: Isa, p: Product<MatRef>) {
    let Product { m, k, n, a, b, c, accumulate, bias } = p;
    check_gemm(m, k, n, &a, &b, &c);
    run(pool, isa, m, k, n, a, &Strided::f32(b, n, isa.nr()), c, accumulate, bias);
}

/// A product by a stored weight of any type (`k × n`, column j an output channel), packed as
/// it is used; its bias added as a pass over C would add it (the kernels add it with the last
/// k block).
pub fn gemm_weight(pool: &Pool, isa: Isa, p: Product) {
    let Product { m, k, n, a, b, c, accumulate, bias } = p;
    check_gemm_weight(m, k, n, &a, &b, &c);
    let nr = isa.nr();
    let (offset, rs, cs) = (b.offset, b.rs, b.cs);
    match b.weight {
        Weight::F32(data) => run(pool, isa, m, k, n, a, &Strided { data, offset, rs, cs, n, nr }, c, accumulate, bias),
        Weight::F16(data) => run(pool, isa, m, k, n, a, &Strided { data, offset, rs, cs, n, nr }, c, accumulate, bias),
        Weight::I8 { q, scale } => {
            let b = int8::Strided { q, scale, offset, rs, cs, k, n, nr };
            run_int8(pool, isa, m, k, n, a, &b, c, accumulate, bias)
        }
    }
}

/// [`gemm_weight`] with B packed at load (`b.k × b.n`, the product's `k × n`): the same bits
/// as [`gemm_weight`] on the matrix it was packed from.
pub fn gemm_packed(pool: &Pool, p: Product<&Packed>) {
    let Product { m, k, n, a, b, c, accumulate, bias } = p;
    assert!(k == b.k && n == b.n, "gemm: a {k} × {n} product by a {} × {} pack", b.k, b.n);
    let isa = b.isa;
    if m > 0 && n > 0 {
        assert!(c.offset + (m - 1) * c.rs + (n - 1) * c.cs < c.data.len(), "gemm: C out of bounds");
        assert!(k == 0 || a.last(m, k) < a.data.len(), "gemm: A out of bounds");
    }
    let nr = isa.nr();
    match &b.data {
        PackedData::F32(data) => {
            run(pool, isa, m, k, n, a, &InPlace { data, panels: n.div_ceil(nr), nr }, c, accumulate, bias)
        }
        PackedData::F16(data) => {
            run(pool, isa, m, k, n, a, &InPlace { data, panels: n.div_ceil(nr), nr }, c, accumulate, bias)
        }
        PackedData::Int8 { q, scale } => {
            let b = int8::InPlace { data: q, scale, panels: n.div_ceil(nr), nr };
            run_int8(pool, isa, m, k, n, a, &b, c, accumulate, bias)
        }
    }
}

/// C's elements of `rows × panels` set to zero (a product with k = 0), unless `accumulate`,
/// then the bias added.
fn zero(
    out: Out,
    rows: core::ops::Range<usize>,
    panels: core::ops::Range<usize>,
    nr: usize,
    n: usize,
    accumulate: bool,
) {
    for i in rows {
        for j in panels.start * nr..(panels.end * nr).min(n) {
            // SAFETY: (i, j) is inside C (see `Out`), j inside the bias when there is one
            unsafe {
                let d = out.ptr.add(i * out.rs + j * out.cs);
                let v = if accumulate { *d } else { 0.0 };
                *d = if out.bias.is_null() { v } else { v + *out.bias.add(j) };
            }
        }
    }
}

fn run<T: KernelFor>(
    pool: &Pool,
    isa: Isa,
    m: usize,
    k: usize,
    n: usize,
    a: MatRef,
    b: &dyn Panels<T>,
    c: MatMut,
    accumulate: bool,
    bias: Option<&[f32]>,
) {
    if m == 0 || n == 0 {
        return;
    }
    let out = Out::new(c, bias, n);
    let (mr, panels) = (isa.mr_for(m), n.div_ceil(isa.nr()));
    let split = Split::new(pool, isa, mr, m, panels, m * n * k.max(1), false);
    split.run(pool, mr, m, panels, &|rows, cols, mr| block(isa, mr, &a, b, out, rows, cols, k, n, accumulate));
}

/// [`run`] for int8 B: A quantised to 16 bits per row and k block ([`int8`]).
fn run_int8(
    pool: &Pool,
    isa: Isa,
    m: usize,
    k: usize,
    n: usize,
    a: MatRef,
    b: &dyn int8::PairPanels,
    c: MatMut,
    accumulate: bool,
    bias: Option<&[f32]>,
) {
    if m == 0 || n == 0 {
        return;
    }
    let out = Out::new(c, bias, n);
    // each task quantises the rows it takes: whole rows where the rows split evenly
    let (mr, panels) = (isa.mr_for(m), n.div_ceil(isa.nr()));
    let split = Split::new(pool, isa, mr, m, panels, m * n * k.max(1), true);
    split.run(pool, mr, m, panels, &|rows, cols, mr| block_int8(isa, mr, &a, b, out, rows, cols, k, n, accumulate));
}

/// Whether a split whose largest share is `largest` of `total` (rows or column panels) keeps
/// `threads` threads more than a tenth apart from an even share: a looser bound (a fifth) let
/// 30 rows go as 18 and 12, where one thread waits for the other's longer share, rather than
/// by columns.
fn uneven(threads: usize, largest: usize, total: usize) -> bool {
    10 * largest * threads > 11 * total
}

/// [`block`] for int8 B: each strip of A quantised per k block, then the int8 kernel.
// a row block's product, as the split hands it out
#[allow(clippy::too_many_arguments)]
fn block_int8(
    isa: Isa,
    mr: usize,
    a: &MatRef,
    b: &dyn int8::PairPanels,
    out: Out,
    rows: core::ops::Range<usize>,
    panels: core::ops::Range<usize>,
    k: usize,
    n: usize,
    accumulate: bool,
) {
    let dims = (k, n, isa.nr());
    if k == 0 {
        return zero(out, rows, panels, isa.nr(), n, accumulate);
    }
    // not zeroed: quantise_strip writes every element the kernel reads
    let mut bufs = block::Int8Buffers {
        abuf: [MaybeUninit::uninit(); MR_MAX * MC_STRIPS * KC],
        ascale: [0.0; MR_MAX * MC_STRIPS],
        row: [0.0; KC],
        bbuf: [MaybeUninit::uninit(); KC * NR_MAX],
        regrouped: [MaybeUninit::uninit(); int8::REGROUP_MAX],
    };
    let mut rb = block::QuantisedRows::new(isa, mr, (a, b), rows, &mut bufs);
    block::run(&mut rb, out, panels, dims, accumulate);
}

/// One row block of C over some column panels, k block by k block, in strips of `mr` rows
/// ([`Isa::mr_for`]): rows read in place in strips of two heights where those cover them
/// exactly ([`Isa::mixed_strips`]), else in strips of `mr` ([`block::run`]).
// a row block's product, as the split hands it out
#[allow(clippy::too_many_arguments)]
fn block<T: KernelFor>(
    isa: Isa,
    mr: usize,
    a: &MatRef,
    b: &dyn Panels<T>,
    out: Out,
    rows: core::ops::Range<usize>,
    panels: core::ops::Range<usize>,
    k: usize,
    n: usize,
    accumulate: bool,
) {
    let dims = (k, n, isa.nr());
    if k == 0 {
        return zero(out, rows, panels, isa.nr(), n, accumulate);
    }
    // not zeroed: every element read is written first (panels and strips are padded)
    let mut bbuf = [MaybeUninit::<T>::uninit(); KC * NR_MAX];
    if a.cs == 1 {
        if let Some(plan) = isa.mixed_strips(mr, rows.len()) {
            let mut rb = block::MixedRows::new(isa, plan, (a, b), (rows, k), &mut bbuf);
            return block::run(&mut rb, out, panels, dims, accumulate);
        }
    }
    let mut abuf = [MaybeUninit::<f32>::uninit(); MR_MAX * MC_STRIPS * KC];
    let mut rb = block::Rows::new(isa, mr, (a, b), rows, (&mut abuf, &mut bbuf));
    block::run(&mut rb, out, panels, dims, accumulate);
}

/// The bytes a [`Packed`] copy of every listed weight takes (for reporting).
pub fn packed_bytes<'a>(packs: impl IntoIterator<Item = &'a Packed>) -> usize {
    packs.into_iter().map(Packed::bytes).sum()
}
