//! An f32 matrix product that allocates nothing: blocks of A and panels of B are packed into
//! fixed-size buffers on the stack, an `MR × NR` kernel accumulates each tile in k order, and
//! the pool's threads split the output (never the k axis), so every element is summed in the same order
//! whatever the thread count.
//!
//! Element (i, j) is Σ over k blocks of `KC`, each block summed in order with one f32
//! accumulator and added to C in block order: `c = ((c₀ + s₀) + s₁) + …` — the same bits for
//! 1, 2 or 64 threads.

use crate::pool::Pool;
use core::mem::MaybeUninit;
use mofusion_core::compute::{check_gemm, check_gemm_weight, WeightMat};
use mofusion_core::{MatMut, MatRef};

/// Where B's elements come from: an f32 view, or a stored weight (f16, int8 with per-column
/// scales) dequantised as its panels are packed, so every weight type runs the same f32
/// kernel and gives the scalar reference's products.
#[derive(Clone, Copy)]
enum B<'a> {
    F32(MatRef<'a>),
    Weight(WeightMat<'a>),
}

/// Rows and columns of one kernel tile.
const MR: usize = 4;
const NR: usize = 16;
/// Rows of A packed at once, and the k block.
const MC: usize = 128;
const KC: usize = 256;
/// Tasks a product is cut into per thread, for balance.
const TASKS_PER_THREAD: usize = 2;
/// Below this many multiply-adds a product runs on the calling thread.
const PARALLEL_WORK: usize = 1 << 17;

/// C's pointer, shared by the tasks that write its disjoint tiles.
#[derive(Clone, Copy)]
struct Out {
    ptr: *mut f32,
    rs: usize,
    cs: usize,
}
// SAFETY: each task writes a distinct set of (i, j) (its row block × its column panels), and
// `check_gemm` proved every (i, j) in range lies inside C.
unsafe impl Send for Out {}
unsafe impl Sync for Out {}

/// `C ← A·B` or `C ← C + A·B` (`accumulate`), A `m × k`, B `k × n`, all strided.
#[allow(clippy::too_many_arguments)]
pub fn sgemm(pool: &Pool, m: usize, k: usize, n: usize, a: MatRef, b: MatRef, c: MatMut, accumulate: bool) {
    check_gemm(m, k, n, &a, &b, &c);
    run(pool, m, k, n, a, B::F32(b), c, accumulate);
}

/// [`sgemm`] with B a stored weight of any type (`k × n`, column j an output channel).
#[allow(clippy::too_many_arguments)]
pub fn gemm_weight(pool: &Pool, m: usize, k: usize, n: usize, a: MatRef, b: WeightMat, c: MatMut, accumulate: bool) {
    check_gemm_weight(m, k, n, &a, &b, &c);
    run(pool, m, k, n, a, B::Weight(b), c, accumulate);
}

#[allow(clippy::too_many_arguments)]
fn run(pool: &Pool, m: usize, k: usize, n: usize, a: MatRef, b: B, c: MatMut, accumulate: bool) {
    if m == 0 || n == 0 {
        return;
    }
    let out = Out { ptr: c.data.as_mut_ptr().wrapping_add(c.offset), rs: c.rs, cs: c.cs };
    let row_blocks = m.div_ceil(MC);
    let col_panels = n.div_ceil(NR);
    // tasks: a row block × a group of column panels
    // (each group packs its row block of A again: one group when one thread does it all)
    let groups = if m * n * k.max(1) < PARALLEL_WORK || pool.threads() == 1 {
        1
    } else {
        (pool.threads() * TASKS_PER_THREAD).div_ceil(row_blocks).clamp(1, col_panels)
    };
    let per_group = col_panels.div_ceil(groups);
    if groups > 1 && k > 0 {
        // several threads on one row block: A's block packed once by the caller and shared by
        // the column-group tasks (each packing its own B panels), k block by k block; every
        // element still adds its k blocks in order
        let mut apack = [MaybeUninit::<f32>::uninit(); MC * KC];
        for rb in 0..row_blocks {
            let rows = rb * MC..(rb * MC + MC).min(m);
            for (kb, k0) in (0..k).step_by(KC).enumerate() {
                let kc = KC.min(k - k0);
                let a_packed = pack_a(&a, &mut apack, rows.clone(), k0, kc);
                let add = accumulate || kb > 0;
                let task = |g: usize| {
                    let panels = g * per_group..((g + 1) * per_group).min(col_panels);
                    let mut bpack = [MaybeUninit::<f32>::uninit(); KC * NR];
                    tiles(a_packed, &b, &mut bpack, out, rows.clone(), panels, k0, kc, n, add);
                };
                pool.run(groups, &task);
            }
        }
        return;
    }
    let task = |t: usize| {
        let (rb, g) = (t / groups, t % groups);
        let rows = rb * MC..(rb * MC + MC).min(m);
        let panels = g * per_group..((g + 1) * per_group).min(col_panels);
        block(&a, &b, out, rows, panels, k, n, accumulate);
    };
    let tasks = row_blocks * groups;
    pool.run(tasks, &task);
}

/// A[rows, k0..k0+kc] into `apack` as MR-row strips, p-major inside a strip, zero-padded;
/// returns the packed part.
fn pack_a<'p>(
    a: &MatRef,
    apack: &'p mut [MaybeUninit<f32>],
    rows: core::ops::Range<usize>,
    k0: usize,
    kc: usize,
) -> &'p [f32] {
    let mr_tiles = rows.len().div_ceil(MR);
    for t in 0..mr_tiles {
        let strip = &mut apack[t * MR * kc..(t + 1) * MR * kc];
        for p in 0..kc {
            for r in 0..MR {
                let i = rows.start + t * MR + r;
                strip[p * MR + r] =
                    MaybeUninit::new(if i < rows.end { a.data[a.offset + i * a.rs + (k0 + p) * a.cs] } else { 0.0 });
            }
        }
    }
    // SAFETY: the loop above wrote all mr_tiles·MR·kc elements (MaybeUninit<f32> has f32's layout)
    unsafe { &*(&apack[..mr_tiles * MR * kc] as *const [MaybeUninit<f32>] as *const [f32]) }
}

