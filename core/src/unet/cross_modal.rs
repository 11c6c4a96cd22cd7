//! The cross-modal transformer block that follows every ResBlock (paper §3.3).

use crate::compute::Compute;
use crate::compute::WeightMat;
use crate::error::join;
use crate::error::Error;
use crate::nn::{attend, attention_scratch, for_rows, Activation, LayerNorm, Linear};
use crate::tensor::WeightSource;

/// `x ← x + W_o·Attn(Q = W_q·LN₁(x) + PE(frame time), K, V)`, then `x ← x + FFN(LN₂(x))` with
/// FFN = Linear(d, m·d) → GELU → Linear(m·d, d). Keys and values come from the context
/// ([`Keys::Context`], computed once per generation) or, with no conditioning, from LN₁(x)
/// with the same frame-time encoding as the queries ([`Keys::SelfAttention`]).
#[derive(Clone, Copy, Debug)]
pub struct CrossModalBlock<'w> {
    pub norm1: LayerNorm<'w>,
    pub to_q: Linear<'w>,
    pub to_k: Linear<'w>,
    pub to_v: Linear<'w>,
    pub to_out: Linear<'w>,
    pub norm2: LayerNorm<'w>,
    pub ff0: Linear<'w>,
    pub ff2: Linear<'w>,
    pub width: usize,
    pub heads: usize,
}

/// Where a block's keys and values come from.
pub enum Keys<'a> {
    SelfAttention,
    /// `k`, `v` `[tokens, width]`, `bias` `[tokens]` (0 for a token, −∞ for padding).
    Context {
        k: &'a [f32],
        v: &'a [f32],
        tokens: usize,
        bias: &'a [f32],
    },
}

/// Frame-time encoding of the queries: frame `i` at a level downsampled by `stride` is the
/// level-0 frame `i·stride`, i.e. the time `i·stride / fps` seconds; computed per call by
/// [`crate::nn::add_sinusoidal_rows`], or its values read from a table the workspace holds
/// (`[frames ≥ the block's, width]`, written once: [`crate::Plan::with_frame_tables`]).
#[derive(Clone, Copy, Debug)]
pub enum FrameTime<'t> {
    Computed { stride: usize, base: f64 },
    Table(&'t [f32]),
}

impl FrameTime<'_> {
    /// `q` (and `k`), `[frames, width]`, plus each row's encoding.
    fn add(&self, width: usize, q: &mut [f32], k: Option<&mut [f32]>) {
        match *self {
            FrameTime::Computed { stride, base } => crate::nn::add_sinusoidal_rows(stride, base, width, q, k),
            FrameTime::Table(t) => {
                q.iter_mut().zip(t).for_each(|(v, t)| *v += t);
                if let Some(k) = k {
                    k.iter_mut().zip(t).for_each(|(v, t)| *v += t);
                }
            }
        }
    }
}

impl<'w> CrossModalBlock<'w> {
    /// Scratch floats [`CrossModalBlock::forward`] needs for `frames` queries of `width`
    /// against `keys` keys (`frames` for self-attention, whose keys and values then live in
    /// the scratch).
    pub fn scratch(
        frames: usize,
        keys: usize,
        width: usize,
        heads: usize,
        ffn_mult: usize,
        self_attention: bool,
    ) -> usize {
        let nd = frames * width;
        let kv = if self_attention { 2 * nd } else { 0 };
        let attention = 2 * nd + kv + attention_scratch(frames, keys, width, heads) + nd;
        let ffn = nd + frames * ffn_mult * width;
        attention.max(ffn)
    }

    pub fn load(
        src: &mut impl WeightSource<'w>,
        prefix: &str,
        width: usize,
        kv_input: usize,
        heads: usize,
        ffn_mult: usize,
        eps: f64,
    ) -> Result<Self, Error> {
        let attn = join(prefix, "attn");
        Ok(CrossModalBlock {
            norm1: LayerNorm::load(src, &join(prefix, "norm1"), width, eps)?,
            to_q: Linear::load(src, &join(&attn, "to_q"), width, width, false)?,
            to_k: Linear::load(src, &join(&attn, "to_k"), kv_input, width, false)?,
            to_v: Linear::load(src, &join(&attn, "to_v"), kv_input, width, false)?,
            to_out: Linear::load(src, &join(&attn, "to_out"), width, width, true)?,
            norm2: LayerNorm::load(src, &join(prefix, "norm2"), width, eps)?,
            ff0: Linear::load(src, &join(prefix, "ff.0"), width, ffn_mult * width, true)?,
            ff2: Linear::load(src, &join(prefix, "ff.2"), ffn_mult * width, width, true)?,
            width,
            heads,
        })
    }

    /// Call `f(b, k, n)` for every weight matrix, as [`crate::UNet::matrices`].
    pub fn matrices(&self, f: &mut dyn FnMut(WeightMat<'w>, usize, usize)) {
        for l in [&self.to_q, &self.to_k, &self.to_v, &self.to_out, &self.ff0, &self.ff2] {
            l.matrices(f);
        }
    }

    /// Update `x` `[frames, width]` in place.
    pub fn forward(
        &self,
        cx: &dyn Compute,
        x: &mut [f32],
        frames: usize,
        time: FrameTime,
        keys: Keys,
        scratch: &mut [f32],
    ) {
        let d = self.width;
        let nd = frames * d;
        let x = &mut x[..nd];
        let (ln, rest) = scratch.split_at_mut(nd);
        self.norm1.forward(cx, x, frames, ln);
        {
            let (q, rest) = rest.split_at_mut(nd);
            self.to_q.forward(cx, ln, frames, q, false);
            let (k, v, nk, bias, rest) = match keys {
                Keys::SelfAttention => {
                    let (k, rest) = rest.split_at_mut(nd);
                    let (v, rest) = rest.split_at_mut(nd);
                    self.to_k.forward(cx, ln, frames, k, false);
                    // the frame times of queries and keys: one table for both
                    time.add(d, q, Some(&mut *k));
                    self.to_v.forward(cx, ln, frames, v, false);
                    (&*k, &*v, frames, None, rest)
                }
                Keys::Context { k, v, tokens, bias } => {
                    time.add(d, q, None);
                    (k, v, tokens, Some(bias), rest)
                }
            };
            let (att, rest) = rest.split_at_mut(attention_scratch(frames, nk, d, self.heads));
            let gathered = &mut rest[..nd];
            attend(cx, q, k, v, frames, nk, d, self.heads, bias, false, att, gathered);
            self.to_out.forward(cx, gathered, frames, x, true);
        }
        self.norm2.forward(cx, x, frames, ln);
        let hidden = &mut rest[..frames * self.ff0.output];
        self.ff0.forward(cx, ln, frames, hidden, false);
        for_rows(cx, hidden, self.ff0.output, &|rows| cx.activation(Activation::Gelu, rows));
        self.ff2.forward(cx, hidden, frames, x, true);
    }
}
