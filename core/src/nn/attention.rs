//! Multi-head scaled dot-product attention with an additive key bias (0 or −∞ for padding).

use crate::compute::{AttentionHead, Compute, MatRef};
use crate::nn::Activation;

/// Scratch floats [`attend`] needs: per head, its scores scratch ([`head_scratch`]) and the
/// `[queries, width / heads]` output.
pub fn attention_scratch(queries: usize, keys: usize, width: usize, heads: usize) -> usize {
    let dh = width / heads;
    heads * (head_scratch(queries, keys, dh) + queries * dh)
}

/// Columns of the widest panels a backend packs kᵀ and v into for [`Compute::attention_head`].
pub const HEAD_PANEL: usize = 32;
/// Rows of the largest block of queries a backend scores at a time.
pub const HEAD_BLOCK: usize = 12;

/// Floats of one head's scores scratch: the `[queries, keys]` scores, or, when more, what a
/// backend needs to run the head in blocks ([`Compute::attention_head`]: kᵀ and v in panels
/// of up to [`HEAD_PANEL`] columns and one block of up to [`HEAD_BLOCK`] rows of scores), so
/// the blocked path is never refused for want of room (a 30-query head over 77 text tokens
/// needed 4× its scores).
pub fn head_scratch(queries: usize, keys: usize, dh: usize) -> usize {
    let round = |v: usize| v.div_ceil(HEAD_PANEL) * HEAD_PANEL;
    (queries * keys).max(round(keys) * dh + round(dh) * keys + HEAD_BLOCK * keys)
}

/// `out[i, h·dh..(h+1)·dh] = softmax(Q_h K_hᵀ / √dh + key_bias) V_h` for every head `h`.
///
/// `q` `[queries, width]`, `k` and `v` `[keys, width]`, `key_bias` `[keys]` or `None`,
/// `scratch` at least [`attention_scratch`] floats, `out` `[queries, width]`. At least one key
/// must have a finite bias (the caller refuses an all-padding context). With `causal`, query
/// i sees keys 0..=i only.
pub fn attend(
    cx: &dyn Compute,
    q: &[f32],
    k: &[f32],
    v: &[f32],
    queries: usize,
    keys: usize,
    width: usize,
    heads: usize,
    key_bias: Option<&[f32]>,
    causal: bool,
    scratch: &mut [f32],
    out: &mut [f32],
) {
    let dh = width / heads;
    let per = head_scratch(queries, keys, dh);
    let chunk = per + queries * dh;
    let scale = (1.0 / libm::sqrt(dh as f64)) as f32;
    let scratch = &mut scratch[..heads * chunk];
    cx.for_each_chunk(scratch, chunk, &|h, buf| {
        let (scores, head_out) = buf.split_at_mut(per);
        let head = AttentionHead {
            q: MatRef { data: q, offset: h * dh, rs: width, cs: 1 },
            k: MatRef { data: k, offset: h * dh, rs: width, cs: 1 },
            v: MatRef { data: v, offset: h * dh, rs: width, cs: 1 },
            queries,
            keys,
            dh,
            softmax: Activation::Softmax { keys, scale, key_bias, causal },
        };
        cx.attention_head(head, scores, head_out);
    });
    for h in 0..heads {
        let head_out = &scratch[h * chunk + per..(h + 1) * chunk];
        for (i, row) in head_out.chunks_exact(dh).enumerate() {
            out[i * width + h * dh..i * width + (h + 1) * dh].copy_from_slice(row);
        }
    }
}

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
                *v = super::fastmath::exp(*v - max);
                *a += *v;
            }
        }
        let rest = chunks.into_remainder();
        if !rest.is_empty() {
            let mut t = [f32::NEG_INFINITY; LANES];
            t[..rest.len()].copy_from_slice(rest);
            for (a, v) in sum.iter_mut().zip(t.iter_mut()) {
                *v = super::fastmath::exp(*v - max);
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::compute::Scalar;

    #[test]
    fn masked_key_gets_no_weight_and_heads_are_independent() {
        // 1 query, 2 keys, width 2, 2 heads of width 1. Head 0: scores q·k = [1, 1] → equal
        // weights → mean of v. Head 1: key 1 masked → v of key 0 alone.
        let q = [1.0f32, 3.0];
        let k = [1.0f32, 0.5, 1.0, 2.0];
        let v = [10.0f32, 20.0, 30.0, 40.0];
        let bias = [0.0f32, f32::NEG_INFINITY];
        let mut scratch = [0.0f32; 512];
        let mut out = [0.0f32; 2];
        attend(&Scalar, &q, &k, &v, 1, 2, 2, 2, None, false, &mut scratch, &mut out);
        assert!((out[0] - 20.0).abs() < 1e-5);
        // head 1 unmasked: softmax([1.5, 6]) weights on [20, 40]
        let w1 = 1.0 / (1.0 + libm::expf(1.5 - 6.0));
        assert!((out[1] - (20.0 * (1.0 - w1) + 40.0 * w1)).abs() < 1e-4);
        attend(&Scalar, &q, &k, &v, 1, 2, 2, 2, Some(&bias), false, &mut scratch, &mut out);
        assert_eq!(out, [10.0, 20.0]);
    }
}
