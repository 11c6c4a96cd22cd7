//! int8 weights × 16-bit activations: the product every int8 model runs on the threaded
//! backend. Each row of A is quantised per k block to i16 (`q = round(x · 32767 / max|x|)`,
//! ties to even, one f32 scale per row and block), multiplied with the int8 weights in exact
//! i32 sums of pairs (`vpdpwssd` on AVX-512 VNNI, `vpmaddwd` + add on AVX-512 BW and AVX2,
//! plain integer loops elsewhere), then `v = (f32(sum) · scale_b[j]) · scale_a[i]` and
//! `C ← C + v` (or `C ← v`), each rounded once. Integer sums are exact, so every instruction
//! set and thread count gives the same bits.
//!
//! Why 16 bits and not 8 (`vpdpbusd`): on the shipped model 8-bit per-row activations take the
//! ε̂ NMSE against PyTorch from 4.6e-4 to 1.2e-3–1.4e-3 (bound 5e-4), 16-bit ones leave it at
//! 4.6e-4 (`cargo run --release -p mofusion-export --example activation_quantisation`).
//!
//! Range: |a| ≤ 32767 and |b| ≤ 128, so a pair is below 2²³ and a block of [`super::KC`] = 256
//! values (128 pairs) below 2³⁰: no i32 sum can overflow.
//!
//! Layouts: a strip of A is `MR` quantised rows of `2·⌈kc/2⌉` i16 (row r's pair p at
//! `2·(r·⌈kc/2⌉ + p)`), a panel of B `[kc/2][NR][2]` int8 (column j's pair p at
//! `2·(p·NR + j)`; the kernels widen each to i16 as they load it, so B streams from memory at
//! one byte a weight); an odd k block is padded with a zero.

use super::kernels::Tile;
use core::mem::MaybeUninit;
use mofusion_core::MatRef;

/// The largest quantised magnitude.
pub const QMAX: f32 = 32767.0;

/// A q16 kernel: `(strip, row stride, panel, pairs, tile, row scales)`, the strip's row r
/// pair p at `strip[2·(r·stride + p)]`. Safety: the strip addresses `MR` rows of
/// `2 · pairs` i16, the panel `NR · 2 · pairs` int8, the tile `rows × cols` writable floats of C,
/// `cols` column scales in `tile.scale` (never null) and `MR` row scales.
pub type KernelQ = unsafe fn(*const i16, usize, *const i8, usize, &Tile, *const f32);

/// Rounds to the nearest integer, ties to even, for |v| < 2²² (adding 1.5 · 2²³ leaves no
/// fraction bits): the same bits as the vector conversions' default rounding, on every target.
#[inline(always)]
fn round_even(v: f32) -> f32 {
    const MAGIC: f32 = 12_582_912.0;
    (v + MAGIC) - MAGIC
}

/// Rows whose largest magnitude is below this quantise to zeros (scale 0): `QMAX / max`
/// would overflow, and their products are below anything f32 sums of the model resolve.
pub const MIN_MAX: f32 = 1e-30;

/// A row's `(1 / scale, scale)` from its largest magnitude, and whether it holds a NaN or an
/// infinity (then the scale is NaN, so the product's outputs are NaN as they would be in f32).
#[inline(always)]
fn row_scale(amax: f32, non_finite: bool) -> (f32, f32) {
    if non_finite {
        (0.0, f32::NAN)
    } else if amax < MIN_MAX {
        (0.0, 0.0)
    } else {
        (QMAX / amax, amax / QMAX)
    }
}

/// One row's block `x` (`kc` floats) quantised into `q` (`2·⌈kc/2⌉` i16, the odd tail
/// zero); returns its scale (0 for a row of zeros, NaN for a row with a NaN or an infinity).
fn quantise_row(x: &[f32], q: &mut [MaybeUninit<i16>]) -> f32 {
    #[cfg(target_arch = "x86_64")]
    if x86::has_avx512_quantiser() {
        // SAFETY: the CPU has the features; the function reads x and writes q within bounds
        return unsafe { x86::quantise_row_avx512(x, q) };
    }
    #[cfg(target_arch = "x86_64")]
    if x86::has_avx2_quantiser() {
        // SAFETY: as above
        return unsafe { x86::quantise_row_avx2(x, q) };
    }
    #[cfg(target_arch = "aarch64")]
    if std::arch::is_aarch64_feature_detected!("neon") {
        // SAFETY: as above
        return unsafe { arm::quantise_row_neon(x, q) };
    }
    quantise_row_portable(x, q)
}

