//! The f32 micro-kernels: one `MR × NR` tile of C from `MR` rows of A (a packed strip or the
//! rows themselves) and one packed panel of B (`[kc, NR]`, f32 or f16), per instruction set
//! (int8 weights have their own: [`super::int8`]).
//!
//! Every kernel computes each element the same way: `acc ← fma(a[p], b[p], acc)` for p in
//! order from 0, f16 converted to f32 exactly, then `C ← C + acc` (or `C ← acc`), each rounded
//! once. AVX-512, AVX2 and the portable loop
//! (`f32::mul_add`, a fused multiply-add on every target) therefore give the same bits: a seed
//! gives the same motion on every CPU.

use half::f16;

/// A stored weight element, converted exactly to f32.
pub trait Elem: Copy + Send + Sync + 'static {
    fn to_f32(self) -> f32;
    const ZERO: Self;
}

impl Elem for f32 {
    #[inline(always)]
    fn to_f32(self) -> f32 {
        self
    }
    const ZERO: f32 = 0.0;
}

impl Elem for f16 {
    #[inline(always)]
    fn to_f32(self) -> f32 {
        f16::to_f32(self)
    }
    const ZERO: f16 = f16::ZERO;
}

/// `MR` rows of A for one k block: element (r, p) at `a[r·rs + p·ps]` (a packed strip has
/// `rs = 1, ps = MR`; rows read in place have `rs` = A's row stride, `ps = 1`).
pub struct Strip {
    pub a: *const f32,
    pub rs: usize,
    pub ps: usize,
}

/// Where a tile's sums go: `rows × cols` of C from `c` (at most `MR × NR`), added when `add`;
/// `scale` holds int8 B's column scales for the [`super::int8`] kernels (null, and unread, for
/// the f32 ones). The f32 kernels skip their first `skip` rows of sums (`skip + rows ≤ MR`): a
/// short last strip read in place from `MR − rows` rows earlier, instead of packed (the int8
/// kernels quantise every strip, so theirs is always 0).
///
/// The f32 kernels prefetch the panel after their own (the next in a packed matrix's
/// stream) while they multiply, one panel row in `every` from row `phase` (`phase < every`): the
/// strips of one panel, numbered `phase = 0..every`, fetch the next panel once between them
/// at a steady rate over the panel's whole time, not all of it during the first strip
/// (`COLD_MB=64 --example gemm_shapes` measures it on matrices that do not fit in cache).
/// int8 panels, a quarter the bytes, gain nothing from a prefetch and have none.
///
/// `bias`, when not null, holds a value per tile column added to each element last (after C
/// when `add`): a Linear's bias, on its product's last k block, the rounding the separate
/// pass over C made (`c = (c + acc) + b`), without the pass.
pub struct Tile {
    pub c: *mut f32,
    pub rs: usize,
    pub cs: usize,
    pub rows: usize,
    pub cols: usize,
    pub add: bool,
    pub scale: *const f32,
    pub skip: usize,
    pub phase: usize,
    pub every: usize,
    pub bias: *const f32,
}

/// A kernel: `(strip, panel, kc, tile)`. Safety: `strip` addresses `MR × kc` readable
/// floats, the panel `kc · NR` elements, the tile's `rows × cols` writable floats of C (and
/// for the int8 kernels `cols` scales).
pub type Kernel<T> = unsafe fn(&Strip, *const T, usize, &Tile);

/// The tile's sums into C, element by element.
///
/// # Safety
/// As for [`Kernel`]; `acc` holds at least `tile.rows` rows of `tile.cols` sums.
#[inline(always)]
unsafe fn write_out<const NR: usize>(acc: &[[f32; NR]], t: &Tile) {
    for (r, row) in acc.iter().enumerate().take(t.rows) {
        for (j, &sum) in row.iter().enumerate().take(t.cols) {
            let d = t.c.add(r * t.rs + j * t.cs);
            let v = if t.add { *d + sum } else { sum };
            *d = if t.bias.is_null() { v } else { v + *t.bias.add(j) };
        }
    }
}

/// Rows and columns of the portable kernel's tile.
pub const PORTABLE_MR: usize = 4;
pub const PORTABLE_NR: usize = 16;

/// The portable kernel: plain loops and `mul_add`.
///
/// # Safety
/// See [`Kernel`].
pub unsafe fn portable<T: Elem>(s: &Strip, b: *const T, kc: usize, t: &Tile) {
    tile_loop::<T, PORTABLE_MR, PORTABLE_NR>(s, b, kc, t)
}

