//! The sinusoidal embedding shared by the timestep and the frame-time encodings.

/// Write the embedding of `position` into `out` (`[width]`, width even ≥ 4): `out[i] =
/// sin(p·f_i)` for the first half and `cos(p·f_i)` for the second, `f_i = exp(−ln(base)·i/(half−1))`.
/// Computed in f64 so that large positions (t = 999) lose no precision before the cast.
pub fn sinusoidal(position: f64, base: f64, out: &mut [f32]) {
    out.fill(0.0);
    add_sinusoidal(position, base, out);
}

/// Add the embedding of `position` to `row` (`[width]`), as [`sinusoidal`] would write it.
pub fn add_sinusoidal(position: f64, base: f64, row: &mut [f32]) {
    let half = row.len() / 2;
    let denom = (half.max(2) - 1) as f64;
    let ln_base = libm::log(base);
    for i in 0..half {
        let arg = position * libm::exp(-ln_base * i as f64 / denom);
        row[i] += libm::sin(arg) as f32;
        row[half + i] += libm::cos(arg) as f32;
    }
}

/// Frequencies [`add_sinusoidal_rows`] computes once per call (wider embeddings compute the
/// rest per element).
const CACHED_FREQUENCIES: usize = 256;

/// Add the embedding of position `r·stride` to row r of `a` (and of `b` when given), both
/// `[rows, width]`: the values [`add_sinusoidal`] adds, bit for bit, with each frequency
/// computed once per call and each sine and cosine once for both matrices.
pub fn add_sinusoidal_rows(stride: usize, base: f64, width: usize, a: &mut [f32], mut b: Option<&mut [f32]>) {
    let half = width / 2;
    let denom = (half.max(2) - 1) as f64;
    let ln_base = libm::log(base);
    let freq = |i: usize| libm::exp(-ln_base * i as f64 / denom);
    let mut freqs = [0.0f64; CACHED_FREQUENCIES];
    for (i, f) in freqs.iter_mut().enumerate().take(half) {
        *f = freq(i);
    }
    for (r, row) in a.chunks_exact_mut(width).enumerate() {
        let position = (r * stride) as f64;
        for i in 0..half {
            let arg = position * if i < CACHED_FREQUENCIES { freqs[i] } else { freq(i) };
            let (sin, cos) = (libm::sin(arg) as f32, libm::cos(arg) as f32);
            row[i] += sin;
            row[half + i] += cos;
            if let Some(b) = b.as_deref_mut() {
                b[r * width + i] += sin;
                b[r * width + half + i] += cos;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    // sinusoidal(torch.tensor([999.]), 8, 10000.) in export/python/mofusion_ref/model.py ->
    // [-0.02646075, 0.68486423, 0.83564850, 0.09973392,
    //   0.99964985, -0.72867070, -0.54926458, 0.99501414]
    #[test]
    fn rows_add_what_one_row_at_a_time_adds_bit_for_bit() {
        for width in [8, 64, 600] {
            let rows = 5;
            let start: [f32; 3000] = core::array::from_fn(|i| (i % 7) as f32 * 0.25);
            let (mut a, mut b, mut one) = (start, start, start);
            add_sinusoidal_rows(3, 10000.0, width, &mut a[..rows * width], Some(&mut b[..rows * width]));
            for (r, row) in one[..rows * width].chunks_exact_mut(width).enumerate() {
                add_sinusoidal((r * 3) as f64, 10000.0, row);
            }
            assert_eq!(a, one, "width {width}");
            assert_eq!(b, one, "width {width}");
        }
    }

    #[test]
    fn matches_reference_at_t_999() {
        let mut e = [0.0f32; 8];
        sinusoidal(999.0, 10000.0, &mut e);
        let want =
            [-0.02646075f32, 0.684_864_2, 0.835_648_5, 0.09973392, 0.999_649_8, -0.728_670_7, -0.54926458, 0.99501414];
        for i in 0..8 {
            assert!((e[i] - want[i]).abs() < 1e-7, "{i}: {} vs {}", e[i], want[i]);
        }
    }
}
