//! Attention heads of 8 to 64 dimensions with the queries in the vector lanes (AVX-512: 16
//! queries at a time; AVX2: 8), each key's scores for the group one vector (`Σ_d q[·, d] ·
//! k[j, d]`, k broadcast), so no product has only 8 terms per element (the scores' kernel
//! spent more on its tile than on its sums) and no output is 8 columns of a 16-wide register
//! (v's product wasted half).
//!
//! The bits are those of the three calls ([`super::sgemm`], the softmax, [`super::sgemm`]),
//! operation for operation, only transposed: each score the fused multiply-add chain over d
//! from zero; then `· scale (+ bias)`; the largest score (any order gives it); the exponentials
//! summed in [`LANES`] interleaved partial sums (key j into sum j mod 16) combined pairwise;
//! each weight `e · (1 / sum)`; each output the chain over the keys of one k block of [`KC`]
//! from zero, blocks added in order.

use super::Isa;
use mofusion_core::compute::AttentionHead;
use mofusion_core::nn::Activation;

/// Queries per group of the widest vectors (AVX-512's).
pub const L: usize = 16;

/// Floats of scratch [`attention_head`] needs: one group's scores, a vector per key.
pub fn scratch(keys: usize) -> usize {
    keys * L
}

/// `out ← softmax(q·kᵀ) · v` for one head of 8, 16, 32 or 64 dimensions (not causal), a
/// vector of queries at a time, on AVX-512 or AVX2; false (nothing written) for other heads
/// and instruction sets (their blocked path gives the same bits) or when `scratch` is short.
pub fn attention_head(isa: Isa, h: &AttentionHead, scratch: &mut [f32], out: &mut [f32]) -> bool {
    let Activation::Softmax { keys, scale, key_bias, causal: false } = h.softmax else { return false };
    if !matches!(isa, Isa::Avx512 | Isa::Avx2) || !matches!(h.dh, 8 | 16 | 32 | 64) {
        return false;
    }
    if keys != h.keys || keys == 0 || h.queries == 0 || h.q.cs != 1 || h.k.cs != 1 || h.v.cs != 1 {
        return false;
    }
    if scratch.len() < self::scratch(keys) || out.len() < h.queries * h.dh || key_bias.is_some_and(|b| b.len() < keys) {
        return false;
    }
    // every row of q, k and v read lies in its data (one check each, not one per element)
    let fits = |m: &mofusion_core::MatRef, rows: usize| m.offset + (rows - 1) * m.rs + h.dh <= m.data.len();
    if !(fits(&h.q, h.queries) && fits(&h.k, keys) && fits(&h.v, keys)) {
        return false;
    }
    #[cfg(target_arch = "x86_64")]
    {
        // SAFETY: an `Isa` is only detected (or forced) on CPUs that have it; the views, the
        // scratch, the bias and out were bounds-checked above
        unsafe {
            match (isa == Isa::Avx512, h.dh) {
                (true, 8) => x86::head_avx512::<8>(h, scale, key_bias, scratch, out),
                (true, 16) => x86::head_avx512::<16>(h, scale, key_bias, scratch, out),
                (true, 32) => x86::head_avx512::<32>(h, scale, key_bias, scratch, out),
                (true, _) => x86::head_avx512::<64>(h, scale, key_bias, scratch, out),
                (false, 8) => x86::head_avx2::<8>(h, scale, key_bias, scratch, out),
                (false, 16) => x86::head_avx2::<16>(h, scale, key_bias, scratch, out),
                (false, 32) => x86::head_avx2::<32>(h, scale, key_bias, scratch, out),
                (false, _) => x86::head_avx2::<64>(h, scale, key_bias, scratch, out),
            }
        }
        true
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let _ = (scale, out);
        false
    }
}

