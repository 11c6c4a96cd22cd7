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
mod sum;
mod taps;

pub use attention::attention_head;
pub(crate) use elementwise::{activation, group_stats};
pub use isa::Isa;
pub use panels::Packed;
pub use sum::gemm_taps;

use crate::engine::pool::Pool;
use isa::KernelFor;
use kernels::Tile;
use mofusion_core::compute::{check_gemm, check_gemm_weight, Product, MAX_TERMS};
use mofusion_core::tensor::Weight;
use mofusion_core::{MatMut, MatRef};
use panels::{InPlace, PackedData, Panels, Strided};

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

/// Cuts C into tasks and runs `block(rows, panels, mr)` for each on the pool (rows at most a
/// row block of `mr`-row strips); one task when the product is small or the pool has one
/// thread. Each thread takes a band of C's rows when the rows split evenly into whole strips
/// (of `mr` rows, or of the shorter tile), the band cut into [`TASKS_PER_THREAD`] column groups
/// in band order: the pool's first thread takes tasks from the front and the second from the
/// back, so a thread writes the rows it wrote in the product before, which the next product
/// reads (across two core complexes a row written by the other core costs ~5 µs more a
/// 120 × 64 × 64 product, `--example split_locality`). Otherwise (15 rows as 10 + 5) every
/// row block is cut into column groups, more of them than threads.
fn split(
    pool: &Pool,
    isa: Isa,
    mr: usize,
    m: usize,
    k: usize,
    n: usize,
    block: &(dyn Fn(core::ops::Range<usize>, core::ops::Range<usize>, usize) + Sync),
) {
    let col_panels = n.div_ceil(isa.nr());
    let threads = if m * n * k.max(1) < PARALLEL_WORK { 1 } else { pool.threads() };
    if let Some((mr, per)) = bands(isa, mr, m, threads) {
        let groups = TASKS_PER_THREAD.min(col_panels);
        let per_group = col_panels.div_ceil(groups);
        let mc = mr * MC_STRIPS;
        return pool.run(threads * groups, &|t: usize| {
            let (b, g) = (t / groups, t % groups);
            let (band, panels) =
                (b * per..((b + 1) * per).min(m), g * per_group..((g + 1) * per_group).min(col_panels));
            for r0 in band.clone().step_by(mc) {
                block(r0..(r0 + mc).min(band.end), panels.clone(), mr);
            }
        });
    }
    let mc = mr * MC_STRIPS;
    let row_blocks = m.div_ceil(mc);
    let groups = (threads * TASKS_PER_THREAD).div_ceil(row_blocks).max(threads).clamp(1, col_panels);
    let per_group = col_panels.div_ceil(groups);
    pool.run(row_blocks * groups, &|t: usize| {
        let (rb, g) = (t / groups, t % groups);
        block(rb * mc..(rb * mc + mc).min(m), g * per_group..((g + 1) * per_group).min(col_panels), mr);
    });
}

/// The strip height and rows a band of [`split`] takes, when `m` rows split into `threads`
/// bands of whole strips (of `mr` rows, else of the shorter tile) within a tenth of an even
/// share ([`uneven`]); None for one thread.
fn bands(isa: Isa, mr: usize, m: usize, threads: usize) -> Option<(usize, usize)> {
    if threads < 2 {
        return None;
    }
    [Some(mr), isa.mr_short()].into_iter().flatten().find_map(|mr| {
        let per = m.div_ceil(mr).div_ceil(threads) * mr;
        (m.div_ceil(per) == threads && !uneven(threads, per, m)).then_some((mr, per))
    })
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
    let mr = isa.mr_for(m);
    split(pool, isa, mr, m, k, n, &|rows, panels, mr| block(isa, mr, &a, b, out, rows, panels, k, n, accumulate));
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
    // tasks take rows (whole strips, in as many tasks as the threads take evenly, each at most
    // a row block), every column panel, so each row is quantised by one task only; when the
    // rows split unevenly, a band a thread in strips of the shorter tile where those split
    // them evenly ([`bands`]: 30 rows as 15 + 15), else (15 rows in 5-row strips: 10 + 5) each
    // thread takes column panels over every row, quantising every row itself (the same
    // values: the same bits)
    let mr = isa.mr_for(m);
    let threads = if m * n * k.max(1) < PARALLEL_WORK { 1 } else { pool.threads() };
    let strips = m.div_ceil(mr);
    let tasks = (threads * strips.div_ceil(threads * MC_STRIPS)).min(strips);
    let mc = strips.div_ceil(tasks) * mr;
    let panels = n.div_ceil(isa.nr());
    let row_tasks = m.div_ceil(mc);
    let uneven_rows = threads > 1 && uneven(threads, row_tasks.div_ceil(threads) * mc, m);
    if let Some((mr, per)) = bands(isa, mr, m, threads).filter(|_| uneven_rows) {
        let block = mr * MC_STRIPS;
        return pool.run(threads, &|t: usize| {
            let band = t * per..((t + 1) * per).min(m);
            for r0 in band.clone().step_by(block) {
                block_int8(isa, mr, &a, b, out, r0..(r0 + block).min(band.end), 0..panels, k, n, accumulate);
            }
        });
    }
    if uneven_rows && !uneven(threads, panels.div_ceil(threads), panels) {
        let per = panels.div_ceil(threads);
        let block = mr * MC_STRIPS;
        pool.run(panels.div_ceil(per), &|t: usize| {
            let cols = t * per..((t + 1) * per).min(panels);
            for r0 in (0..m).step_by(block) {
                block_int8(isa, mr, &a, b, out, r0..(r0 + block).min(m), cols.clone(), k, n, accumulate);
            }
        });
        return;
    }
    pool.run(row_tasks, &|t: usize| {
        block_int8(isa, mr, &a, b, out, t * mc..(t * mc + mc).min(m), 0..panels, k, n, accumulate);
    });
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
    let mut rb = block::QuantisedRows::new(isa, mr, a, b, rows);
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
    if a.cs == 1 {
        if let Some(plan) = isa.mixed_strips(mr, rows.len()) {
            let mut rb = block::MixedRows::new(isa, plan, a, b, rows, k);
            return block::run(&mut rb, out, panels, dims, accumulate);
        }
    }
    let mut rb = block::Rows::new(isa, mr, a, b, rows);
    block::run(&mut rb, out, panels, dims, accumulate);
}

/// The bytes a [`Packed`] copy of every listed weight takes (for reporting).
pub fn packed_bytes<'a>(packs: impl IntoIterator<Item = &'a Packed>) -> usize {
    packs.into_iter().map(Packed::bytes).sum()
}

// AVX2's tiles: an x86 test
#[cfg(all(test, target_arch = "x86_64"))]
mod tests {
    use super::*;

    /// The row bands of the small model's products on two threads, AVX2's tiles (6 rows, 5 in
    /// the shorter): even splits by rows, the deep levels' 15 and 13 rows by columns.
    #[test]
    fn products_take_row_bands_where_the_rows_split_evenly() {
        let isa = Isa::Avx2;
        let two = |m| bands(isa, isa.mr_for(m), m, 2);
        assert_eq!(two(120), Some((6, 60)));
        assert_eq!(two(60), Some((6, 30)));
        assert_eq!(two(30), Some((5, 15)), "18 + 12 in strips of 6, so 15 + 15 in strips of 5");
        assert_eq!(two(304), Some((6, 156)), "156 + 148: within a tenth");
        assert_eq!(two(15), None, "10 + 5");
        assert_eq!(two(13), None);
        assert_eq!(bands(isa, 6, 120, 1), None);
    }
}
