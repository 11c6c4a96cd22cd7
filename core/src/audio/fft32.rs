//! The f32 power spectrum through `microfft` (no_std, f32 only), for targets without f64
//! hardware (feature `f32-fft`). Its rounding, ≈2e-6 of a window's energy per bin, is what
//! [`super::fft`] avoids: it lifts the weakest mel bands of a pure tone well away from
//! librosa in log power (the error is measured and stated in docs/FIRMWARE.md, next to the f64
//! path's), while music's loud bands stay close.

use microfft::Complex32;

/// |X_k|² for k in 0..=n/2 of the real frame `x` (length n, a power of two in 16..=2048),
/// into `power` (at least n/2 + 1 long). `x` is overwritten.
pub fn power_spectrum(x: &mut [f32], power: &mut [f32]) {
    let n = x.len();
    macro_rules! rfft {
        ($($size:literal => $f:ident),*) => {
            match n {
                $($size => {
                    let a: &mut [f32; $size] = x.try_into().expect("length checked by the match");
                    fill(microfft::real::$f(a), power)
                })*
                _ => unreachable!("n_fft is validated to a power of two in 16..=2048"),
            }
        };
    }
    rfft!(16 => rfft_16, 32 => rfft_32, 64 => rfft_64, 128 => rfft_128, 256 => rfft_256,
          512 => rfft_512, 1024 => rfft_1024, 2048 => rfft_2048);
}

/// microfft packs the Nyquist bin's real part into bin 0's imaginary part.
fn fill(bins: &[Complex32], power: &mut [f32]) {
    let half = bins.len();
    power[0] = bins[0].re * bins[0].re;
    power[half] = bins[0].im * bins[0].im;
    for k in 1..half {
        power[k] = bins[k].re * bins[k].re + bins[k].im * bins[k].im;
    }
}