/// The portable kernel's loops for any tile.
///
/// # Safety
/// See [`Kernel`], for tiles of `MR × NR`.
#[inline(always)]
pub unsafe fn tile_loop<T: Elem, const MR: usize, const NR: usize>(s: &Strip, b: *const T, kc: usize, t: &Tile) {
    let mut acc = [[0.0f32; NR]; MR];
    for p in 0..kc {
        let bp = b.add(p * NR);
        for (r, acc_r) in acc.iter_mut().enumerate() {
            let x = *s.a.add(r * s.rs + p * s.ps);
            for (j, v) in acc_r.iter_mut().enumerate() {
                *v = x.mul_add((*bp.add(j)).to_f32(), *v);
            }
        }
    }
    write_out(&acc[t.skip..], t);
}

#[cfg(target_arch = "x86_64")]
pub mod x86 {
    //! AVX-512 (12 × 32 tile, 24 zmm accumulators, or 8 × 32 for short products) and AVX2 +
    //! FMA (6 × 16, 12 ymm, or 5 × 16 for short products).

    use super::super::vector::{F32s, Load};
    use super::{write_out, Strip, Tile};
    use core::arch::x86_64::*;
    use half::f16;

    pub const AVX512_MR: usize = 12;
    /// The shorter AVX-512 tile's rows (8 × 32, 16 accumulators), for products whose rows
    /// a 12-row tile would leave mostly empty (15 frames: 12 + 3 against 8 + 7).
    pub const AVX512_MR_SHORT: usize = 8;
    pub const AVX512_NR: usize = 32;
    /// The narrow AVX-512 tile's columns (one register a row), for products by B of at most
    /// 16 columns (an attention head of 8 or 16 dimensions times its values, which a 32-wide
    /// panel would pad with 75 % or 50 % zeros).
    pub const AVX512_NR_NARROW: usize = 16;
    pub const AVX2_MR: usize = 6;
    /// The shorter AVX2 tile's rows (5 × 16, 10 accumulators: still enough sums in flight for
    /// two FMA pipes of 4 cycles' latency), for products of 13–15 rows (the deep levels'),
    /// which 6-row strips would cover as 18.
    pub const AVX2_MR_SHORT: usize = 5;
    pub const AVX2_NR: usize = 16;

    /// The kernel body for vectors `V` and panel elements `T`: the register tile of `MR` rows
    /// of `H` vectors (`H · V::LANES = NR`), the k loop, and the write-out (vector when the
    /// tile is whole and C's rows are contiguous).
    ///
    /// # Safety
    /// See [`super::Kernel`]; called only from an entry that enables `V`'s instruction set.
    #[inline(always)]
    unsafe fn tile<V: F32s, T: Load<V>, const MR: usize, const NR: usize, const H: usize>(
        s: &Strip,
        b: *const T,
        kc: usize,
        t: &Tile,
    ) {
        debug_assert_eq!(H * V::LANES, NR);
        let lanes = V::LANES;
        let mut acc: [[V; H]; MR] = [[V::zero(); H]; MR];
        let mut a = s.a;
        // the panel after this one, fetched while this one is multiplied (see `Tile`): a
        // matrix read once per product otherwise waits on memory at every panel's first strip
        let next = b.wrapping_add(kc * NR) as *const i8;
        let mut due = t.phase;
        for p in 0..kc {
            let bp = b.add(p * NR);
            if due == 0 {
                let mut line = 0;
                while line < NR * core::mem::size_of::<T>() {
                    _mm_prefetch::<_MM_HINT_T0>(next.wrapping_add(p * NR * core::mem::size_of::<T>() + line));
                    line += 64;
                }
                due = t.every;
            }
            due -= 1;
            let mut bv: [V; H] = [V::zero(); H];
            for (h, v) in bv.iter_mut().enumerate() {
                *v = T::load(bp.add(h * lanes));
            }
            for (r, acc_r) in acc.iter_mut().enumerate() {
                let x = V::splat(*a.add(r * s.rs));
                for h in 0..H {
                    acc_r[h] = x.fma(bv[h], acc_r[h]);
                }
            }
            a = a.add(s.ps);
        }
        if t.cols == NR && t.cs == 1 && t.bias.is_null() {
            for (r, acc_r) in acc.iter().skip(t.skip).take(t.rows).enumerate() {
                for (h, &sum) in acc_r.iter().enumerate() {
                    let d = t.c.add(r * t.rs + h * lanes);
                    (if t.add { V::load(d).add(sum) } else { sum }).store(d);
                }
            }
        } else if t.cols == NR && t.cs == 1 {
            let bias: [V; H] = core::array::from_fn(|h| V::load(t.bias.add(h * lanes)));
            for (r, acc_r) in acc.iter().skip(t.skip).take(t.rows).enumerate() {
                for (h, &sum) in acc_r.iter().enumerate() {
                    let d = t.c.add(r * t.rs + h * lanes);
                    let v = if t.add { V::load(d).add(sum) } else { sum };
                    v.add(bias[h]).store(d);
                }
            }
        } else {
            let mut spill = [[0.0f32; NR]; MR];
            for (row, acc_r) in spill.iter_mut().zip(&acc) {
                for (h, &sum) in acc_r.iter().enumerate() {
                    sum.store(row.as_mut_ptr().add(h * lanes));
                }
            }
            write_out(&spill[t.skip..], t);
        }
    }