/// [`quantise_row`] in plain code (the vector version gives the same bits).
pub fn quantise_row_portable(x: &[f32], q: &mut [MaybeUninit<i16>]) -> f32 {
    let amax = x.iter().fold(0.0f32, |m, v| m.max(v.abs()));
    // v · 0 is NaN exactly when v is NaN or infinite
    let probe = x.iter().fold(0.0f32, |z, v| z + v * 0.0);
    let (inv, s) = row_scale(amax, probe.is_nan());
    for (d, &v) in q.iter_mut().zip(x) {
        d.write(round_even(v * inv).clamp(-QMAX, QMAX) as i16);
    }
    q[x.len()..].iter_mut().for_each(|d| {
        d.write(0);
    });
    s
}

/// Rows `rows` (at most `mr`) of A's columns `k0..k0 + kc`, quantised: row r into
/// `q[r·2⌈kc/2⌉ ..]` (zero past the last row and column) and its scale into `scale[r]` (0 for
/// rows past the end and rows of zeros).
#[allow(clippy::too_many_arguments)]
pub fn quantise_strip(
    a: &MatRef,
    q: &mut [MaybeUninit<i16>],
    scale: &mut [f32],
    rows: core::ops::Range<usize>,
    k0: usize,
    kc: usize,
    mr: usize,
    row: &mut [f32; super::KC],
) {
    let len = 2 * kc.div_ceil(2);
    for r in 0..mr {
        let i = rows.start + r;
        let qr = &mut q[r * len..(r + 1) * len];
        if i >= rows.end {
            qr.iter_mut().for_each(|d| {
                d.write(0);
            });
            scale[r] = 0.0;
            continue;
        }
        let start = a.offset + i * a.rs + k0 * a.cs;
        scale[r] = if a.cs == 1 {
            quantise_row(&a.data[start..start + kc], qr)
        } else {
            for (p, v) in row[..kc].iter_mut().enumerate() {
                *v = a.data[start + p * a.cs];
            }
            quantise_row(&row[..kc], qr)
        };
    }
}

/// The sums of a tile into C: `(f32(sum) · scale_b[j]) · scale_a[r]`, element by element.
///
/// # Safety
/// As for [`KernelQ`]; `acc` holds at least `tile.rows` rows of `tile.cols` sums.
#[inline(always)]
unsafe fn write_out<const NR: usize>(acc: &[[i32; NR]], t: &Tile, sa: *const f32) {
    for (r, row) in acc.iter().enumerate().take(t.rows) {
        for (j, &sum) in row.iter().enumerate().take(t.cols) {
            let v = (sum as f32 * *t.scale.add(j)) * *sa.add(r);
            let d = t.c.add(r * t.rs + j * t.cs);
            let v = if t.add { *d + v } else { v };
            *d = if t.bias.is_null() { v } else { v + *t.bias.add(j) };
        }
    }
}

/// The portable kernel (the portable f32 kernel's 4 × 16 tile): integer loops.
///
/// # Safety
/// See [`KernelQ`].
pub unsafe fn portable(a: *const i16, ars: usize, b: *const i8, kc2: usize, t: &Tile, sa: *const f32) {
    const MR: usize = super::kernels::PORTABLE_MR;
    const NR: usize = super::kernels::PORTABLE_NR;
    let mut acc = [[0i32; NR]; MR];
    for p in 0..kc2 {
        let bp = b.add(2 * p * NR);
        for (r, acc_r) in acc.iter_mut().enumerate() {
            let ap = a.add(2 * (r * ars + p));
            let (x0, x1) = (*ap as i32, *ap.add(1) as i32);
            for (j, v) in acc_r.iter_mut().enumerate() {
                *v += x0 * *bp.add(2 * j) as i32 + x1 * *bp.add(2 * j + 1) as i32;
            }
        }
    }
    write_out(&acc, t, sa);
}