/// The tiles of `rows` × `panels` for one k block: B's panels packed into `bpack`, the
/// kernel's sums added to C (or written, unless `add`).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn tiles(
    a_packed: &[f32],
    b: &B,
    bpack: &mut [MaybeUninit<f32>],
    out: Out,
    rows: core::ops::Range<usize>,
    panels: core::ops::Range<usize>,
    k0: usize,
    kc: usize,
    n: usize,
    add: bool,
) {
    let mr_tiles = rows.len().div_ceil(MR);
    for panel in panels {
        let j0 = panel * NR;
        let nr = NR.min(n - j0);
        pack_b(b, &mut bpack[..kc * NR], k0, kc, j0, nr);
        // SAFETY: pack_b wrote all kc·NR elements
        let b_packed: &[f32] = unsafe { &*(&bpack[..kc * NR] as *const [MaybeUninit<f32>] as *const [f32]) };
        for t in 0..mr_tiles {
            let acc = kernel(&a_packed[t * MR * kc..(t + 1) * MR * kc], b_packed, kc);
            let i0 = rows.start + t * MR;
            for (r, acc_row) in acc.iter().enumerate().take((rows.end - i0).min(MR)) {
                for (jj, &v) in acc_row.iter().enumerate().take(nr) {
                    // SAFETY: (i0 + r, j0 + jj) is inside C and belongs to this task
                    unsafe {
                        let dst = out.ptr.add((i0 + r) * out.rs + (j0 + jj) * out.cs);
                        *dst = if add { *dst + v } else { v };
                    }
                }
            }
        }
    }
}

