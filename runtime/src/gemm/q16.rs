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
//! Layouts: a strip of A is `[kc/2][MR][2]` i16 (row r's pair p at `2·(p·MR + r)`), a panel of
//! B `[kc/2][NR][2]` (column j's pair p at `2·(p·NR + j)`); an odd k block is padded with a zero
//! row.

use super::kernels::Tile;
use core::mem::MaybeUninit;
use mofusion_core::MatRef;

/// The largest quantised magnitude.
pub const QMAX: f32 = 32767.0;

/// A q16 kernel: `(strip, panel, pairs, tile, row scales)`. Safety: `strip` addresses
/// `MR · 2 · pairs` i16, the panel `NR · 2 · pairs`, the tile `rows × cols` writable floats
/// of C, `cols` column scales in `tile.scale` (never null) and `MR` row scales.
pub type KernelQ = unsafe fn(*const i16, *const i16, usize, &Tile, *const f32);

/// Rows `rows` (at most `mr`) of A's columns `k0..k0 + kc`, quantised: the strip into `q`
/// (`[kc.div_ceil(2)][mr][2]`, zero past the last row and column) and each row's scale into
/// `scale[..mr]` (0 for rows past the end and rows of zeros).
pub fn quantise_strip(
    a: &MatRef,
    q: &mut [MaybeUninit<i16>],
    scale: &mut [f32],
    rows: core::ops::Range<usize>,
    k0: usize,
    kc: usize,
    mr: usize,
) {
    let kc2 = kc.div_ceil(2);
    for r in 0..mr {
        let i = rows.start + r;
        let at = |p: usize| a.data[a.offset + i * a.rs + (k0 + p) * a.cs];
        let amax = if i < rows.end { (0..kc).fold(0.0f32, |m, p| m.max(at(p).abs())) } else { 0.0 };
        // a row of zeros (or past the end) quantises to zeros with scale 0
        let (inv, s) = if amax > 0.0 { (QMAX / amax, amax / QMAX) } else { (0.0, 0.0) };
        scale[r] = s;
        for p in 0..2 * kc2 {
            let v = if i < rows.end && p < kc { (at(p) * inv).round_ties_even().clamp(-QMAX, QMAX) as i16 } else { 0 };
            q[2 * ((p / 2) * mr + r) + p % 2] = MaybeUninit::new(v);
        }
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
            *d = if t.add { *d + v } else { v };
        }
    }
}

/// The portable kernel (the portable f32 kernel's 4 × 16 tile): integer loops.
///
/// # Safety
/// See [`KernelQ`].
pub unsafe fn portable(a: *const i16, b: *const i16, kc2: usize, t: &Tile, sa: *const f32) {
    const MR: usize = super::kernels::PORTABLE_MR;
    const NR: usize = super::kernels::PORTABLE_NR;
    let mut acc = [[0i32; NR]; MR];
    for p in 0..kc2 {
        let (ap, bp) = (a.add(2 * p * MR), b.add(2 * p * NR));
        for (r, acc_r) in acc.iter_mut().enumerate() {
            let (x0, x1) = (*ap.add(2 * r) as i32, *ap.add(2 * r + 1) as i32);
            for (j, v) in acc_r.iter_mut().enumerate() {
                *v += x0 * *bp.add(2 * j) as i32 + x1 * *bp.add(2 * j + 1) as i32;
            }
        }
    }
    write_out(&acc, t, sa);
}

#[cfg(target_arch = "x86_64")]
pub mod x86 {
    //! AVX-512 (12 × 32: `vpdpwssd` with VNNI, else `vpmaddwd` + `vpaddd`) and AVX2 (6 × 16,
    //! `vpmaddwd` + `vpaddd`): the f32 kernels' tiles.

    use super::super::kernels::x86::{AVX2_MR, AVX2_NR, AVX512_MR, AVX512_NR};
    use super::{write_out, Tile};
    use core::arch::x86_64::*;