#[cfg(target_arch = "aarch64")]
pub mod arm {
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
        let mut amax = vmaxnmvq_f32(m);
        let mut probe = vaddvq_f32(z);
        for &v in &x[body..] {
            amax = amax.max(v.abs());
            probe += v * 0.0;
        }
        let (inv, s) = super::row_scale(amax, probe.is_nan());
        let out = q.as_mut_ptr() as *mut i16;
        if inv == 0.0 {
            q[..n.div_ceil(2) * 2].iter_mut().for_each(|d| {
                d.write(0);
            });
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
        q[n..].iter_mut().for_each(|d| {
            d.write(0);
        });
        s
    }

    /// The sums of a tile into C, as [`write_out`], four lanes at a time for a whole tile.
    ///
    /// # Safety
    /// As for [`super::KernelQ`].
    #[target_feature(enable = "neon")]
    unsafe fn store(spill: &[[i32; NEON_NR]; NEON_MR], t: &Tile, sa: *const f32) {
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
}

#[cfg(target_arch = "x86_64")]
pub mod x86 {
    //! AVX-512 (12 × 32 or the short 8 × 32: `vpdpwssd` with VNNI, else `vpmaddwd` + `vpaddd`)
    //! and AVX2 (6 × 16 or the short 5 × 16, `vpmaddwd` + `vpaddd`): the f32 kernels' tiles.

    use super::super::kernels::x86::{AVX2_MR, AVX2_MR_SHORT, AVX2_NR, AVX512_MR, AVX512_MR_SHORT, AVX512_NR};
    use super::{write_out, Tile};
    use core::arch::x86_64::*;
    use core::mem::MaybeUninit;

    macro_rules! kernel {
        ($name:ident, $feat:literal, $ivec:ty, $lanes:expr, $mr:expr, $nr:expr, $zero:ident, $load:ident,
         $set1:ident, $dot:expr, $cvt:ident, $mul:ident, $add:ident, $loadps:ident, $storeps:ident, $storei:ident,
         $set1ps:ident) => {
            /// # Safety
            /// See [`super::KernelQ`]; the CPU has the named features.
            #[target_feature(enable = $feat)]
            pub unsafe fn $name(a: *const i16, ars: usize, b: *const i8, kc2: usize, t: &Tile, sa: *const f32) {
                const MR: usize = $mr;
                const NR: usize = $nr;
                const H: usize = NR / $lanes;
                let mut acc: [[$ivec; H]; MR] = [[$zero(); H]; MR];
                for p in 0..kc2 {
                    let bp = b.add(2 * p * NR);
                    let mut bv: [$ivec; H] = [$zero(); H];
                    for (h, v) in bv.iter_mut().enumerate() {
                        *v = $load(bp.add(2 * h * $lanes));
                    }
                    let ap = (a as *const i32).add(p);
                    for (r, acc_r) in acc.iter_mut().enumerate() {
                        let x = $set1(ap.add(r * ars).read_unaligned());
                        for h in 0..H {
                            acc_r[h] = $dot(acc_r[h], x, bv[h]);
                        }
                    }
                }
                if t.cols == NR && t.cs == 1 && t.bias.is_null() {
                    for (r, acc_r) in acc.iter().enumerate().take(t.rows) {
                        let s = $set1ps(*sa.add(r));
                        for (h, &sum) in acc_r.iter().enumerate() {
                            let v = $mul($mul($cvt(sum), $loadps(t.scale.add(h * $lanes))), s);
                            let d = t.c.add(r * t.rs + h * $lanes);
                            $storeps(d, if t.add { $add($loadps(d), v) } else { v });
                        }
                    }
                } else if t.cols == NR && t.cs == 1 {
                    for (r, acc_r) in acc.iter().enumerate().take(t.rows) {
                        let s = $set1ps(*sa.add(r));
                        for (h, &sum) in acc_r.iter().enumerate() {
                            let v = $mul($mul($cvt(sum), $loadps(t.scale.add(h * $lanes))), s);
                            let d = t.c.add(r * t.rs + h * $lanes);
                            let v = if t.add { $add($loadps(d), v) } else { v };
                            $storeps(d, $add(v, $loadps(t.bias.add(h * $lanes))));
                        }
                    }
                } else {
                    let mut spill = [[0i32; NR]; MR];
                    for (row, acc_r) in spill.iter_mut().zip(&acc) {
                        for (h, &sum) in acc_r.iter().enumerate() {
                            $storei(row.as_mut_ptr().add(h * $lanes) as *mut _, sum);
                        }
                    }
                    write_out(&spill, t, sa);
                }
            }
        };
    }

