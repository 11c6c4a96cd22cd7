//! AVX-512 (12 × 32 or the short 8 × 32: `vpdpwssd` with VNNI, else `vpmaddwd` + `vpaddd`)
//! and AVX2 (6 × 16 or the short 5 × 16, `vpmaddwd` + `vpaddd`): the f32 kernels' tiles.

use super::super::kernels::x86::{AVX2_MR, AVX2_MR_SHORT, AVX2_NR, AVX512_MR, AVX512_MR_SHORT, AVX512_NR};
use super::super::vector::{Dot, F32s, I32s, Madd, Vnni};
use super::{write_out, Tile};
use core::arch::x86_64::*;
use core::mem::MaybeUninit;

/// The kernel body for vectors `V` of i32 sums, adding products by `D`, an `MR × NR` tile of `H`
/// vectors a row (`H · V::LANES = NR`).
///
/// # Safety
/// See [`super::KernelQ`]; called only from an entry that enables `V`'s and `D`'s instruction set.
#[inline(always)]
unsafe fn tile<V: I32s, D: Dot<V>, const MR: usize, const NR: usize, const H: usize>(
    a: *const i16,
    ars: usize,
    b: *const i8,
    kc2: usize,
    t: &Tile,
    sa: *const f32,
) {
    debug_assert_eq!(H * V::LANES, NR);
    let lanes = V::LANES;
    let mut acc: [[V; H]; MR] = [[V::zero(); H]; MR];
    for p in 0..kc2 {
        let bp = b.add(2 * p * NR);
        let mut bv: [V; H] = [V::zero(); H];
        for (h, v) in bv.iter_mut().enumerate() {
            *v = V::load_pairs(bp.add(2 * h * lanes));
        }
        let ap = (a as *const i32).add(p);
        for (r, acc_r) in acc.iter_mut().enumerate() {
            let x = V::splat(ap.add(r * ars).read_unaligned());
            for h in 0..H {
                acc_r[h] = D::dot(acc_r[h], x, bv[h]);
            }
        }
    }
    if t.cols == NR && t.cs == 1 && t.bias.is_null() {
        for (r, acc_r) in acc.iter().enumerate().take(t.rows) {
            let s = V::F::splat(*sa.add(r));
            for (h, &sum) in acc_r.iter().enumerate() {
                let v = sum.to_f32().mul(V::F::load(t.scale.add(h * lanes))).mul(s);
                let d = t.c.add(r * t.rs + h * lanes);
                (if t.add { V::F::load(d).add(v) } else { v }).store(d);
            }
        }
    } else if t.cols == NR && t.cs == 1 {
        for (r, acc_r) in acc.iter().enumerate().take(t.rows) {
            let s = V::F::splat(*sa.add(r));
            for (h, &sum) in acc_r.iter().enumerate() {
                let v = sum.to_f32().mul(V::F::load(t.scale.add(h * lanes))).mul(s);
                let d = t.c.add(r * t.rs + h * lanes);
                let v = if t.add { V::F::load(d).add(v) } else { v };
                v.add(V::F::load(t.bias.add(h * lanes))).store(d);
            }
        }
    } else {
        let mut spill = [[0i32; NR]; MR];
        for (row, acc_r) in spill.iter_mut().zip(&acc) {
            for (h, &sum) in acc_r.iter().enumerate() {
                sum.store(row.as_mut_ptr().add(h * lanes));
            }
        }
        write_out(&spill, t, sa);
    }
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
    super::zeros_from(&mut q[..n.div_ceil(2) * 2], n);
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
    let amax = lanes.iter().fold(0.0f32, |a, &v| a.max(v));
    _mm256_storeu_ps(lanes.as_mut_ptr(), z);
    let probe = lanes.iter().fold(0.0f32, |a, &v| a + v);
    let (inv, s) = super::scan_rest(amax, probe, &x[body..]);
    let q = &mut q[..n.div_ceil(2) * 2];
    let out = q.as_mut_ptr() as *mut i16;
    if inv == 0.0 {
        super::zeros_from(q, 0);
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
    super::zeros_from(q, n);
    s
}

/// # Safety
/// See [`super::KernelQ`]; the CPU has AVX-512 F, BW and VNNI.
#[target_feature(enable = "avx512f,avx512bw,avx512vnni")]
pub unsafe fn avx512_vnni(a: *const i16, ars: usize, b: *const i8, kc2: usize, t: &Tile, sa: *const f32) {
    tile::<__m512i, Vnni, AVX512_MR, AVX512_NR, { AVX512_NR / 16 }>(a, ars, b, kc2, t, sa)
}

/// # Safety
/// See [`super::KernelQ`]; the CPU has AVX-512 F, BW and VNNI.
#[target_feature(enable = "avx512f,avx512bw,avx512vnni")]
pub unsafe fn avx512_vnni_short(a: *const i16, ars: usize, b: *const i8, kc2: usize, t: &Tile, sa: *const f32) {
    tile::<__m512i, Vnni, AVX512_MR_SHORT, AVX512_NR, { AVX512_NR / 16 }>(a, ars, b, kc2, t, sa)
}

/// # Safety
/// See [`super::KernelQ`]; the CPU has AVX-512 F and BW.
#[target_feature(enable = "avx512f,avx512bw")]
pub unsafe fn avx512(a: *const i16, ars: usize, b: *const i8, kc2: usize, t: &Tile, sa: *const f32) {
    tile::<__m512i, Madd, AVX512_MR, AVX512_NR, { AVX512_NR / 16 }>(a, ars, b, kc2, t, sa)
}

/// # Safety
/// See [`super::KernelQ`]; the CPU has AVX-512 F and BW.
#[target_feature(enable = "avx512f,avx512bw")]
pub unsafe fn avx512_short(a: *const i16, ars: usize, b: *const i8, kc2: usize, t: &Tile, sa: *const f32) {
    tile::<__m512i, Madd, AVX512_MR_SHORT, AVX512_NR, { AVX512_NR / 16 }>(a, ars, b, kc2, t, sa)
}

/// # Safety
/// See [`super::KernelQ`]; the CPU has AVX2, FMA and F16C.
#[target_feature(enable = "avx2,fma,f16c")]
pub unsafe fn avx2(a: *const i16, ars: usize, b: *const i8, kc2: usize, t: &Tile, sa: *const f32) {
    tile::<__m256i, Madd, AVX2_MR, AVX2_NR, { AVX2_NR / 8 }>(a, ars, b, kc2, t, sa)
}

/// # Safety
/// See [`super::KernelQ`]; the CPU has AVX2, FMA and F16C.
#[target_feature(enable = "avx2,fma,f16c")]
pub unsafe fn avx2_short(a: *const i16, ars: usize, b: *const i8, kc2: usize, t: &Tile, sa: *const f32) {
    tile::<__m256i, Madd, AVX2_MR_SHORT, AVX2_NR, { AVX2_NR / 8 }>(a, ars, b, kc2, t, sa)
}
