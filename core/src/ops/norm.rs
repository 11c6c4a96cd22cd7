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
        let stats = self.stats(x, frames);
        for row in x.chunks_exact_mut(self.weight.len()).take(frames) {
            self.apply(row, &stats);
        }
    }

    /// Each group's mean and 1/√(var + eps) over `x` `[frames, channels]`, in float64: per
    /// channel a sum over the frames in frame order (the channels of a row side by side, so
    /// the sums vectorise across channels), then a group's channel sums added in channel
    /// order; two passes (the mean, then the squared deviations). One fixed order, so the
    /// same bits at any vector width.
    #[inline(always)]
    pub fn stats(&self, x: &[f32], frames: usize) -> GroupStats {
        self.stats_by(x, frames, libm::sqrt)
    }

    /// [`GroupNorm::stats`] with `sqrt` for √ (a correctly rounded one, so the same bits: a
    /// backend passes the instruction, see [`super::fastmath`]'s note on libm's).
    #[inline(always)]
    pub fn stats_by(&self, x: &[f32], frames: usize, sqrt: impl Fn(f64) -> f64) -> GroupStats {
        let c = self.weight.len();
        let per = c / self.groups;
        let count = (frames * per) as f64;
        let mut st = GroupStats { mean: [0.0; MAX_GROUPS], inv: [0.0; MAX_GROUPS], per };
        let groups = self.groups.min(MAX_GROUPS);
        let rows = &x[..frames * c];
        let zero = [0.0f64; COLUMN_BLOCK];
        column_sums(rows, c, |_| zero, by_group(&mut st.mean, per));
        st.mean[..groups].iter_mut().for_each(|m| *m /= count);
        let mean = st.mean;
        // the second pass subtracts each channel's group mean: a block's means looked up once
        let means = |c0: usize| -> [f64; COLUMN_BLOCK] {
            let (mut g, mut left) = (c0 / per, per - c0 % per);
            core::array::from_fn(|_| {
                let m = mean[g.min(MAX_GROUPS - 1)];
                left -= 1;
                if left == 0 {
                    (g, left) = (g + 1, per);
                }
                m
            })
        };
        column_squares(rows, c, means, by_group(&mut st.inv, per));
        st.inv[..groups].iter_mut().for_each(|v| *v = 1.0 / sqrt(*v / count + self.eps));
        st
    }

    /// Normalise one row `[channels]` with `stats`, then scale and shift.
    #[inline(always)]
    pub fn apply(&self, row: &mut [f32], stats: &GroupStats) {
        for (g, cols) in row.chunks_exact_mut(stats.per).enumerate() {
            let (mean, inv) = (stats.mean[g], stats.inv[g]);
            let range = g * stats.per..(g + 1) * stats.per;
            for ((v, &w), &b) in cols.iter_mut().zip(&self.weight[range.clone()]).zip(&self.bias[range]) {
                *v = ((*v as f64 - mean) * inv) as f32 * w + b;
            }
        }
    }
}

/// The most GroupNorm groups (the config refuses more).
pub const MAX_GROUPS: usize = 128;

/// A GroupNorm's statistics over one input: per group the mean and 1/√(var + eps).
#[derive(Clone, Copy, Debug)]
pub struct GroupStats {
    pub mean: [f64; MAX_GROUPS],
    pub inv: [f64; MAX_GROUPS],
    per: usize,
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

    /// Each `width`-long row of `y` normalised in place: mean and variance in float64 over
    /// [`sum8`]'s fixed order, then scale and shift.
    #[inline(always)]
    pub fn rows_in_place(&self, y: &mut [f32]) {
        self.rows_in_place_by(y, libm::sqrt)
    }

    /// [`LayerNorm::rows_in_place`] with `sqrt` for √ (as [`GroupNorm::stats_by`]).
    #[inline(always)]
    pub fn rows_in_place_by(&self, y: &mut [f32], sqrt: impl Fn(f64) -> f64) {
        let w = self.weight.len();
        for yr in y.chunks_exact_mut(w) {
            let mean = sum8(yr, |v| v as f64) / w as f64;
            let var = sum8(yr, |v| (v as f64 - mean) * (v as f64 - mean)) / w as f64;
            let inv = 1.0 / sqrt(var + self.eps);
            for ((v, &g), &b) in yr.iter_mut().zip(self.weight).zip(self.bias) {
                *v = ((*v as f64 - mean) * inv) as f32 * g + b;
            }
        }
    }
}

/// `add(ch, sum)` for [`column_sums`]: the sums of channels 0, 1, … (in that order) added up
/// per group of `per` into `sums` (zeros before): the group found by counting, not by
/// `ch / per` (an integer division a channel), and its running sum kept in a register, not
/// added into memory (a store-to-load chain a channel): the two cost a 15 × 128 GroupNorm's
/// statistics most of their time. The same sums in the same order: the same bits.
#[inline(always)]
fn by_group(sums: &mut [f64; MAX_GROUPS], per: usize) -> impl FnMut(usize, f64) + '_ {
    let (mut g, mut left, mut run) = (0, per, 0.0f64);
    move |_, sum| {
        run += sum;
        left -= 1;
        if left == 0 {
            sums[g.min(MAX_GROUPS - 1)] = run;
            (g, left, run) = (g + 1, per, 0.0);
        }
    }
}