#[cfg(target_arch = "x86_64")]
pub mod x86 {
    use super::super::vector::F32s;
    use crate::engine::gemm::KC;
    use core::arch::x86_64::*;
    use mofusion_core::compute::AttentionHead;
    use mofusion_core::nn::attention::LANES;
    use mofusion_core::ops::fastmath::{EXP_HI, EXP_LO, EXP_PAIRS, LN2_HI, LN2_LO, ROUND};

    /// [`mofusion_core::ops::fastmath::exp`], 16 lanes, operation for operation (no fused
    /// multiply-adds: its separate roundings).
    #[target_feature(enable = "avx512f")]
    #[inline]
    pub unsafe fn exp(x: __m512) -> __m512 {
        let (lo, hi) = (_mm512_set1_ps(EXP_LO), _mm512_set1_ps(EXP_HI));
        let round = _mm512_set1_ps(ROUND);
        // clamp: `max_ps` returns its second operand when either is NaN, so NaN stays NaN
        let xc = _mm512_min_ps(hi, _mm512_max_ps(lo, x));
        let shifted = _mm512_add_ps(_mm512_mul_ps(xc, _mm512_set1_ps(core::f32::consts::LOG2_E)), round);
        let n = _mm512_sub_ps(shifted, round);
        let ni = _mm512_sub_epi32(_mm512_castps_si512(shifted), _mm512_castps_si512(round));
        let r = _mm512_sub_ps(
            _mm512_sub_ps(xc, _mm512_mul_ps(n, _mm512_set1_ps(LN2_HI))),
            _mm512_mul_ps(n, _mm512_set1_ps(LN2_LO)),
        );
        let pair = |[c1, c0]: [f32; 2]| _mm512_add_ps(_mm512_mul_ps(_mm512_set1_ps(c1), r), _mm512_set1_ps(c0));
        let r2 = _mm512_mul_ps(r, r);
        let t = _mm512_add_ps(
            _mm512_add_ps(pair(EXP_PAIRS[0]), _mm512_mul_ps(r2, pair(EXP_PAIRS[1]))),
            _mm512_mul_ps(_mm512_mul_ps(r2, r2), pair(EXP_PAIRS[2])),
        );
        let p = _mm512_add_ps(_mm512_add_ps(_mm512_mul_ps(t, r2), r), _mm512_set1_ps(1.0));
        let two_n = _mm512_castsi512_ps(_mm512_slli_epi32::<23>(_mm512_add_epi32(ni, _mm512_set1_epi32(127))));
        let v = _mm512_mul_ps(p, two_n);
        let v = _mm512_mask_mov_ps(v, _mm512_cmp_ps_mask::<_CMP_LT_OQ>(x, lo), _mm512_setzero_ps());
        _mm512_mask_mov_ps(v, _mm512_cmp_ps_mask::<_CMP_GT_OQ>(x, hi), _mm512_set1_ps(f32::INFINITY))
    }

