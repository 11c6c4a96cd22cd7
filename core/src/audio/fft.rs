//! An in-place radix-2 complex FFT in f64.
//!
//! Why not `microfft`: it computes in f32, whose rounding (≈2e-6 of a window's energy per bin)
//! lifts the weak mel bands of a pure tone 1e-2 or more away from librosa in log power, while
//! the contract is 1e-4. f64 keeps every band within it.

/// Forward FFT of `re`/`im` (length a power of two ≤ 2¹⁶), X_k = Σ x_n e^{−2πikn/N}.
/// `twiddles` holds (cos, sin) of 2πk/N for k < N/2, from [`twiddles`].
pub fn fft(re: &mut [f64], im: &mut [f64], twiddles: &[(f64, f64)]) {
    let n = re.len();
    // bit reversal
    let bits = n.trailing_zeros();
    for i in 0..n {
        let j = i.reverse_bits() >> (usize::BITS - bits);
        if j > i {
            re.swap(i, j);
            im.swap(i, j);
        }
    }
    let mut len = 2;
    while len <= n {
        let step = n / len;
        for start in (0..n).step_by(len) {
            for k in 0..len / 2 {
                let (c, s) = twiddles[k * step];
                let (a, b) = (start + k, start + k + len / 2);
                // w = e^{−iθ} = c − i·s
                let tr = re[b] * c + im[b] * s;
                let ti = im[b] * c - re[b] * s;
                re[b] = re[a] - tr;
                im[b] = im[a] - ti;
                re[a] += tr;
                im[a] += ti;
            }
        }
        len *= 2;
    }
}

/// (cos, sin) of 2πk/N for k in 0..N/2, into `out` (length ≥ N/2).
pub fn twiddles(n: usize, out: &mut [(f64, f64)]) {
    for (k, t) in out.iter_mut().take(n / 2).enumerate() {
        let theta = 2.0 * core::f64::consts::PI * k as f64 / n as f64;
        *t = (libm::cos(theta), libm::sin(theta));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_the_direct_transform() {
        const N: usize = 16;
        let mut tw = [(0.0, 0.0); N / 2];
        twiddles(N, &mut tw);
        let x: [f64; N] = core::array::from_fn(|i| libm::sin(i as f64 * 0.7) + (i % 3) as f64);
        let (mut re, mut im) = (x, [0.0; N]);
        fft(&mut re, &mut im, &tw);
        for k in 0..N {
            let (mut a, mut b) = (0.0, 0.0);
            for (n, &v) in x.iter().enumerate() {
                let th = -2.0 * core::f64::consts::PI * (k * n) as f64 / N as f64;
                a += v * libm::cos(th);
                b += v * libm::sin(th);
            }
            assert!((re[k] - a).abs() < 1e-12 && (im[k] - b).abs() < 1e-12, "bin {k}");
        }
    }
}