    /// [`super::quantise_row`] with AVX-512: the same max, product and ties-to-even rounding
    /// (`vcvtps2dq` in the default rounding mode) as the portable loop.
    ///
    /// Whether this CPU runs [`quantise_row_avx512`].
    pub fn has_avx512_quantiser() -> bool {
        std::arch::is_x86_feature_detected!("avx512f")
            && std::arch::is_x86_feature_detected!("avx512bw")
            && std::arch::is_x86_feature_detected!("avx512vl")
    }

    /// # Safety
    /// The CPU has AVX-512 F, BW and VL; `q` holds at least `2·⌈x.len()/2⌉` values.
    #[target_feature(enable = "avx512f,avx512bw,avx512vl")]
    pub unsafe fn quantise_row_avx512(x: &[f32], q: &mut [MaybeUninit<i16>]) -> f32 {
        let n = x.len();
        assert!(q.len() >= n.div_ceil(2) * 2);
        let (mut m, mut z, zero) = (_mm512_setzero_ps(), _mm512_setzero_ps(), _mm512_setzero_ps());
        let mut i = 0;
        while i < n {
            let mask: __mmask16 = if n - i >= 16 { 0xFFFF } else { (1u16 << (n - i)) - 1 };
            let v = _mm512_maskz_loadu_ps(mask, x.as_ptr().add(i));
            m = _mm512_max_ps(m, _mm512_abs_ps(v));
            z = _mm512_add_ps(z, _mm512_mul_ps(v, zero));
            i += 16;
        }
        let amax = _mm512_reduce_max_ps(m);
        let (inv, s) = super::row_scale(amax, _mm512_reduce_add_ps(z).is_nan());
        let vinv = _mm512_set1_ps(inv);
        let mut i = 0;
        while i < n {
            let mask: __mmask16 = if n - i >= 16 { 0xFFFF } else { (1u16 << (n - i)) - 1 };
            let v = _mm512_maskz_loadu_ps(mask, x.as_ptr().add(i));
            let r = _mm512_cvtepi32_epi16(_mm512_cvtps_epi32(_mm512_mul_ps(v, vinv)));
            _mm256_mask_storeu_epi16((q.as_mut_ptr() as *mut i16).add(i), mask, r);
            i += 16;
        }
        q[n..].iter_mut().for_each(|d| {
            d.write(0);
        });
        s
    }

    /// Whether this CPU runs [`quantise_row_avx2`].
    pub fn has_avx2_quantiser() -> bool {
        std::arch::is_x86_feature_detected!("avx2")
    }

    /// [`super::quantise_row`] with AVX2, 8 values at a time: the same max, product and
    /// ties-to-even rounding (`vcvtps2dq`) as the portable loop; a row whose scale's inverse
    /// is 0 (zeros, or a NaN or an infinity) is all zeros there, and written as zeros here
    /// (`vcvtps2dq` would turn a NaN into −32768 after the saturating pack).
    ///
    /// # Safety
    /// The CPU has AVX2; `q` holds at least `2·⌈x.len()/2⌉` values.
    #[target_feature(enable = "avx2")]
    pub unsafe fn quantise_row_avx2(x: &[f32], q: &mut [MaybeUninit<i16>]) -> f32 {
        let n = x.len();
        assert!(q.len() >= n.div_ceil(2) * 2);
        let body = n - n % 8;
        let sign = _mm256_set1_ps(-0.0);
        let (mut m, mut z, zero) = (_mm256_setzero_ps(), _mm256_setzero_ps(), _mm256_setzero_ps());
        for i in (0..body).step_by(8) {
            let v = _mm256_loadu_ps(x.as_ptr().add(i));
            m = _mm256_max_ps(m, _mm256_andnot_ps(sign, v));
            z = _mm256_add_ps(z, _mm256_mul_ps(v, zero));
        }
        let mut lanes = [0.0f32; 8];
        _mm256_storeu_ps(lanes.as_mut_ptr(), m);
        let mut amax = lanes.iter().fold(0.0f32, |a, &v| a.max(v));
        _mm256_storeu_ps(lanes.as_mut_ptr(), z);
        let mut probe = lanes.iter().fold(0.0f32, |a, &v| a + v);
        for &v in &x[body..] {
            amax = amax.max(v.abs());
            probe += v * 0.0;
        }
        let (inv, s) = super::row_scale(amax, probe.is_nan());
        let out = q.as_mut_ptr() as *mut i16;
        if inv == 0.0 {
            q[..n.div_ceil(2) * 2].iter_mut().for_each(|d| {
                d.write(0);
            });
            return s;
        }
        // every value finite and |v · inv| ≤ 32767 (+ rounding): the pack never saturates
        let vinv = _mm256_set1_ps(inv);
        let mut tail = [0.0f32; 8];
        tail[..n - body].copy_from_slice(&x[body..]);
        for i in (0..n).step_by(8) {
            let src = if i < body { x.as_ptr().add(i) } else { tail.as_ptr() };
            let r = _mm256_cvtps_epi32(_mm256_mul_ps(_mm256_loadu_ps(src), vinv));
            let h = _mm_packs_epi32(_mm256_castsi256_si128(r), _mm256_extracti128_si256::<1>(r));
            if i < body {
                _mm_storeu_si128(out.add(i) as *mut __m128i, h);
            } else {
                let mut t = [0i16; 8];
                _mm_storeu_si128(t.as_mut_ptr() as *mut __m128i, h);
                for (j, &v) in t.iter().enumerate().take(n - body) {
                    q[i + j].write(v);
                }
            }
        }
        q[n..].iter_mut().for_each(|d| {
            d.write(0);
        });
        s
    }

