//! The matrix-multiply kernel (ARMv8.6 I8MM), NEON's 6 × 16 tile: `SMMLA` and `USMMLA` each
//! add a 2 × 8 block of bytes times 8 × 2 into a 2 × 2 block of i32 sums, 32 multiply-adds an
//! instruction (`SDOT`'s 16). Each 16-bit activation is split into its signed high byte and
//! its unsigned low byte, `a = 256 · high + low`: `SMMLA` takes the high bytes, `USMMLA`
//! (unsigned × signed) the low ones, so no offset and no column sums are needed. The sums are
//! the exact integers of every other kernel: the same bits.
//!
//! `SMMLA` wants each column's 8 consecutive k values side by side; the panels hold pairs
//! ([`super`]'s layout), so [`octets`] regroups a panel once per k block, and the kernel runs
//! over that copy for every strip of the row block.

use super::super::kernels::arm::{NEON_MR, NEON_NR};
use super::arm::store;
use super::Tile;
use core::arch::aarch64::*;
use core::mem::MaybeUninit;

/// Bytes of one group of 8 k values of a regrouped panel: 8 column pairs × 2 columns × 8.
const GROUP_BYTES: usize = 8 * NEON_NR;

/// Bytes [`octets`] writes for a panel of `pairs` pairs of k.
pub const fn octets_len(pairs: usize) -> usize {
    pairs.div_ceil(4) * GROUP_BYTES
}

/// A panel (`[pairs][NEON_NR][2]` int8) regrouped for `SMMLA` into `out`: group g (k = 8g ..
/// 8g + 8), column pair c (columns 2c, 2c + 1) at `g · 128 + 16c`, the first column's 8 values
/// then the second's; a last short group padded with zero weights. By `zip`: the pairs of
/// two pair rows interleaved make each column's 4 consecutive values, two such 4s its 8.
///
/// # Safety
/// The CPU has NEON; `b` addresses `pairs · NEON_NR · 2` int8 and `out` holds at least
/// [`octets_len`]`(pairs)`.
// `h` picks a half of every pair row at once
#[allow(clippy::needless_range_loop)]
#[target_feature(enable = "neon")]
pub unsafe fn octets(b: *const i8, pairs: usize, out: &mut [MaybeUninit<i8>]) -> *const i8 {
    assert!(out.len() >= octets_len(pairs));
    let o = out.as_mut_ptr() as *mut i8;
    let zero = vdupq_n_s16(0);
    for g in 0..pairs.div_ceil(4) {
        // pair rows 4g .. 4g + 4, each as columns 0..8 and 8..16 (i16 lanes: a column's pair)
        let mut rows = [[zero; 2]; 4];
        for (r, row) in rows.iter_mut().enumerate() {
            if 4 * g + r < pairs {
                let v = vld1q_s16_x2(b.add(2 * (4 * g + r) * NEON_NR) as *const i16);
                *row = [v.0, v.1];
            }
        }
        for h in 0..2 {
            // 32-bit lanes: columns' k 0..4 (from pair rows 0, 1) and k 4..8 (rows 2, 3)
            let first = [vzip1q_s16(rows[0][h], rows[1][h]), vzip2q_s16(rows[0][h], rows[1][h])];
            let second = [vzip1q_s16(rows[2][h], rows[3][h]), vzip2q_s16(rows[2][h], rows[3][h])];
            for s in 0..2 {
                let (x, y) = (vreinterpretq_s32_s16(first[s]), vreinterpretq_s32_s16(second[s]));
                let at = o.add(g * GROUP_BYTES + (4 * h + 2 * s) * 16) as *mut i32;
                vst1q_s32(at, vzip1q_s32(x, y));
                vst1q_s32(at.add(4), vzip2q_s32(x, y));
            }
        }
    }
    o
}

/// `acc += a · bᵀ` by `$op` (`smmla` or `usmmla`): `a` two rows × 8 bytes, `b` two columns × 8.
/// In `asm!`: the intrinsics are not in stable Rust.
macro_rules! mmla {
    ($op:literal, $acc:expr, $a:expr, $b:expr) => {{
        let mut acc: int32x4_t = $acc;
        core::arch::asm!(
            concat!($op, " {acc:v}.4s, {a:v}.16b, {b:v}.16b"),
            acc = inout(vreg) acc,
            a = in(vreg) $a,
            b = in(vreg) $b,
            options(pure, nomem, nostack, preserves_flags)
        );
        acc
    }};
}

