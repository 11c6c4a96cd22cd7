//! Multi-head scaled dot-product attention with an additive key bias (0 or −∞ for padding).

use crate::compute::{AttentionHead, Compute, MatRef};
use crate::ops::activation::Activation;
pub use crate::ops::softmax::{softmax_rows, LANES};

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