    /// `vpdpwssd` written out: LLVM otherwise lowers `_mm512_dpwssd_epi32` to `vpmaddwd` +
    /// `vpaddd` (two instructions for one: the kernel ran at 1.2× the f32 one instead of ~2×).
    #[target_feature(enable = "avx512f,avx512bw,avx512vnni")]
    #[inline]
    unsafe fn dot512_vnni(mut acc: __m512i, a: __m512i, b: __m512i) -> __m512i {
        core::arch::asm!(
            "vpdpwssd {acc}, {a}, {b}",
            acc = inout(zmm_reg) acc,
            a = in(zmm_reg) a,
            b = in(zmm_reg) b,
            options(pure, nomem, nostack, preserves_flags)
        );
        acc
    }
    /// 16 columns' pairs of int8 B (32 bytes) widened to i16 pairs.
    #[target_feature(enable = "avx512f,avx512bw")]
    #[inline]
    unsafe fn load512(p: *const i8) -> __m512i {
        _mm512_cvtepi8_epi16(_mm256_loadu_si256(p as *const __m256i))
    }
    /// 8 columns' pairs of int8 B (16 bytes) widened to i16 pairs.
    #[target_feature(enable = "avx2,fma,f16c")]
    #[inline]
    unsafe fn load256(p: *const i8) -> __m256i {
        _mm256_cvtepi8_epi16(_mm_loadu_si128(p as *const __m128i))
    }
    #[target_feature(enable = "avx512f,avx512bw")]
    #[inline]
    unsafe fn dot512(acc: __m512i, a: __m512i, b: __m512i) -> __m512i {
        _mm512_add_epi32(acc, _mm512_madd_epi16(a, b))
    }
    #[target_feature(enable = "avx2,fma,f16c")]
    #[inline]
    unsafe fn dot256(acc: __m256i, a: __m256i, b: __m256i) -> __m256i {
        _mm256_add_epi32(acc, _mm256_madd_epi16(a, b))
    }

    /// The AVX-512 kernels: one body per (dot product, tile rows).
    macro_rules! avx512 {
        ($name:ident, $feat:literal, $dot:ident, $mr:expr) => {
            kernel!(
                $name,
                $feat,
                __m512i,
                16,
                $mr,
                AVX512_NR,
                _mm512_setzero_si512,
                load512,
                _mm512_set1_epi32,
                $dot,
                _mm512_cvtepi32_ps,
                _mm512_mul_ps,
                _mm512_add_ps,
                _mm512_loadu_ps,
                _mm512_storeu_ps,
                _mm512_storeu_si512,
                _mm512_set1_ps
            );
        };
    }

