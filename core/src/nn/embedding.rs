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

/// Frequencies [`add_sinusoidal_rows`] handles at a time.
const FREQUENCY_BLOCK: usize = 64;
/// Rows between two exact evaluations of sin and cos in [`add_sinusoidal_rows`]; the rows
/// between are rotations of the previous one.
const RESEED_ROWS: usize = 8;

/// Add the embedding of position `r·stride` to row r of `a` (and of `b` when given), both
/// `[rows, width]`: the values of [`add_sinusoidal`], computed exactly (libm, f64) every
/// [`RESEED_ROWS`] rows and by the angle-addition rotation (f64) between, each sine and cosine
/// once for both matrices. Seven f64 rotations stay within ~1e-15 of the exact value, so the
/// f32 results differ from [`add_sinusoidal`]'s only where that lies within 1e-15 of an f32
/// rounding boundary (by one ulp then).
pub fn add_sinusoidal_rows(stride: usize, base: f64, width: usize, a: &mut [f32], mut b: Option<&mut [f32]>) {
    let half = width / 2;
    let rows = a.len() / width.max(1);
    let denom = (half.max(2) - 1) as f64;
    let ln_base = libm::log(base);
    for i0 in (0..half).step_by(FREQUENCY_BLOCK) {
        let n = FREQUENCY_BLOCK.min(half - i0);
        let mut freq = [0.0f64; FREQUENCY_BLOCK];
        let (mut step_sin, mut step_cos) = ([0.0f64; FREQUENCY_BLOCK], [0.0f64; FREQUENCY_BLOCK]);
        for i in 0..n {
            freq[i] = libm::exp(-ln_base * (i0 + i) as f64 / denom);
            step_sin[i] = libm::sin(stride as f64 * freq[i]);
            step_cos[i] = libm::cos(stride as f64 * freq[i]);
        }
        let (mut sin, mut cos) = ([0.0f64; FREQUENCY_BLOCK], [0.0f64; FREQUENCY_BLOCK]);
        for r in 0..rows {
            if r % RESEED_ROWS == 0 {
                let position = (r * stride) as f64;
                for i in 0..n {
                    sin[i] = libm::sin(position * freq[i]);
                    cos[i] = libm::cos(position * freq[i]);
                }
            } else {
                for i in 0..n {
                    let (s, c) = (sin[i], cos[i]);
                    sin[i] = s * step_cos[i] + c * step_sin[i];
                    cos[i] = c * step_cos[i] - s * step_sin[i];
                }
            }
            let at = r * width + i0;
            for i in 0..n {
                a[at + i] += sin[i] as f32;
                a[at + half + i] += cos[i] as f32;
            }
            if let Some(b) = b.as_deref_mut() {
                for i in 0..n {
                    b[at + i] += sin[i] as f32;
                    b[at + half + i] += cos[i] as f32;
                }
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
    fn rows_add_what_one_row_at_a_time_adds_within_an_ulp() {
        for (width, stride) in [(8, 1), (64, 3), (600, 8)] {
            let rows = 200;
            let start: [f32; 120_000] = core::array::from_fn(|i| (i % 7) as f32 * 0.25);
            let (mut a, mut b, mut one) = (start, start, start);
            let n = rows * width;
            add_sinusoidal_rows(stride, 10000.0, width, &mut a[..n], Some(&mut b[..n]));
            for (r, row) in one[..n].chunks_exact_mut(width).enumerate() {
                add_sinusoidal((r * stride) as f64, 10000.0, row);
            }
            assert_eq!(a, b, "width {width}: q and k got different tables");
            let mut differ = 0;
            for (x, y) in a.iter().zip(&one) {
                let ulp = f32::from_bits(y.abs().to_bits() + 1) - y.abs();
                assert!((x - y).abs() <= ulp, "width {width}: {x} vs {y}");
                differ += (x != y) as usize;
            }
            // measured: 0 differ in each of the three cases (134,400 values)
            assert!(differ * 10_000 < n, "width {width}: {differ} of {n} values differ");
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