/// Two rows' sums, per column pair: high bytes' and low bytes'.
type Acc = ([int32x4_t; 8], [int32x4_t; 8]);

/// One group (8 k) of two rows: `a0`, `a1` each 8 i16 activations, `w` the group's 8 column
/// pairs.
#[inline(always)]
unsafe fn group(a0: *const i16, a1: *const i16, w: *const i8, acc: Acc) -> Acc {
    let (mut hi, mut lo) = acc;
    let (r0, r1) = (vld1q_s8(a0 as *const i8), vld1q_s8(a1 as *const i8));
    // little-endian i16: even bytes low, odd bytes high; two rows × 8 each
    let high = vuzp2q_s8(r0, r1);
    let low = vuzp1q_s8(r0, r1);
    let w0 = vld1q_s8_x4(w);
    let w1 = vld1q_s8_x4(w.add(64));
    let w = [w0.0, w0.1, w0.2, w0.3, w1.0, w1.1, w1.2, w1.3];
    for c in 0..8 {
        hi[c] = mmla!("smmla", hi[c], high, w[c]);
        lo[c] = mmla!("usmmla", lo[c], low, w[c]);
    }
    (hi, lo)
}

/// Rows `first`, `first + 1` of the tile's exact sums into `spill`.
#[inline(always)]
unsafe fn two_rows(
    a: *const i16,
    ars: usize,
    w: *const i8,
    pairs: usize,
    spill: &mut [[i32; NEON_NR]; NEON_MR],
    first: usize,
) {
    let z = vdupq_n_s32(0);
    let mut acc: Acc = ([z; 8], [z; 8]);
    let (a0, a1) = (a, a.add(2 * ars));
    let whole = pairs / 4;
    for g in 0..whole {
        acc = group(a0.add(8 * g), a1.add(8 * g), w.add(g * GROUP_BYTES), acc);
    }
    let tail = pairs - 4 * whole;
    if tail > 0 {
        // the activations past the last pair meet zero weights: zeros here add nothing
        let mut at = [[0i16; 8]; 2];
        core::ptr::copy_nonoverlapping(a0.add(8 * whole), at[0].as_mut_ptr(), 2 * tail);
        core::ptr::copy_nonoverlapping(a1.add(8 * whole), at[1].as_mut_ptr(), 2 * tail);
        acc = group(at[0].as_ptr(), at[1].as_ptr(), w.add(whole * GROUP_BYTES), acc);
    }
    let (hi, lo) = acc;
    // a = 256 · high + low; each block [r0·c, r0·c', r1·c, r1·c'] for columns c, c' = 2p, 2p + 1
    let s: [int32x4_t; 8] = core::array::from_fn(|c| vaddq_s32(vshlq_n_s32(hi[c], 8), lo[c]));
    for q in 0..4 {
        let (x, y) = (vreinterpretq_s64_s32(s[2 * q]), vreinterpretq_s64_s32(s[2 * q + 1]));
        vst1q_s32(spill[first].as_mut_ptr().add(4 * q), vreinterpretq_s32_s64(vzip1q_s64(x, y)));
        vst1q_s32(spill[first + 1].as_mut_ptr().add(4 * q), vreinterpretq_s32_s64(vzip2q_s64(x, y)));
    }
}

/// The I8MM kernel over a panel regrouped by [`octets`].
///
/// # Safety
/// See [`super::KernelQ`], with `w` an [`octets`] copy of the panel; the CPU has NEON and
/// I8MM; the strip holds [`NEON_MR`] rows (as every aarch64 strip does).
#[target_feature(enable = "neon,i8mm")]
pub unsafe fn neon_i8mm(a: *const i16, ars: usize, w: *const i8, pairs: usize, t: &Tile, sa: *const f32) {
    let mut spill = [[0i32; NEON_NR]; NEON_MR];
    for first in (0..t.rows).step_by(2) {
        two_rows(a.add(2 * first * ars), ars, w, pairs, &mut spill, first);
    }
    store(&spill, t, sa);
}
