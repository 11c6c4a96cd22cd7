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

/// A int8 kernel: `(strip, row stride, panel, pairs, tile, row scales)`, the strip's row r
/// pair p at `strip[2·(r·stride + p)]`. Safety: the strip addresses `MR` rows of
/// `2 · pairs` i16, the panel `NR · 2 · pairs` int8, the tile `rows × cols` writable floats of C,
/// `cols` column scales in `tile.scale` (never null) and `MR` row scales.
pub type KernelQ = unsafe fn(*const i16, usize, *const i8, usize, &Tile, *const f32);

/// A panel (`pairs` pairs of k) rewritten into a kernel's own layout in a buffer
/// ([`super::Isa::regroup_int8`]). Safety: the panel is `NR · 2 · pairs` int8 and the buffer
/// at least [`REGROUP_MAX`] long.
pub type Regroup = unsafe fn(*const i8, usize, &mut [MaybeUninit<i8>]) -> *const i8;

/// The longest regrouped panel: a k block of [`super::KC`] values, [`super::NR_MAX`] columns.
pub const REGROUP_MAX: usize = super::KC * super::NR_MAX;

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

/// A vector quantiser's first pass finished: its lanes' largest magnitude `amax` and
/// non-finite probe `probe` (a sum of `v · 0`) with the values past its last whole vector,
/// `rest`, folded in; then [`row_scale`]'s `(1 / scale, scale)`.
#[inline(always)]
fn scan_rest(mut amax: f32, mut probe: f32, rest: &[f32]) -> (f32, f32) {
    for &v in rest {
        amax = amax.max(v.abs());
        probe += v * 0.0;
    }
    row_scale(amax, probe.is_nan())
}

/// Zeros into `q` from value `from` to the end: a row's odd tail, or (`from` 0) a row whose
/// scale's inverse is 0 (zeros, a NaN or an infinity).
#[inline(always)]
fn zeros_from(q: &mut [MaybeUninit<i16>], from: usize) {
    q[from..].iter_mut().for_each(|d| {
        d.write(0);
    });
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
    zeros_from(q, x.len());
    s
}

/// Rows `rows` (at most `mr`) of A's columns `k0..k0 + kc`, quantised: row r into
/// `q[r·2⌈kc/2⌉ ..]` (zero past the last row and column) and its scale into `scale[r]` (0 for
/// rows past the end and rows of zeros).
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
pub mod arm;
#[cfg(target_arch = "aarch64")]
pub mod mmla;

#[cfg(target_arch = "x86_64")]
pub mod x86;

/// B's int8 panels in pairs.
pub trait PairPanels: Sync {
    /// Rows `k0..k0 + kc` of panel `panel` as `[kc.div_ceil(2)][nr][2]` int8, in place or
    /// packed into `buf` (at least `2 · kc.div_ceil(2) · nr` long).
    fn panel(&self, panel: usize, k0: usize, kc: usize, buf: &mut [MaybeUninit<i8>]) -> *const i8;
    /// The column scales from column `j0`.
    fn scale(&self, j0: usize) -> *const f32;
}

/// Rows `k0..k0 + kc` of `b`'s panel `panel` in the layout a kernel reads: the panel as
/// [`PairPanels::panel`] gives it, regrouped into `regrouped` when the kernel wants its own
/// ([`super::Isa::regroup_int8`]).
pub fn kernel_panel(
    b: &dyn PairPanels,
    regroup: Option<Regroup>,
    (panel, k0, kc): (usize, usize, usize),
    buf: &mut [MaybeUninit<i8>],
    regrouped: &mut [MaybeUninit<i8>; REGROUP_MAX],
) -> *const i8 {
    let bp = b.panel(panel, k0, kc, buf);
    // SAFETY: the panel holds nr × 2·⌈kc/2⌉ int8 (kc ≤ KC), the buffer REGROUP_MAX
    regroup.map_or(bp, |f| unsafe { f(bp, kc.div_ceil(2), regrouped) })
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