/// One row block of C over some column panels.
#[allow(clippy::too_many_arguments)]
fn block(
    a: &MatRef,
    b: &B,
    out: Out,
    rows: core::ops::Range<usize>,
    panels: core::ops::Range<usize>,
    k: usize,
    n: usize,
    accumulate: bool,
) {
    // not zeroed (that was a fifth of a step's instructions): every element read below is
    // written first, A's strips and B's panel padding included
    let mut apack = [MaybeUninit::<f32>::uninit(); MC * KC];
    let mut bpack = [MaybeUninit::<f32>::uninit(); KC * NR];
    if k == 0 {
        if !accumulate {
            for i in rows.clone() {
                for p in panels.clone() {
                    for j in p * NR..(p * NR + NR).min(n) {
                        // SAFETY: (i, j) is inside C (see `Out`)
                        unsafe { *out.ptr.add(i * out.rs + j * out.cs) = 0.0 };
                    }
                }
            }
        }
        return;
    }
    for (kb, k0) in (0..k).step_by(KC).enumerate() {
        let kc = KC.min(k - k0);
        let a_packed = pack_a(a, &mut apack, rows.clone(), k0, kc);
        tiles(a_packed, b, &mut bpack, out, rows.clone(), panels.clone(), k0, kc, n, accumulate || kb > 0);
    }
}

/// B[k0..k0+kc, j0..j0+nr] into `out` `[kc, NR]` (p-major, zero-padded past `nr`), the
/// weight type matched once per panel.
#[inline(always)]
fn pack_b(b: &B, out: &mut [MaybeUninit<f32>], k0: usize, kc: usize, j0: usize, nr: usize) {
    use mofusion_core::tensor::Weight;
    /// Writes every element of `out[..kc·NR]`.
    #[inline(always)]
    fn fill(out: &mut [MaybeUninit<f32>], kc: usize, nr: usize, get: impl Fn(usize, usize) -> f32) {
        for (p, row) in out.chunks_exact_mut(NR).take(kc).enumerate() {
            for (jj, v) in row.iter_mut().enumerate() {
                *v = MaybeUninit::new(if jj < nr { get(p, jj) } else { 0.0 });
            }
        }
    }
    match b {
        B::F32(m) => fill(out, kc, nr, |p, jj| m.data[m.offset + (k0 + p) * m.rs + (j0 + jj) * m.cs]),
        B::Weight(w) => {
            let at = |p: usize, jj: usize| w.offset + (k0 + p) * w.rs + (j0 + jj) * w.cs;
            match w.weight {
                Weight::F32(d) => fill(out, kc, nr, |p, jj| d[at(p, jj)]),
                Weight::F16(d) => fill(out, kc, nr, |p, jj| d[at(p, jj)].to_f32()),
                Weight::I8 { q, scale } => fill(out, kc, nr, |p, jj| q[at(p, jj)] as f32 * scale[j0 + jj]),
            }
        }
    }
}

/// One `MR × NR` tile: Σ_p a[p, r]·b[p, j] in p order, a mul then an add (no fused
/// multiply-add, so the bits do not depend on the CPU).
#[inline(always)]
fn kernel(a: &[f32], b: &[f32], kc: usize) -> [[f32; NR]; MR] {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx") {
            // SAFETY: the CPU has AVX
            return unsafe { kernel_avx(a, b, kc) };
        }
    }
    kernel_portable(a, b, kc)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
unsafe fn kernel_avx(a: &[f32], b: &[f32], kc: usize) -> [[f32; NR]; MR] {
    kernel_portable(a, b, kc)
}

#[inline(always)]
fn kernel_portable(a: &[f32], b: &[f32], kc: usize) -> [[f32; NR]; MR] {
    let mut acc = [[0.0f32; NR]; MR];
    for (ap, bp) in a.chunks_exact(MR).zip(b.chunks_exact(NR)).take(kc) {
        for r in 0..MR {
            let x = ap[r];
            for j in 0..NR {
                acc[r][j] += x * bp[j];
            }
        }
    }
    acc
}
