//! Band-limited resampling by a windowed sinc: each output sample is the input evaluated at
//! its instant through a low-pass kernel, computed exactly per tap: cut-off (−6 dB) at
//! `ROLLOFF` × the lower Nyquist, `ZERO_CROSSINGS` each side, a Kaiser window. The three
//! were fitted to the impulse response of librosa's soxr_hq (11.025 → 16 kHz: −1.1 dB at
//! 5.2 kHz, −18.6 at 5.35, −33.5 at 5.4, −57 at 5.45, ours within 1 dB), so that the mel
//! band straddling the lower Nyquist gets the energy librosa gives it.

use crate::error::{check_len, Error};

const ZERO_CROSSINGS: f64 = 96.0;
const ROLLOFF: f64 = 0.957;

/// Output samples for `n` input samples: ⌈n · to / from⌉ (librosa's length).
pub fn resampled_len(n: usize, from: u32, to: u32) -> usize {
    ((n as u128 * to as u128).div_ceil(from.max(1) as u128)) as usize
}

/// The low-pass kernel at distance `d` input samples, for cut-off `fc` (cycles per input
/// sample) and half-width `half_width` input samples ([`kernel_shape`]).
pub fn kernel(d: f64, fc: f64, half_width: f64) -> f64 {
    let u = d / half_width;
    if u.abs() >= 1.0 {
        return 0.0;
    }
    let pi = core::f64::consts::PI;
    let sinc = if d == 0.0 { 1.0 } else { libm::sin(pi * fc * d) / (pi * fc * d) };
    let w = bessel_i0(KAISER_BETA * libm::sqrt(1.0 - u * u)) / I0_BETA;
    fc * sinc * w
}

const KAISER_BETA: f64 = 13.0; // ≈ −130 dB stop band

/// The window's denominator, I₀(β), evaluated once at compile time (IEEE arithmetic: the same
/// bits as at run time).
const I0_BETA: f64 = bessel_i0(KAISER_BETA);

/// The modified Bessel function I₀ by its power series (converged to f64 for x ≤ 20).
const fn bessel_i0(x: f64) -> f64 {
    let q = x * x / 4.0;
    let (mut term, mut sum) = (1.0f64, 1.0f64);
    let mut k = 1;
    while k < 60 {
        term *= q / (k * k) as f64;
        sum += term;
        if term < sum * 1e-17 {
            break;
        }
        k += 1;
    }
    sum
}

/// The kernel's cut-off `fc` and half-width (input samples) for `from` → `to` Hz.
pub fn kernel_shape(from: u32, to: u32) -> (f64, f64) {
    let fc = (to as f64 / from as f64).min(1.0) * ROLLOFF;
    (fc, ZERO_CROSSINGS / fc)
}

/// A tabulated (polyphase) form of the resampler for `from` → `to` Hz: reduced to `down` →
/// `up`, output j lies at input j·down/up, whose fraction is one of `up` phases; `taps`
/// kernel values per phase from the offset `k0` past ⌊t⌋.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PolyphaseShape {
    pub up: usize,
    pub down: usize,
    pub k0: isize,
    pub taps: usize,
}

impl PolyphaseShape {
    pub fn new(from: u32, to: u32) -> Option<PolyphaseShape> {
        if from == 0 || to == 0 {
            return None;
        }
        let (mut a, mut b) = (from, to);
        while b != 0 {
            (a, b) = (b, a % b);
        }
        let (up, down) = ((to / a) as usize, (from / a) as usize);
        let (_, hw) = kernel_shape(from, to);
        let k0 = libm::ceil(-hw) as isize;
        let taps = (libm::floor(hw) as isize + 1 - k0 + 1) as usize;
        Some(PolyphaseShape { up, down, k0, taps })
    }

    /// Entries of the table: `up · taps` (None when that overflows).
    pub fn entries(&self) -> Option<usize> {
        self.up.checked_mul(self.taps)
    }
}

/// The table of [`PolyphaseShape`] for `from` → `to` into `table` (`[up, taps]`, exactly
/// `entries` long): `table[p·taps + k] = kernel(p/up − (k0 + k))` in f64, rounded to f32.
pub fn polyphase_table(from: u32, to: u32, shape: &PolyphaseShape, table: &mut [f32]) -> Result<(), Error> {
    check_len("polyphase table", shape.entries().unwrap_or(usize::MAX), table.len())?;
    let (fc, hw) = kernel_shape(from, to);
    for (p, row) in table.chunks_exact_mut(shape.taps).enumerate() {
        let frac = p as f64 / shape.up as f64;
        for (k, v) in row.iter_mut().enumerate() {
            *v = kernel(frac - (shape.k0 + k as isize) as f64, fc, hw) as f32;
        }
    }
    Ok(())
}

/// Output samples that carry signal: soxr's round(n·to/from); librosa pads them with zeros to
/// [`resampled_len`].
pub fn valid_len(n: usize, from: u32, to: u32) -> usize {
    ((n as u128 * to as u128 * 2 + from as u128) / (2 * from as u128)) as usize
}

/// Resample `x` from `from` Hz to `to` Hz into `out` (exactly [`resampled_len`] long). The
/// kernel is evaluated at every tap: the reference for faster tabulated resamplers.
pub fn resample(x: &[f32], from: u32, to: u32, out: &mut [f32]) -> Result<(), Error> {
    if from == 0 || to == 0 {
        return Err(Error::Config { field: "sample_rate", reason: "must be positive", value: 0.0 });
    }
    check_len("resampled output", resampled_len(x.len(), from, to), out.len())?;
    if from == to {
        out.copy_from_slice(x);
        return Ok(());
    }
    let ratio = from as f64 / to as f64; // input samples per output sample
    let (fc, half_width) = kernel_shape(from, to);
    let n = x.len() as isize;
    let valid = valid_len(x.len(), from, to);
    for (j, y) in out.iter_mut().enumerate() {
        if j >= valid {
            *y = 0.0;
            continue;
        }
        let t = j as f64 * ratio;
        let lo = (libm::ceil(t - half_width) as isize).max(0);
        let hi = (libm::floor(t + half_width) as isize).min(n - 1);
        let mut acc = 0.0f64;
        for i in lo..=hi {
            acc += x[i as usize] as f64 * kernel(t - i as f64, fc, half_width);
        }
        *y = acc as f32;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_tone_survives_and_lengths_match_librosa() {
        assert_eq!(resampled_len(44100, 44100, 16000), 16000);
        assert_eq!(resampled_len(11025, 11025, 16000), 16000);
        assert_eq!(resampled_len(1001, 44100, 16000), 364); // ⌈1001·16000/44100⌉ = ⌈363.2⌉
                                                            // 1 kHz at 44.1 kHz → 16 kHz: the same tone, amplitude within 1e-3 away from the edges
        let x: [f32; 4410] =
            core::array::from_fn(|i| libm::sin(2.0 * core::f64::consts::PI * 1000.0 * i as f64 / 44100.0) as f32);
        let mut y = [0.0f32; 1600];
        resample(&x, 44100, 16000, &mut y).unwrap();
        for (j, &v) in y.iter().enumerate().skip(100).take(1400) {
            let want = libm::sin(2.0 * core::f64::consts::PI * 1000.0 * j as f64 / 16000.0) as f32;
            assert!((v - want).abs() < 1e-3, "sample {j}: {v} vs {want}");
        }
    }
}
