//! GroupNorm and LayerNorm, with f64 statistics (biased variance, as PyTorch).

use crate::error::join;
use crate::error::Error;
use crate::tensor::{f32_tensor, WeightSource};

/// `torch.nn.GroupNorm(groups, channels)` over `[frames, channels]`: each group of
/// `channels / groups` consecutive channels is normalised over all its frames together.
#[derive(Clone, Copy, Debug)]
pub struct GroupNorm<'w> {
    pub weight: &'w [f32],
    pub bias: &'w [f32],
    pub groups: usize,
    pub eps: f64,
}

impl<'w> GroupNorm<'w> {
    pub fn load(
        src: &mut impl WeightSource<'w>,
        prefix: &str,
        groups: usize,
        channels: usize,
        eps: f64,
    ) -> Result<Self, Error> {
        let weight = f32_tensor(src, &join(prefix, "weight"), &[channels])?;
        let bias = f32_tensor(src, &join(prefix, "bias"), &[channels])?;
        Ok(GroupNorm { weight, bias, groups, eps })
    }

    /// Normalise `x` `[frames, channels]` in place.
    pub fn forward(&self, x: &mut [f32], frames: usize) {
        let c = self.weight.len();
        let per = c / self.groups;
        let count = (frames * per) as f64;
        for g in 0..self.groups {
            let cols = g * per..(g + 1) * per;
            let mut sum = 0.0f64;
            for row in x.chunks_exact(c).take(frames) {
                sum += row[cols.clone()].iter().map(|&v| v as f64).sum::<f64>();
            }
            let mean = sum / count;
            let mut sq = 0.0f64;
            for row in x.chunks_exact(c).take(frames) {
                sq += row[cols.clone()].iter().map(|&v| (v as f64 - mean) * (v as f64 - mean)).sum::<f64>();
            }
            let inv = 1.0 / libm::sqrt(sq / count + self.eps);
            for row in x.chunks_exact_mut(c).take(frames) {
                for ch in cols.clone() {
                    row[ch] = ((row[ch] as f64 - mean) * inv) as f32 * self.weight[ch] + self.bias[ch];
                }
            }
        }
    }
}

/// `torch.nn.LayerNorm(width)` over each row of `[rows, width]`.
#[derive(Clone, Copy, Debug)]
pub struct LayerNorm<'w> {
    pub weight: &'w [f32],
    pub bias: &'w [f32],
    pub eps: f64,
}

impl<'w> LayerNorm<'w> {
    pub fn load(src: &mut impl WeightSource<'w>, prefix: &str, width: usize, eps: f64) -> Result<Self, Error> {
        let weight = f32_tensor(src, &join(prefix, "weight"), &[width])?;
        let bias = f32_tensor(src, &join(prefix, "bias"), &[width])?;
        Ok(LayerNorm { weight, bias, eps })
    }

    /// `x` `[rows, width]` → `y` `[rows, width]`.
    pub fn forward(&self, x: &[f32], rows: usize, y: &mut [f32]) {
        let w = self.weight.len();
        for (xr, yr) in x.chunks_exact(w).zip(y.chunks_exact_mut(w)).take(rows) {
            let mean = xr.iter().map(|&v| v as f64).sum::<f64>() / w as f64;
            let var = xr.iter().map(|&v| (v as f64 - mean) * (v as f64 - mean)).sum::<f64>() / w as f64;
            let inv = 1.0 / libm::sqrt(var + self.eps);
            for ch in 0..w {
                yr[ch] = ((xr[ch] as f64 - mean) * inv) as f32 * self.weight[ch] + self.bias[ch];
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    // Rows [frames=2, channels=4], GroupNorm(2, 4) with weight 1, bias 0, eps 0:
    // group 0 = channels 0,1 over both frames: values 1,2,5,6 → mean 3.5, var 4.25
    #[test]
    fn group_norm_normalises_each_group_over_time() {
        let ones = [1.0f32; 4];
        let zeros = [0.0f32; 4];
        let gn = GroupNorm { weight: &ones, bias: &zeros, groups: 2, eps: 0.0 };
        let mut x = [1.0f32, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 9.0];
        gn.forward(&mut x, 2);
        let s = libm::sqrtf(4.25);
        assert!((x[0] - (1.0 - 3.5) / s).abs() < 1e-6);
        assert!((x[5] - (6.0 - 3.5) / s).abs() < 1e-6);
        // group 1: 3,4,7,9 → mean 5.75, var 5.6875
        assert!((x[7] - (9.0 - 5.75) / libm::sqrtf(5.6875)).abs() < 1e-6);
    }

    #[test]
    fn layer_norm_rows_have_zero_mean_unit_variance() {
        let w = [2.0f32, 2.0, 2.0];
        let b = [1.0f32, 1.0, 1.0];
        let ln = LayerNorm { weight: &w, bias: &b, eps: 0.0 };
        let mut y = [0.0f32; 3];
        ln.forward(&[1.0, 2.0, 3.0], 1, &mut y);
        let k = 2.0 / libm::sqrtf(2.0 / 3.0);
        assert!((y[0] - (1.0 - k)).abs() < 1e-6 && (y[1] - 1.0).abs() < 1e-6 && (y[2] - (1.0 + k)).abs() < 1e-6);
    }
}
