//! The x86 vectors the kernels are written in: one trait over AVX-512's 16 lanes and AVX2's 8,
//! so that a kernel is one generic body, stamped per instruction set by a small entry function
//! that enables the set (`#[target_feature]`) and calls the body with its vector type.
//!
//! Every method is `#[inline(always)]` and only ever called from such a body, itself
//! `#[inline(always)]`: both are inlined into the entry, where the intrinsics (functions that
//! need the set) inline too, so the machine code is that of the intrinsics written out.

use core::arch::x86_64::*;
use half::f16;

/// Vectors of f32.
///
/// # Safety
/// Every method needs the vector's instruction set; pointers are read or written unaligned,
/// `LANES` floats.
pub trait F32s: Copy {
    const LANES: usize;
    unsafe fn zero() -> Self;
    unsafe fn splat(x: f32) -> Self;
    unsafe fn load(p: *const f32) -> Self;
    unsafe fn store(self, p: *mut f32);
    /// `self · b + c`, one rounding.
    unsafe fn fma(self, b: Self, c: Self) -> Self;
    unsafe fn mul(self, b: Self) -> Self;
    unsafe fn add(self, b: Self) -> Self;
    unsafe fn sub(self, b: Self) -> Self;
    /// Lane by lane the larger; `b`'s lane where either is NaN (`max_ps`).
    unsafe fn max(self, b: Self) -> Self;
    unsafe fn div(self, b: Self) -> Self;
}

/// Vectors of i32 (an int8 product's sums), with the f32 vector of the same lanes.
///
/// # Safety
/// As [`F32s`].
pub trait I32s: Copy {
    type F: F32s;
    const LANES: usize;
    unsafe fn zero() -> Self;
    unsafe fn splat(x: i32) -> Self;
    /// `2 · LANES` int8 from `p` (a panel's pairs), sign-extended to the lanes' i16 pairs.
    unsafe fn load_pairs(p: *const i8) -> Self;
    unsafe fn store(self, p: *mut i32);
    unsafe fn to_f32(self) -> Self::F;
}

/// How an int8 kernel adds products of pairs of i16 into its i32 sums.
pub trait Dot<V> {
    /// `acc + a₀b₀ + a₁b₁` per i32 lane, from the lanes' two i16 each.
    unsafe fn dot(acc: V, a: V, b: V) -> V;
}

/// A panel's element loaded as f32 lanes of `V`: f32 as is, f16 converted.
pub trait Load<V>: Copy {
    unsafe fn load(p: *const Self) -> V;
}

impl F32s for __m512 {
    const LANES: usize = 16;
    #[inline(always)]
    unsafe fn zero() -> Self {
        _mm512_setzero_ps()
    }
    #[inline(always)]
    unsafe fn splat(x: f32) -> Self {
        _mm512_set1_ps(x)
    }
    #[inline(always)]
    unsafe fn load(p: *const f32) -> Self {
        _mm512_loadu_ps(p)
    }
    #[inline(always)]
    unsafe fn store(self, p: *mut f32) {
        _mm512_storeu_ps(p, self)
    }
    #[inline(always)]
    unsafe fn fma(self, b: Self, c: Self) -> Self {
        _mm512_fmadd_ps(self, b, c)
    }
    #[inline(always)]
    unsafe fn mul(self, b: Self) -> Self {
        _mm512_mul_ps(self, b)
    }
    #[inline(always)]
    unsafe fn add(self, b: Self) -> Self {
        _mm512_add_ps(self, b)
    }
    #[inline(always)]
    unsafe fn sub(self, b: Self) -> Self {
        _mm512_sub_ps(self, b)
    }
    #[inline(always)]
    unsafe fn max(self, b: Self) -> Self {
        _mm512_max_ps(self, b)
    }
    #[inline(always)]
    unsafe fn div(self, b: Self) -> Self {
        _mm512_div_ps(self, b)
    }
}

impl F32s for __m256 {
    const LANES: usize = 8;
    #[inline(always)]
    unsafe fn zero() -> Self {
        _mm256_setzero_ps()
    }
    #[inline(always)]
    unsafe fn splat(x: f32) -> Self {
        _mm256_set1_ps(x)
    }
    #[inline(always)]
    unsafe fn load(p: *const f32) -> Self {
        _mm256_loadu_ps(p)
    }
    #[inline(always)]
    unsafe fn store(self, p: *mut f32) {
        _mm256_storeu_ps(p, self)
    }
    #[inline(always)]
    unsafe fn fma(self, b: Self, c: Self) -> Self {
        _mm256_fmadd_ps(self, b, c)
    }
    #[inline(always)]
    unsafe fn mul(self, b: Self) -> Self {
        _mm256_mul_ps(self, b)
    }
    #[inline(always)]
    unsafe fn add(self, b: Self) -> Self {
        _mm256_add_ps(self, b)
    }
    #[inline(always)]
    unsafe fn sub(self, b: Self) -> Self {
        _mm256_sub_ps(self, b)
    }
    #[inline(always)]
    unsafe fn max(self, b: Self) -> Self {
        _mm256_max_ps(self, b)
    }
    #[inline(always)]
    unsafe fn div(self, b: Self) -> Self {
        _mm256_div_ps(self, b)
    }
}