    /// The entries: one per (instruction set, element type, tile), each the body above with
    /// its vectors under its `#[target_feature]`.
    macro_rules! entry {
        ($name:ident, $feat:literal, $v:ty, $t:ty, $mr:expr, $nr:expr, $lanes:expr) => {
            /// # Safety
            /// See [`super::Kernel`]; the CPU has the named features.
            #[target_feature(enable = $feat)]
            pub unsafe fn $name(s: &Strip, b: *const $t, kc: usize, t: &Tile) {
                tile::<$v, $t, { $mr }, { $nr }, { $nr / $lanes }>(s, b, kc, t)
            }
        };
    }

    entry!(avx512_f32, "avx512f", __m512, f32, AVX512_MR, AVX512_NR, 16);
    entry!(avx512_f16, "avx512f", __m512, f16, AVX512_MR, AVX512_NR, 16);
    entry!(avx512_f32_short, "avx512f", __m512, f32, AVX512_MR_SHORT, AVX512_NR, 16);
    entry!(avx512_f16_short, "avx512f", __m512, f16, AVX512_MR_SHORT, AVX512_NR, 16);
    entry!(avx512_f32_narrow, "avx512f", __m512, f32, AVX512_MR, AVX512_NR_NARROW, 16);
    entry!(avx512_f32_short_narrow, "avx512f", __m512, f32, AVX512_MR_SHORT, AVX512_NR_NARROW, 16);
    entry!(avx2_f32, "avx2,fma,f16c", __m256, f32, AVX2_MR, AVX2_NR, 8);
    entry!(avx2_f16, "avx2,fma,f16c", __m256, f16, AVX2_MR, AVX2_NR, 8);
    entry!(avx2_f32_short, "avx2,fma,f16c", __m256, f32, AVX2_MR_SHORT, AVX2_NR, 8);
    entry!(avx2_f16_short, "avx2,fma,f16c", __m256, f16, AVX2_MR_SHORT, AVX2_NR, 8);
}

#[cfg(target_arch = "aarch64")]
pub mod arm {
    //! NEON (aarch64's baseline SIMD): a 6 × 16 tile of 24 four-lane accumulators, the A
    //! values broadcast by `ld1r`, B's four vectors loaded once per k step; `fmla` is fused,
    //! so each element's chain is the portable kernel's. f16 weights take the portable kernel
    //! (Rust's f16 → f32 vector conversion is not stable yet).

    use super::{write_out, Strip, Tile};
    use core::arch::aarch64::*;

    pub const NEON_MR: usize = 6;
    pub const NEON_NR: usize = 16;
    const H: usize = NEON_NR / 4;

    /// # Safety
    /// See [`super::Kernel`]; the CPU has NEON (every aarch64 CPU).
    // constant-index loops move the sums out of the registers (see the spill below)
    #[allow(clippy::needless_range_loop)]
    #[target_feature(enable = "neon")]
    pub unsafe fn neon_f32(s: &Strip, b: *const f32, kc: usize, t: &Tile) {
        const MR: usize = NEON_MR;
        const NR: usize = NEON_NR;
        let mut acc = [[vdupq_n_f32(0.0); H]; MR];
        let mut a = s.a;
        for p in 0..kc {
            let bp = b.add(p * NR);
            let bv: [float32x4_t; H] = core::array::from_fn(|h| vld1q_f32(bp.add(4 * h)));
            for (r, acc_r) in acc.iter_mut().enumerate() {
                let x = vld1q_dup_f32(a.add(r * s.rs));
                for h in 0..H {
                    acc_r[h] = vfmaq_f32(acc_r[h], x, bv[h]);
                }
            }
            a = a.add(s.ps);
        }
        // the sums leave the registers once, by constant indices: an accumulator indexed at
        // run time (the tile's rows) would be kept in memory, stored at every k step
        let mut spill = [[0.0f32; NR]; MR];
        for r in 0..MR {
            for h in 0..H {
                vst1q_f32(spill[r].as_mut_ptr().add(4 * h), acc[r][h]);
            }
        }
        if t.cols == NR && t.cs == 1 {
            for (r, row) in spill.iter().skip(t.skip).take(t.rows).enumerate() {
                for h in 0..H {
                    let sum = vld1q_f32(row.as_ptr().add(4 * h));
                    let d = t.c.add(r * t.rs + 4 * h);
                    let v = if t.add { vaddq_f32(vld1q_f32(d), sum) } else { sum };
                    let v = if t.bias.is_null() { v } else { vaddq_f32(v, vld1q_f32(t.bias.add(4 * h))) };
                    vst1q_f32(d, v);
                }
            }
        } else {
            write_out(&spill[t.skip..], t);
        }
    }
}