    /// [`exp`] in 8 lanes with AVX2 for what the softmax passes it, `x = s − max` (≤ 0, or
    /// NaN: the largest score is at least every other, and a NaN stays NaN): the same
    /// operations without the upper clamp and its +∞, which cannot apply, and the lower one's
    /// zero as a mask (`x < lo` gives +0, NaN passes). Seven instructions fewer, in a pass
    /// whose keys' chains (some 60 cycles each) fill the reorder buffer.
    #[target_feature(enable = "avx2,fma")]
    #[inline]
    pub unsafe fn exp256_nonpositive(x: __m256) -> __m256 {
        let lo = _mm256_set1_ps(EXP_LO);
        let round = _mm256_set1_ps(ROUND);
        // `max_ps` returns its second operand when either is NaN, so NaN stays NaN
        let xc = _mm256_max_ps(lo, x);
        let shifted = _mm256_add_ps(_mm256_mul_ps(xc, _mm256_set1_ps(core::f32::consts::LOG2_E)), round);
        let n = _mm256_sub_ps(shifted, round);
        let ni = _mm256_sub_epi32(_mm256_castps_si256(shifted), _mm256_castps_si256(round));
        let r = _mm256_sub_ps(
            _mm256_sub_ps(xc, _mm256_mul_ps(n, _mm256_set1_ps(LN2_HI))),
            _mm256_mul_ps(n, _mm256_set1_ps(LN2_LO)),
        );
        let pair = |[c1, c0]: [f32; 2]| _mm256_add_ps(_mm256_mul_ps(_mm256_set1_ps(c1), r), _mm256_set1_ps(c0));
        let r2 = _mm256_mul_ps(r, r);
        let t = _mm256_add_ps(
            _mm256_add_ps(pair(EXP_PAIRS[0]), _mm256_mul_ps(r2, pair(EXP_PAIRS[1]))),
            _mm256_mul_ps(_mm256_mul_ps(r2, r2), pair(EXP_PAIRS[2])),
        );
        let p = _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(t, r2), r), _mm256_set1_ps(1.0));
        let two_n = _mm256_castsi256_ps(_mm256_slli_epi32::<23>(_mm256_add_epi32(ni, _mm256_set1_epi32(127))));
        _mm256_and_ps(_mm256_mul_ps(p, two_n), _mm256_cmp_ps::<_CMP_NLT_UQ>(x, lo))
    }

    /// The softmax's exponential for a vector type: [`exp`] in AVX-512's lanes,
    /// [`exp256_nonpositive`] in AVX2's.
    trait Exp: F32s {
        unsafe fn exp(self) -> Self;
    }
    impl Exp for __m512 {
        #[inline(always)]
        unsafe fn exp(self) -> Self {
            exp(self)
        }
    }
    impl Exp for __m256 {
        #[inline(always)]
        unsafe fn exp(self) -> Self {
            exp256_nonpositive(self)
        }
    }

    /// The group's scores into `st` (key j's L at `st[L j..]`), scaled and biased; returns
    /// their largest per query. Each score is the chain over d from zero: one key at a time
    /// with q in registers for heads of at most `QREGS` dimensions, `KEYS` keys at a time from
    /// `t` for wider (that many multiply-add chains in flight, each q vector loaded once).
    #[inline(always)]
    unsafe fn scores<V: F32s, const L: usize, const DH: usize, const QREGS: usize, const KEYS: usize>(
        h: &AttentionHead,
        t: &[[f32; L]; DH],
        scale: f32,
        bias: Option<&[f32]>,
        st: *mut f32,
    ) -> V {
        let (keys, kp) = (h.keys, h.k.data.as_ptr().add(h.k.offset));
        let mut top = V::splat(f32::NEG_INFINITY);
        let sc = V::splat(scale);
        let mut finish = |j: usize, acc: V| {
            let mut acc = acc.mul(sc);
            if let Some(b) = bias {
                acc = acc.add(V::splat(*b.get_unchecked(j)));
            }
            // f32::max: a NaN score is passed over (max_ps returns its second operand)
            top = acc.max(top);
            acc.store(st.add(j * L));
        };
        if DH <= QREGS {
            let mut qt = [V::zero(); DH];
            for d in 0..DH {
                qt[d] = V::load(t[d].as_ptr());
            }
            for j in 0..keys {
                let kj = kp.add(j * h.k.rs);
                let mut acc = V::zero();
                for (d, &q) in qt.iter().enumerate() {
                    acc = q.fma(V::splat(*kj.add(d)), acc);
                }
                finish(j, acc);
            }
        } else {
            for j0 in (0..keys).step_by(KEYS) {
                // a short last group repeats the last key (its chain computed, not kept)
                let kj: [*const f32; KEYS] = core::array::from_fn(|u| kp.add((j0 + u).min(keys - 1) * h.k.rs));
                let mut acc = [V::zero(); KEYS];
                for (d, td) in t.iter().enumerate() {
                    let q = V::load(td.as_ptr());
                    for (a, k) in acc.iter_mut().zip(&kj) {
                        *a = q.fma(V::splat(*k.add(d)), *a);
                    }
                }
                for (u, &a) in acc.iter().enumerate().take(keys - j0) {
                    finish(j0 + u, a);
                }
            }
        }
        top
    }

    /// The exponentials of the group's scores in place, key j summed into partial sum j mod
    /// LANES (each sum's keys in order, one sum at a time), combined pairwise; returns 1 / sum.
    #[inline(always)]
    unsafe fn exponentials<V: Exp, const L: usize>(keys: usize, top: V, st: *mut f32) -> V {
        let mut sums = [V::zero(); LANES];
        for (jj, sum) in sums.iter_mut().enumerate().take(keys) {
            let mut acc = V::zero();
            for j in (jj..keys).step_by(LANES) {
                let at = st.add(j * L);
                let e = V::load(at).sub(top).exp();
                e.store(at);
                acc = acc.add(e);
            }
            *sum = acc;
        }
        let mut width = LANES / 2;
        while width > 0 {
            for p in 0..width {
                sums[p] = sums[p].add(sums[p + width]);
            }
            width /= 2;
        }
        V::splat(1.0).div(sums[0])
    }

    /// The weights (e · inv) times v into `t` (the group's transposed queries' room), k block
    /// by k block, `DIMS` dimensions per pass over the keys (their sums held in registers).
    #[inline(always)]
    unsafe fn weighted_values<V: F32s, const L: usize, const DH: usize, const DIMS: usize>(
        h: &AttentionHead,
        inv: V,
        st: *const f32,
        t: &mut [[f32; L]; DH],
    ) {
        let (keys, vp) = (h.keys, h.v.data.as_ptr().add(h.v.offset));
        for d0 in (0..DH).step_by(DIMS) {
            let w = DIMS.min(DH - d0);
            let mut o = [V::zero(); DIMS];
            for (kb, j0) in (0..keys).step_by(KC).enumerate() {
                let mut acc = [V::zero(); DIMS];
                for j in j0..keys.min(j0 + KC) {
                    let p = V::load(st.add(j * L)).mul(inv);
                    let vj = vp.add(j * h.v.rs + d0);
                    for (d, a) in acc.iter_mut().enumerate().take(w) {
                        *a = p.fma(V::splat(*vj.add(d)), *a);
                    }
                }
                for d in 0..w {
                    o[d] = if kb == 0 { acc[d] } else { o[d].add(acc[d]) };
                }
            }
            for d in 0..w {
                o[d].store(t[d0 + d].as_mut_ptr());
            }
        }
    }

    /// Every group of L queries (one vector `V`) of a head of `DH` dimensions.
    ///
    /// # Safety
    /// Called only from an entry that enables `V`'s instruction set; q, k and v hold every row
    /// of `dh = DH` read, `scratch` at least L floats per key, `bias` (when given) a value per
    /// key, `out` `queries × DH`.
    #[inline(always)]
    unsafe fn head<
        V: Exp,
        const L: usize,
        const DH: usize,
        const QREGS: usize,
        const KEYS: usize,
        const DIMS: usize,
    >(
        h: &AttentionHead,
        scale: f32,
        bias: Option<&[f32]>,
        scratch: &mut [f32],
        out: &mut [f32],
    ) {
        debug_assert_eq!(V::LANES, L);
        let st = scratch.as_mut_ptr();
        for q0 in (0..h.queries).step_by(L) {
            let n = L.min(h.queries - q0);
            // the group's queries, transposed (lanes past the last query zero: computed, not kept)
            let mut t = [[0.0f32; L]; DH];
            for l in 0..n {
                let row = &h.q.data[h.q.offset + (q0 + l) * h.q.rs..][..DH];
                for (td, &x) in t.iter_mut().zip(row) {
                    td[l] = x;
                }
            }
            let top = scores::<V, L, DH, QREGS, KEYS>(h, &t, scale, bias, st);
            let inv = exponentials::<V, L>(h.keys, top, st);
            weighted_values::<V, L, DH, DIMS>(h, inv, st, &mut t);
            for l in 0..n {
                let row = &mut out[(q0 + l) * DH..][..DH];
                for (x, td) in row.iter_mut().zip(&t) {
                    *x = td[l];
                }
            }
        }
    }

    /// 16 queries a group (32 zmm: q in registers up to 16 dimensions, 4 keys at a time, v's
    /// product 16 dimensions a pass).
    ///
    /// # Safety
    /// The CPU has AVX-512F; the rest as [`head`].
    #[target_feature(enable = "avx512f")]
    pub unsafe fn head_avx512<const DH: usize>(
        h: &AttentionHead,
        scale: f32,
        bias: Option<&[f32]>,
        scratch: &mut [f32],
        out: &mut [f32],
    ) {
        head::<__m512, 16, DH, 16, 4, 16>(h, scale, bias, scratch, out)
    }

    /// 8 queries a group (16 ymm: q in registers up to 8 dimensions, 8 keys at a time, v's
    /// product 8 dimensions a pass).
    ///
    /// # Safety
    /// The CPU has AVX2 and FMA; the rest as [`head`].
    #[target_feature(enable = "avx2,fma")]
    pub unsafe fn head_avx2<const DH: usize>(
        h: &AttentionHead,
        scale: f32,
        bias: Option<&[f32]>,
        scratch: &mut [f32],
        out: &mut [f32],
    ) {
        head::<__m256, 8, DH, 8, 8, 8>(h, scale, bias, scratch, out)
    }
}

