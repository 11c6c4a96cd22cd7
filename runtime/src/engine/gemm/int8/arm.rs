//! NEON, the f32 kernel's 6 × 16 tile: `ld2` splits each panel row into the pairs' first
//! and second weights, widened to i16; `smlal` by each row's two activations adds them to
//! i32 lanes. The sums are exact integers, so their order does not matter: the same bits
//! as every other kernel.

use super::super::kernels::arm::{NEON_MR, NEON_NR};
use super::{write_out, Tile};
use core::arch::aarch64::*;

/// # Safety
/// See [`super::KernelQ`]; the CPU has NEON (every aarch64 CPU).
// constant-index loops move the sums out of the registers (see the spill below)
#[allow(clippy::needless_range_loop)]
#[target_feature(enable = "neon")]
pub unsafe fn neon(a: *const i16, ars: usize, b: *const i8, kc2: usize, t: &Tile, sa: *const f32) {
    const MR: usize = NEON_MR;
    const NR: usize = NEON_NR;
    let mut acc = [[vdupq_n_s32(0); 4]; MR];
    for p in 0..kc2 {
        // 16 columns × (first, second) weight of pair p
        let w = vld2q_s8(b.add(2 * p * NR));
        let (f_lo, f_hi) = (vmovl_s8(vget_low_s8(w.0)), vmovl_high_s8(w.0));
        let (s_lo, s_hi) = (vmovl_s8(vget_low_s8(w.1)), vmovl_high_s8(w.1));
        for (r, acc_r) in acc.iter_mut().enumerate() {
            let ap = a.add(2 * (r * ars + p));
            let (x0, x1) = (*ap, *ap.add(1));
            acc_r[0] = vmlal_n_s16(vmlal_n_s16(acc_r[0], vget_low_s16(f_lo), x0), vget_low_s16(s_lo), x1);
            acc_r[1] = vmlal_high_n_s16(vmlal_high_n_s16(acc_r[1], f_lo, x0), s_lo, x1);
            acc_r[2] = vmlal_n_s16(vmlal_n_s16(acc_r[2], vget_low_s16(f_hi), x0), vget_low_s16(s_hi), x1);
            acc_r[3] = vmlal_high_n_s16(vmlal_high_n_s16(acc_r[3], f_hi, x0), s_hi, x1);
        }
    }
    // out of the registers by constant indices (see the f32 kernel)
    let mut spill = [[0i32; NR]; MR];
    for r in 0..MR {
        for h in 0..4 {
            vst1q_s32(spill[r].as_mut_ptr().add(4 * h), acc[r][h]);
        }
    }
    store(&spill, t, sa);
}

/// [`super::quantise_row`] in NEON: the largest magnitude by `fmaxnm` (which, like
/// `f32::max`, passes over a NaN), the non-finite probe as a sum of `v · 0`, then
/// `fcvtns` (round to nearest, ties to even: `round_even`'s bits) and a narrowing to i16
/// that never saturates for a finite row (|v · inv| ≤ 32767 plus rounding).
///
/// # Safety
/// The CPU has NEON; `q` holds at least `2·⌈len/2⌉` values.
#[target_feature(enable = "neon")]
pub unsafe fn quantise_row_neon(x: &[f32], q: &mut [core::mem::MaybeUninit<i16>]) -> f32 {
    let n = x.len();
    assert!(q.len() >= n.div_ceil(2) * 2);
    let body = n - n % 4;
    let (mut m, mut z, zero) = (vdupq_n_f32(0.0), vdupq_n_f32(0.0), vdupq_n_f32(0.0));
    for i in (0..body).step_by(4) {
        let v = vld1q_f32(x.as_ptr().add(i));
        m = vmaxnmq_f32(m, vabsq_f32(v));
        z = vaddq_f32(z, vmulq_f32(v, zero));
    }
    let (inv, s) = super::scan_rest(vmaxnmvq_f32(m), vaddvq_f32(z), &x[body..]);
    let q = &mut q[..n.div_ceil(2) * 2];
    let out = q.as_mut_ptr() as *mut i16;
    if inv == 0.0 {
        super::zeros_from(q, 0);
        return s;
    }
    let vinv = vdupq_n_f32(inv);
    for i in (0..body).step_by(4) {
        let r = vcvtnq_s32_f32(vmulq_f32(vld1q_f32(x.as_ptr().add(i)), vinv));
        vst1_s16(out.add(i), vqmovn_s32(r));
    }
    for (i, &v) in x.iter().enumerate().skip(body) {
        q[i].write(super::round_even(v * inv).clamp(-super::QMAX, super::QMAX) as i16);
    }
    super::zeros_from(q, n);
    s
}