    avx512!(avx512_vnni, "avx512f,avx512bw,avx512vnni", dot512_vnni, AVX512_MR);
    avx512!(avx512_vnni_short, "avx512f,avx512bw,avx512vnni", dot512_vnni, AVX512_MR_SHORT);
    avx512!(avx512, "avx512f,avx512bw", dot512, AVX512_MR);
    avx512!(avx512_short, "avx512f,avx512bw", dot512, AVX512_MR_SHORT);
    /// The AVX2 kernels: one body per tile rows.
    macro_rules! avx2 {
        ($name:ident, $mr:expr) => {
            kernel!(
                $name,
                "avx2,fma,f16c",
                __m256i,
                8,
                $mr,
                AVX2_NR,
                _mm256_setzero_si256,
                load256,
                _mm256_set1_epi32,
                dot256,
                _mm256_cvtepi32_ps,
                _mm256_mul_ps,
                _mm256_add_ps,
                _mm256_loadu_ps,
                _mm256_storeu_ps,
                _mm256_storeu_si256,
                _mm256_set1_ps
            );
        };
    }

    avx2!(avx2, AVX2_MR);
    avx2!(avx2_short, AVX2_MR_SHORT);
}

/// B's int8 panels in pairs.
pub trait PairPanels: Sync {
    /// Rows `k0..k0 + kc` of panel `panel` as `[kc.div_ceil(2)][nr][2]` int8, in place or
    /// packed into `buf` (at least `2 · kc.div_ceil(2) · nr` long).
    fn panel(&self, panel: usize, k0: usize, kc: usize, buf: &mut [MaybeUninit<i8>]) -> *const i8;
    /// The column scales from column `j0`.
    fn scale(&self, j0: usize) -> *const f32;
}

/// int8 B read through strides (element (p, j) at `q[offset + p·rs + j·cs]`), `k × n`.
pub struct Strided<'a> {
    pub q: &'a [i8],
    pub scale: &'a [f32],
    pub offset: usize,
    pub rs: usize,
    pub cs: usize,
    pub k: usize,
    pub n: usize,
    pub nr: usize,
}

impl PairPanels for Strided<'_> {
    fn panel(&self, panel: usize, k0: usize, kc: usize, buf: &mut [MaybeUninit<i8>]) -> *const i8 {
        let (nr, j0) = (self.nr, panel * self.nr);
        let cols = nr.min(self.n - j0);
        for p in 0..2 * kc.div_ceil(2) {
            let row = k0 + p;
            for jj in 0..nr {
                let v = if p < kc && row < self.k && jj < cols {
                    self.q[self.offset + row * self.rs + (j0 + jj) * self.cs]
                } else {
                    0
                };
                buf[2 * ((p / 2) * nr + jj) + p % 2] = MaybeUninit::new(v);
            }
        }
        buf.as_ptr() as *const i8
    }

    fn scale(&self, j0: usize) -> *const f32 {
        self.scale[j0..].as_ptr()
    }
}

/// int8 B packed once, as [`super::panels::InPlace`]: k block by k block, each block's panels
/// one after another, each panel's rows (rounded up to even) as pairs.
pub struct InPlace<'a> {
    pub data: &'a [i8],
    pub scale: &'a [f32],
    pub panels: usize,
    pub nr: usize,
}

impl InPlace<'_> {
    /// Where rows `k0..k0 + kc` of panel `panel` start (k0 a multiple of [`super::KC`], so
    /// even, and every block before it whole).
    pub fn start(panels: usize, nr: usize, panel: usize, k0: usize, kc: usize) -> usize {
        k0 * panels * nr + panel * 2 * kc.div_ceil(2) * nr
    }
}

impl PairPanels for InPlace<'_> {
    fn panel(&self, panel: usize, k0: usize, kc: usize, _buf: &mut [MaybeUninit<i8>]) -> *const i8 {
        let start = Self::start(self.panels, self.nr, panel, k0, kc);
        self.data[start..start + 2 * kc.div_ceil(2) * self.nr].as_ptr()
    }

    fn scale(&self, j0: usize) -> *const f32 {
        self.scale[j0..].as_ptr()
    }
}