#[cfg(all(test, target_arch = "x86_64"))]
mod tests {
    use core::arch::x86_64::*;
    use mofusion_core::ops::fastmath;

    /// Inputs over exp's whole range, its clamps and the special values, `lanes`-padded.
    fn inputs(lanes: usize) -> Vec<f32> {
        let mut xs: Vec<f32> = (0..200_000).map(|i| -100.0 + i as f32 * 0.001_03).collect();
        xs.extend([0.0, -0.0, f32::NEG_INFINITY, f32::INFINITY, f32::NAN, -87.336_54, 88.376_26, 1e-30, -1e-30]);
        xs.resize(xs.len().div_ceil(lanes) * lanes, 0.5);
        xs
    }

    fn check(xs: &[f32], got: &[f32]) {
        for (&x, &g) in xs.iter().zip(got) {
            let want = fastmath::exp(x);
            assert!(g.to_bits() == want.to_bits() || (g.is_nan() && want.is_nan()), "exp({x}): {g} against {want}");
        }
    }

    #[test]
    fn the_vector_exponential_has_the_core_s_bits() {
        if !std::arch::is_x86_feature_detected!("avx512f") {
            return;
        }
        let xs = inputs(16);
        let mut got = vec![0.0f32; xs.len()];
        for (x, g) in xs.chunks_exact(16).zip(got.chunks_exact_mut(16)) {
            // SAFETY: the CPU has AVX-512F (checked above); 16 floats each side
            unsafe { _mm512_storeu_ps(g.as_mut_ptr(), super::x86::exp(_mm512_loadu_ps(x.as_ptr()))) };
        }
        check(&xs, &got);
    }

    #[test]
    fn the_avx2_exponential_has_the_core_s_bits_where_the_softmax_calls_it() {
        if !(std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")) {
            return;
        }
        // x = s − max: zero or below (to −∞, past the lower clamp), or NaN
        let mut xs: Vec<f32> = inputs(8).into_iter().filter(|x| x.is_nan() || *x <= 0.0).collect();
        xs.resize(xs.len().div_ceil(8) * 8, -0.0);
        let mut got = vec![0.0f32; xs.len()];
        for (x, g) in xs.chunks_exact(8).zip(got.chunks_exact_mut(8)) {
            // SAFETY: the CPU has AVX2 and FMA (checked above); 8 floats each side
            unsafe { _mm256_storeu_ps(g.as_mut_ptr(), super::x86::exp256_nonpositive(_mm256_loadu_ps(x.as_ptr()))) };
        }
        check(&xs, &got);
    }
}