/// The sums of a tile into C, as [`write_out`], four lanes at a time for a whole tile.
///
/// # Safety
/// As for [`super::KernelQ`].
#[target_feature(enable = "neon")]
pub(super) unsafe fn store(spill: &[[i32; NEON_NR]; NEON_MR], t: &Tile, sa: *const f32) {
    if t.cols == NEON_NR && t.cs == 1 {
        for (r, row) in spill.iter().enumerate().take(t.rows) {
            let s = vdupq_n_f32(*sa.add(r));
            for h in 0..4 {
                let sum = vcvtq_f32_s32(vld1q_s32(row.as_ptr().add(4 * h)));
                let v = vmulq_f32(vmulq_f32(sum, vld1q_f32(t.scale.add(4 * h))), s);
                let d = t.c.add(r * t.rs + 4 * h);
                let v = if t.add { vaddq_f32(vld1q_f32(d), v) } else { v };
                let v = if t.bias.is_null() { v } else { vaddq_f32(v, vld1q_f32(t.bias.add(4 * h))) };
                vst1q_f32(d, v);
            }
        }
    } else {
        write_out(spill, t, sa);
    }
}

/// `acc += b · a.4b[L]`: `SDOT` by element (ARMv8.2 dot product), each of `acc`'s four
/// lanes the sum of four int8 products. In `asm!`: its intrinsic is not in stable Rust.
macro_rules! sdot_lane {
    ($acc:expr, $b:expr, $a:expr, $lane:literal) => {{
        let mut acc: int32x4_t = $acc;
        core::arch::asm!(
            concat!("sdot {acc:v}.4s, {b:v}.16b, {a:v}.4b[", $lane, "]"),
            acc = inout(vreg) acc,
            b = in(vreg) $b,
            a = in(vreg) $a,
            options(pure, nomem, nostack, preserves_flags)
        );
        acc
    }};
}

/// Pairs of k a group of the dot-product kernel covers: 16 values, four `SDOT` quads.
const GROUP: usize = 8;

/// Columns' weights of quad `q` of a group (k = 4q .. 4q + 4): four vectors of four
/// columns × four int8, made from the panel's two pair rows by `zip`.
#[inline(always)]
unsafe fn quad(b: *const i8, q: usize) -> [int8x16_t; 4] {
    let p0 = vld1q_s16_x2(b.add(2 * (2 * q) * NEON_NR) as *const i16);
    let p1 = vld1q_s16_x2(b.add(2 * (2 * q + 1) * NEON_NR) as *const i16);
    [
        vreinterpretq_s8_s16(vzip1q_s16(p0.0, p1.0)),
        vreinterpretq_s8_s16(vzip2q_s16(p0.0, p1.0)),
        vreinterpretq_s8_s16(vzip1q_s16(p0.1, p1.1)),
        vreinterpretq_s8_s16(vzip2q_s16(p0.1, p1.1)),
    ]
}

/// One row's 16 activations of a group split into bytes: `(high, low − 128)`, so that
/// `a = 256 · high + (low − 128) + 128`, each half a signed byte.
#[inline(always)]
unsafe fn halves(a: *const i16) -> (int8x16_t, int8x16_t) {
    let v = vld1q_s8_x2(a as *const i8);
    let hi = vuzp2q_s8(v.0, v.1);
    let lo = veorq_s8(vuzp1q_s8(v.0, v.1), vdupq_n_s8(-128));
    (hi, lo)
}

/// Two rows' sums of a group, both halves: `hi[r][c] += Σ high · w`, `lo[r][c] += Σ low' · w`.
/// Quad by quad, so that the sums, one quad's weights and the rows' halves stay in
/// registers (24 of 32); in and out by value (behind references LLVM stored them every
/// group).
#[inline(always)]
unsafe fn group(a: *const i16, ars: usize, b: *const i8, acc: Acc) -> Acc {
    let (mut hi, mut lo) = acc;
    let rows = [halves(a), halves(a.add(2 * ars))];
    macro_rules! step {
        ($q:literal) => {
            let w = quad(b, $q);
            for r in 0..2 {
                for c in 0..4 {
                    hi[r][c] = sdot_lane!(hi[r][c], w[c], rows[r].0, $q);
                    lo[r][c] = sdot_lane!(lo[r][c], w[c], rows[r].1, $q);
                }
            }
        };
    }
    step!(0);
    step!(1);
    step!(2);
    step!(3);
    (hi, lo)
}