impl I32s for __m512i {
    type F = __m512;
    const LANES: usize = 16;
    #[inline(always)]
    unsafe fn zero() -> Self {
        _mm512_setzero_si512()
    }
    #[inline(always)]
    unsafe fn splat(x: i32) -> Self {
        _mm512_set1_epi32(x)
    }
    #[inline(always)]
    unsafe fn load_pairs(p: *const i8) -> Self {
        _mm512_cvtepi8_epi16(_mm256_loadu_si256(p as *const __m256i))
    }
    #[inline(always)]
    unsafe fn store(self, p: *mut i32) {
        _mm512_storeu_si512(p as *mut _, self)
    }
    #[inline(always)]
    unsafe fn to_f32(self) -> __m512 {
        _mm512_cvtepi32_ps(self)
    }
}

impl I32s for __m256i {
    type F = __m256;
    const LANES: usize = 8;
    #[inline(always)]
    unsafe fn zero() -> Self {
        _mm256_setzero_si256()
    }
    #[inline(always)]
    unsafe fn splat(x: i32) -> Self {
        _mm256_set1_epi32(x)
    }
    #[inline(always)]
    unsafe fn load_pairs(p: *const i8) -> Self {
        _mm256_cvtepi8_epi16(_mm_loadu_si128(p as *const __m128i))
    }
    #[inline(always)]
    unsafe fn store(self, p: *mut i32) {
        _mm256_storeu_si256(p as *mut __m256i, self)
    }
    #[inline(always)]
    unsafe fn to_f32(self) -> __m256 {
        _mm256_cvtepi32_ps(self)
    }
}

/// `vpmaddwd` + `vpaddd`: every AVX2 and AVX-512 CPU.
pub struct Madd;
/// `vpdpwssd` (AVX-512 VNNI): the same sums in one instruction.
pub struct Vnni;

impl Dot<__m512i> for Madd {
    #[inline(always)]
    unsafe fn dot(acc: __m512i, a: __m512i, b: __m512i) -> __m512i {
        _mm512_add_epi32(acc, _mm512_madd_epi16(a, b))
    }
}

impl Dot<__m512i> for Vnni {
    #[inline(always)]
    unsafe fn dot(acc: __m512i, a: __m512i, b: __m512i) -> __m512i {
        vpdpwssd(acc, a, b)
    }
}

/// `vpdpwssd` written out: LLVM otherwise lowers `_mm512_dpwssd_epi32` to `vpmaddwd` +
/// `vpaddd` (two instructions for one). Its own function with the features, as `asm!`'s `zmm`
/// registers need them where it is written; it inlines into the kernels, which have them.
#[target_feature(enable = "avx512f,avx512bw,avx512vnni")]
#[inline]
unsafe fn vpdpwssd(mut acc: __m512i, a: __m512i, b: __m512i) -> __m512i {
    core::arch::asm!(
        "vpdpwssd {acc}, {a}, {b}",
        acc = inout(zmm_reg) acc,
        a = in(zmm_reg) a,
        b = in(zmm_reg) b,
        options(pure, nomem, nostack, preserves_flags)
    );
    acc
}

impl Dot<__m256i> for Madd {
    #[inline(always)]
    unsafe fn dot(acc: __m256i, a: __m256i, b: __m256i) -> __m256i {
        _mm256_add_epi32(acc, _mm256_madd_epi16(a, b))
    }
}

impl Load<__m512> for f32 {
    #[inline(always)]
    unsafe fn load(p: *const f32) -> __m512 {
        _mm512_loadu_ps(p)
    }
}

impl Load<__m512> for f16 {
    #[inline(always)]
    unsafe fn load(p: *const f16) -> __m512 {
        _mm512_cvtph_ps(_mm256_loadu_si256(p as *const __m256i))
    }
}

impl Load<__m256> for f32 {
    #[inline(always)]
    unsafe fn load(p: *const f32) -> __m256 {
        _mm256_loadu_ps(p)
    }
}

impl Load<__m256> for f16 {
    #[inline(always)]
    unsafe fn load(p: *const f16) -> __m256 {
        _mm256_cvtph_ps(_mm_loadu_si128(p as *const __m128i))
    }
}
