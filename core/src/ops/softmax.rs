//! The attention's softmax over rows of scores, in one fixed summation order so that every
//! vector width gives the same bits.

use super::fastmath;

/// Each `keys`-long row i of `scores`: `s ← s · scale (+ key_bias)`, keys after i set to −∞
/// when `causal`, then softmax (max subtracted; the fast exponential; the sum in [`LANES`]
/// interleaved partial sums added pairwise: one fixed order, so the same bits at any vector
/// width, where a single running sum is a chain no vector unit can shorten).
#[inline(always)]
pub fn softmax_rows(scores: &mut [f32], keys: usize, scale: f32, key_bias: Option<&[f32]>, causal: bool) {
    for (i, row) in scores.chunks_exact_mut(keys).enumerate() {
        match key_bias {
            Some(b) => row.iter_mut().zip(b).for_each(|(s, &b)| *s = *s * scale + b),
            None => row.iter_mut().for_each(|s| *s *= scale),
        }
        if causal && i + 1 < keys {
            row[i + 1..].iter_mut().for_each(|s| *s = f32::NEG_INFINITY);
        }
        // the largest score: the same value in any order (±0 aside, which subtract alike)
        let mut top = [f32::NEG_INFINITY; LANES];
        let mut chunks = row.chunks_exact(LANES);
        for c in &mut chunks {
            for (t, &v) in top.iter_mut().zip(c) {
                *t = t.max(v);
            }
        }
        for (t, &v) in top.iter_mut().zip(chunks.remainder()) {
            *t = t.max(v);
        }
        let max = combine(top, f32::max);
        // the exponentials, summed as they are made: lane l takes elements l, l + 16, … (the
        // tail through a copy padded with −∞, whose exponential 0 adds nothing)
        let mut sum = [0.0f32; LANES];
        let mut chunks = row.chunks_exact_mut(LANES);
        for c in &mut chunks {
            for (a, v) in sum.iter_mut().zip(c.iter_mut()) {
                *v = fastmath::exp(*v - max);
                *a += *v;
            }
        }
        let rest = chunks.into_remainder();
        if !rest.is_empty() {
            let mut t = [f32::NEG_INFINITY; LANES];
            t[..rest.len()].copy_from_slice(rest);
            for (a, v) in sum.iter_mut().zip(t.iter_mut()) {
                *v = fastmath::exp(*v - max);
                *a += *v;
            }
            rest.copy_from_slice(&t[..rest.len()]);
        }
        let inv = 1.0 / combine(sum, |a, b| a + b);
        row.iter_mut().for_each(|s| *s *= inv);
    }
}

/// [`LANES`] partial results combined pairwise: lanes l and l + 8, then l and l + 4, l + 2,
/// l + 1.
#[inline(always)]
fn combine(mut acc: [f32; LANES], op: impl Fn(f32, f32) -> f32) -> f32 {
    let mut width = LANES / 2;
    while width > 0 {
        for l in 0..width {
            acc[l] = op(acc[l], acc[l + width]);
        }
        width /= 2;
    }
    acc[0]
}

/// Partial results of the softmax's max and sum.
pub const LANES: usize = 16;