/// Two rows' sums of both halves.
type Acc = ([[int32x4_t; 4]; 2], [[int32x4_t; 4]; 2]);

/// The panel's column sums of the weights, `Σ w` (pairwise adds of each pair row into 16
/// bits: at most 2 · 128 pairs · 128 in magnitude, which fits).
#[inline(always)]
unsafe fn column_sums(b: *const i8, kc2: usize) -> [int32x4_t; 4] {
    let (mut s0, mut s1) = (vdupq_n_s16(0), vdupq_n_s16(0));
    for p in 0..kc2 {
        let v = vld1q_s8_x2(b.add(2 * p * NEON_NR));
        s0 = vpadalq_s8(s0, v.0);
        s1 = vpadalq_s8(s1, v.1);
    }
    [vmovl_s16(vget_low_s16(s0)), vmovl_high_s16(s0), vmovl_s16(vget_low_s16(s1)), vmovl_high_s16(s1)]
}

/// Rows `first`, `first + 1` of the tile's exact sums into `spill`, `sums` the panel's
/// [`column_sums`]: whole groups from the strip and the panel, the last partial one from
/// zero-padded copies.
#[inline(always)]
unsafe fn two_rows(
    a: *const i16,
    ars: usize,
    b: *const i8,
    kc2: usize,
    sums: &[int32x4_t; 4],
    spill: &mut [[i32; NEON_NR]; NEON_MR],
    first: usize,
) {
    let z = vdupq_n_s32(0);
    let mut acc: Acc = ([[z; 4]; 2], [[z; 4]; 2]);
    let whole = kc2 / GROUP;
    for g in 0..whole {
        acc = group(a.add(2 * g * GROUP), ars, b.add(2 * g * GROUP * NEON_NR), acc);
    }
    let tail = kc2 - whole * GROUP;
    if tail > 0 {
        // zeros past the last pair add nothing to any sum (a zero activation's low' is
        // −128, times a zero weight)
        let mut at = [[0i16; 2 * GROUP]; 2];
        let mut bt = [0i8; 2 * GROUP * NEON_NR];
        for (r, row) in at.iter_mut().enumerate() {
            core::ptr::copy_nonoverlapping(a.add(2 * (r * ars + whole * GROUP)), row.as_mut_ptr(), 2 * tail);
        }
        core::ptr::copy_nonoverlapping(b.add(2 * whole * GROUP * NEON_NR), bt.as_mut_ptr(), 2 * tail * NEON_NR);
        acc = group(at.as_ptr() as *const i16, GROUP, bt.as_ptr(), acc);
    }
    let (hi, lo) = acc;
    // a = 256·high + low' + 128: the exact integer sums (below 2³¹, see the module)
    for r in 0..2 {
        for c in 0..4 {
            let v = vaddq_s32(vaddq_s32(vshlq_n_s32(hi[r][c], 8), lo[r][c]), vshlq_n_s32(sums[c], 7));
            vst1q_s32(spill[first + r].as_mut_ptr().add(4 * c), v);
        }
    }
}

/// The dot-product kernel, NEON's 6 × 16 tile: each 16-bit activation split into two
/// signed bytes, so that `SDOT` (16 int8 multiply-adds an instruction) gives the exact
/// 16 × 8-bit sums in two products, the weights' column sums making up the low byte's
/// offset. Two rows at a time, every sum in a register (the panel's quads re-zipped for
/// each pair of rows: cheaper than a copy regrouped once). The same integers as every
/// other kernel.
///
/// # Safety
/// See [`super::KernelQ`]; the CPU has NEON and the dot product (`dotprod`).
#[target_feature(enable = "neon,dotprod")]
pub unsafe fn neon_dot(a: *const i16, ars: usize, b: *const i8, kc2: usize, t: &Tile, sa: *const f32) {
    let mut spill = [[0i32; NEON_NR]; NEON_MR];
    let sums = column_sums(b, kc2);
    for first in (0..t.rows).step_by(2) {
        two_rows(a.add(2 * first * ars), ars, b, kc2, &sums, &mut spill, first);
    }
    store(&spill, t, sa);
}
