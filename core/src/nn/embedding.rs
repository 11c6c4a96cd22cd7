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

#[cfg(test)]
mod tests {
    use super::*;

    // sinusoidal(torch.tensor([999.]), 8, 10000.) in export/python/mofusion_ref/model.py ->
    // [-0.02646075, 0.68486423, 0.83564850, 0.09973392,
    //   0.99964985, -0.72867070, -0.54926458, 0.99501414]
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