/// Channels [`column_sums`] sums at a time.
const COLUMN_BLOCK: usize = 64;

/// For each channel `ch` of `rows` (`[frames, c]`): Σ over the frames, in frame order, of
/// `x − m` (`m` the channel's entry of `centre(block's first channel)`), in float64, handed to
/// `add(ch, sum)` in channel order.
#[inline(always)]
fn column_sums(rows: &[f32], c: usize, centre: impl Fn(usize) -> [f64; COLUMN_BLOCK], add: impl FnMut(usize, f64)) {
    columns(rows, c, centre, |d| d, add);
}

/// [`column_sums`] of the squares `(x − m)²`.
#[inline(always)]
fn column_squares(rows: &[f32], c: usize, centre: impl Fn(usize) -> [f64; COLUMN_BLOCK], add: impl FnMut(usize, f64)) {
    columns(rows, c, centre, |d| d * d, add);
}

#[inline(always)]
fn columns(
    rows: &[f32],
    c: usize,
    centre: impl Fn(usize) -> [f64; COLUMN_BLOCK],
    f: impl Fn(f64) -> f64,
    mut add: impl FnMut(usize, f64),
) {
    for c0 in (0..c).step_by(COLUMN_BLOCK) {
        let w = COLUMN_BLOCK.min(c - c0);
        let m = centre(c0);
        let mut acc = [0.0f64; COLUMN_BLOCK];
        for row in rows.chunks_exact(c) {
            for ((a, &v), &m) in acc[..w].iter_mut().zip(&row[c0..c0 + w]).zip(&m[..w]) {
                *a += f(v as f64 - m);
            }
        }
        for (j, &sum) in acc[..w].iter().enumerate() {
            add(c0 + j, sum);
        }
    }
}

/// Σ f(x) over `xs` in 8 interleaved float64 partial sums (lane i takes elements i, i + 8, …),
/// added pairwise at the end: one fixed order, so the same bits at any vector width (a single
/// running sum is a chain no vector unit can shorten).
#[inline(always)]
pub fn sum8(xs: &[f32], f: impl Fn(f32) -> f64) -> f64 {
    let mut acc = [0.0f64; 8];
    let chunks = xs.chunks_exact(8);
    let rest = chunks.remainder();
    for c in chunks {
        for (a, &v) in acc.iter_mut().zip(c) {
            *a += f(v);
        }
    }
    for (a, &v) in acc.iter_mut().zip(rest) {
        *a += f(v);
    }
    ((acc[0] + acc[4]) + (acc[2] + acc[6])) + ((acc[1] + acc[5]) + (acc[3] + acc[7]))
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

    /// Statistics of 15 frames × 384 channels in 8 groups of 48 (groups across the 64-channel
    /// blocks): the bits of the documented order computed plainly — per channel over the
    /// frames in frame order, the group's channels added in channel order from zero, then
    /// 1/√(var/n + eps).
    #[test]
    fn group_statistics_are_the_documented_order_s_bits() {
        const FRAMES: usize = 15;
        const C: usize = 384;
        let (frames, c, groups) = (FRAMES, C, 8);
        let per = c / groups;
        let mut x = [0.0f32; FRAMES * C];
        for (i, v) in x.iter_mut().enumerate() {
            *v = ((i * 7919 % 1009) as f32 - 500.0) * 1e-3 + (i % c) as f32 * 0.1;
        }
        let (w, b) = ([1.0f32; C], [0.0f32; C]);
        let gn = GroupNorm { weight: &w, bias: &b, groups, eps: 1e-5 };
        let st = gn.stats(&x, frames);
        let n = (frames * per) as f64;
        for g in 0..groups {
            let channel = |ch: usize, m: f64, sq: bool| {
                let mut s = 0.0f64;
                for f in 0..frames {
                    let d = x[f * c + ch] as f64 - m;
                    s += if sq { d * d } else { d };
                }
                s
            };
            let mut mean = 0.0f64;
            for ch in g * per..(g + 1) * per {
                mean += channel(ch, 0.0, false);
            }
            mean /= n;
            let mut var = 0.0f64;
            for ch in g * per..(g + 1) * per {
                var += channel(ch, mean, true);
            }
            let inv = 1.0 / libm::sqrt(var / n + 1e-5);
            assert_eq!((st.mean[g].to_bits(), st.inv[g].to_bits()), (mean.to_bits(), inv.to_bits()), "group {g}");
        }
    }

    #[test]
    fn layer_norm_rows_have_zero_mean_unit_variance() {
        let w = [2.0f32, 2.0, 2.0];
        let b = [1.0f32, 1.0, 1.0];
        let ln = LayerNorm { weight: &w, bias: &b, eps: 0.0 };
        let mut y = [0.0f32; 3];
        ln.forward(&crate::compute::Scalar, &[1.0, 2.0, 3.0], 1, &mut y);
        let k = 2.0 / libm::sqrtf(2.0 / 3.0);
        assert!((y[0] - (1.0 - k)).abs() < 1e-6 && (y[1] - 1.0).abs() < 1e-6 && (y[2] - (1.0 + k)).abs() < 1e-6);
    }
}