/// `q` (`k × n` int8 through strides) packed as [`InPlace`] panels for tiles `nr` wide into
/// `out` (`panels · 2⌈k/2⌉ · nr` int8).
pub fn pack_into(src: &Strided, out: &mut [i8]) {
    let (k, n, nr) = (src.k, src.n, src.nr);
    let panels = n.div_ceil(nr);
    for k0 in (0..k).step_by(super::KC) {
        let kc = super::KC.min(k - k0);
        for panel in 0..panels {
            let at = InPlace::start(panels, nr, panel, k0, kc);
            let len = 2 * kc.div_ceil(2) * nr;
            // SAFETY: MaybeUninit<i8> has i8's layout and every element is initialised already
            let buf = unsafe { &mut *(&mut out[at..at + len] as *mut [i8] as *mut [MaybeUninit<i8>]) };
            src.panel(panel, k0, kc, buf);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Rows of every length 1..=256 (masked tails), zeros, ties (values landing on k + ½
    /// after scaling), huge and tiny magnitudes.
    fn rows() -> Vec<Vec<f32>> {
        let mut v = Vec::new();
        let mut s = 0x9E37_79B9u32;
        for n in 1..=256usize {
            v.push(
                (0..n)
                    .map(|_| {
                        s ^= s << 13;
                        s ^= s >> 17;
                        s ^= s << 5;
                        (s as f32 / u32::MAX as f32 - 0.5) * 7.0
                    })
                    .collect(),
            );
        }
        v.push(vec![0.0; 37]);
        // max 32767 → scale 1: every value x + 0.5 is a tie
        v.push((0..64).map(|i| if i == 0 { 32767.0 } else { i as f32 - 31.5 }).collect());
        v.push((0..50).map(|i| (i as f32 - 25.0) * 1e30).collect());
        v.push((0..50).map(|i| (i as f32 - 25.0) * 1e-38).collect());
        v.push((0..50).map(|i| (i as f32 - 25.0) * 1e-31).collect());
        for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
            for at in [0, 15, 16, 33] {
                let mut r: Vec<f32> = (0..34).map(|i| i as f32 - 17.0).collect();
                r[at] = bad;
                v.push(r);
            }
        }
        v
    }

    #[test]
    fn ties_round_to_even() {
        assert_eq!([0.5f32, 1.5, 2.5, -0.5, -1.5, 3.4999998].map(round_even), [0.0, 2.0, 2.0, -0.0, -2.0, 3.0]);
    }

    #[test]
    fn vector_quantisers_give_the_portable_bits() {
        #[cfg(target_arch = "x86_64")]
        for (name, has, f) in [
            (
                "avx512",
                x86::has_avx512_quantiser(),
                x86::quantise_row_avx512 as unsafe fn(&[f32], &mut [MaybeUninit<i16>]) -> f32,
            ),
            ("avx2", x86::has_avx2_quantiser(), x86::quantise_row_avx2),
        ] {
            check(name, has, f);
        }
        #[cfg(target_arch = "aarch64")]
        check("neon", std::arch::is_aarch64_feature_detected!("neon"), arm::quantise_row_neon);
        #[allow(dead_code)]
        fn check(name: &str, has: bool, f: unsafe fn(&[f32], &mut [MaybeUninit<i16>]) -> f32) {
            if !has {
                return;
            }
            for x in rows() {
                let len = 2 * x.len().div_ceil(2);
                let (mut a, mut b) = (vec![MaybeUninit::new(7i16); len], vec![MaybeUninit::new(-7i16); len]);
                let sa = quantise_row_portable(&x, &mut a);
                // SAFETY: the CPU has the features
                let sb = unsafe { f(&x, &mut b) };
                // SAFETY: both wrote every element
                let (a, b): (Vec<i16>, Vec<i16>) = unsafe {
                    (a.iter().map(|v| v.assume_init()).collect(), b.iter().map(|v| v.assume_init()).collect())
                };
                assert_eq!(
                    (sa.to_bits(), &a),
                    (sb.to_bits(), &b),
                    "{name}: a row of {}: {:?}",
                    x.len(),
                    &x[..x.len().min(4)]
                );
                let amax = x.iter().fold(0.0f32, |m, v| m.max(v.abs()));
                if x.iter().any(|v| !v.is_finite()) {
                    assert!(sa.is_nan() && a.iter().all(|&q| q == 0));
                } else if amax < MIN_MAX {
                    assert!(sa == 0.0 && a.iter().all(|&q| q == 0));
                } else {
                    assert!(a.iter().any(|&q| q.unsigned_abs() == 32767));
                }
            }
        }
    }
}