    macro_rules! kernel {
        ($name:ident, $feat:literal, $ivec:ty, $lanes:expr, $mr:expr, $nr:expr, $zero:ident, $load:ident,
         $set1:ident, $dot:expr, $cvt:ident, $mul:ident, $add:ident, $loadps:ident, $storeps:ident, $storei:ident,
         $set1ps:ident) => {
            /// # Safety
            /// See [`super::KernelQ`]; the CPU has the named features.
            #[target_feature(enable = $feat)]
            pub unsafe fn $name(a: *const i16, b: *const i16, kc2: usize, t: &Tile, sa: *const f32) {
                const MR: usize = $mr;
                const NR: usize = $nr;
                const H: usize = NR / $lanes;
                let mut acc: [[$ivec; H]; MR] = [[$zero(); H]; MR];
                for p in 0..kc2 {
                    let bp = b.add(2 * p * NR);
                    let mut bv: [$ivec; H] = [$zero(); H];
                    for (h, v) in bv.iter_mut().enumerate() {
                        *v = $load(bp.add(2 * h * $lanes) as *const _);
                    }
                    let ap = a.add(2 * p * MR) as *const i32;
                    for (r, acc_r) in acc.iter_mut().enumerate() {
                        let x = $set1(ap.add(r).read_unaligned());
                        for h in 0..H {
                            acc_r[h] = $dot(acc_r[h], x, bv[h]);
                        }
                    }
                }
                if t.rows == MR && t.cols == NR && t.cs == 1 {
                    for (r, acc_r) in acc.iter().enumerate() {
                        let s = $set1ps(*sa.add(r));
                        for (h, &sum) in acc_r.iter().enumerate() {
                            let v = $mul($mul($cvt(sum), $loadps(t.scale.add(h * $lanes))), s);
                            let d = t.c.add(r * t.rs + h * $lanes);
                            $storeps(d, if t.add { $add($loadps(d), v) } else { v });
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

    #[target_feature(enable = "avx512f,avx512bw,avx512vnni")]
    #[inline]
    unsafe fn dot512_vnni(acc: __m512i, a: __m512i, b: __m512i) -> __m512i {
        _mm512_dpwssd_epi32(acc, a, b)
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

    kernel!(
        avx512_vnni,
        "avx512f,avx512bw,avx512vnni",
        __m512i,
        16,
        AVX512_MR,
        AVX512_NR,
        _mm512_setzero_si512,
        _mm512_loadu_si512,
        _mm512_set1_epi32,
        dot512_vnni,
        _mm512_cvtepi32_ps,
        _mm512_mul_ps,
        _mm512_add_ps,
        _mm512_loadu_ps,
        _mm512_storeu_ps,
        _mm512_storeu_si512,
        _mm512_set1_ps
    );
    kernel!(
        avx512,
        "avx512f,avx512bw",
        __m512i,
        16,
        AVX512_MR,
        AVX512_NR,
        _mm512_setzero_si512,
        _mm512_loadu_si512,
        _mm512_set1_epi32,
        dot512,
        _mm512_cvtepi32_ps,
        _mm512_mul_ps,
        _mm512_add_ps,
        _mm512_loadu_ps,
        _mm512_storeu_ps,
        _mm512_storeu_si512,
        _mm512_set1_ps
    );
    kernel!(
        avx2,
        "avx2,fma,f16c",
        __m256i,
        8,
        AVX2_MR,
        AVX2_NR,
        _mm256_setzero_si256,
        _mm256_loadu_si256,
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
}

/// B's int8 panels as pairs of i16.
pub trait PairPanels: Sync {
    /// Rows `k0..k0 + kc` of panel `panel` as `[kc.div_ceil(2)][nr][2]` i16, in place or
    /// packed into `buf` (at least `2 · kc.div_ceil(2) · nr` long).
    fn panel(&self, panel: usize, k0: usize, kc: usize, buf: &mut [MaybeUninit<i16>]) -> *const i16;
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
    fn panel(&self, panel: usize, k0: usize, kc: usize, buf: &mut [MaybeUninit<i16>]) -> *const i16 {
        let (nr, j0) = (self.nr, panel * self.nr);
        let cols = nr.min(self.n - j0);
        for p in 0..2 * kc.div_ceil(2) {
            let row = k0 + p;
            for jj in 0..nr {
                let v = if p < kc && row < self.k && jj < cols {
                    self.q[self.offset + row * self.rs + (j0 + jj) * self.cs] as i16
                } else {
                    0
                };
                buf[2 * ((p / 2) * nr + jj) + p % 2] = MaybeUninit::new(v);
            }
        }
        buf.as_ptr() as *const i16
    }

    fn scale(&self, j0: usize) -> *const f32 {
        self.scale[j0..].as_ptr()
    }
}

/// int8 B packed once: every panel's `kpad` rows (k rounded up to even) in turn, as pairs.
pub struct InPlace<'a> {
    pub data: &'a [i16],
    pub scale: &'a [f32],
    pub kpad: usize,
    pub nr: usize,
}

impl PairPanels for InPlace<'_> {
    fn panel(&self, panel: usize, k0: usize, kc: usize, _buf: &mut [MaybeUninit<i16>]) -> *const i16 {
        // k0 is a multiple of KC, so even: its pairs start at row k0
        let start = panel * self.kpad * self.nr + k0 * self.nr;
        self.data[start..start + 2 * kc.div_ceil(2) * self.nr].as_ptr()
    }

    fn scale(&self, j0: usize) -> *const f32 {
        self.scale[j0..].as_ptr()
    }
}

/// `q` (`k × n` int8 through strides) packed as [`InPlace`] panels for tiles `nr` wide.
pub fn pack_all(src: &Strided) -> Vec<i16> {
    let (k, n, nr) = (src.k, src.n, src.nr);
    let kpad = 2 * k.div_ceil(2);
    let panels = n.div_ceil(nr);
    let mut out = vec![0i16; panels * kpad * nr];
    for (panel, dst) in out.chunks_exact_mut((kpad * nr).max(1)).enumerate().take(panels) {
        // SAFETY: MaybeUninit<i16> has i16's layout and every element is initialised already
        let buf = unsafe { &mut *(dst as *mut [i16] as *mut [MaybeUninit<i16>]) };
        src.panel(panel, 0, k, buf);
    }
    out
}
