//! One transformer encoder for both text towers:
//! - `Bert` (all-MiniLM-L6-v2): token + position + type-0 embeddings → LayerNorm; post-LN
//!   layers x ← LN₁(x + Attn(x)), x ← LN₂(x + FFN(x)), FFN with exact GELU; padding masked.
//! - `Clip` (ViT-B/32 text): token + position embeddings; pre-LN layers x ← x + Attn(LN₁(x)),
//!   x ← x + FFN(LN₂(x)), FFN with QuickGELU; causal attention; a final LayerNorm.
//!
//! Tensor names (the converter maps each checkpoint onto them): `text.token_embedding.weight`
//! `[vocab, d]`, `text.position_embedding.weight` `[positions, d]`, BERT's
//! `text.type_embedding.weight` `[types, d]` and `text.embed_norm`, CLIP's `text.final_norm`,
//! and per layer `text.layers.{i}.attn.{q,k,v,o}`, `.norm1`, `.ff.0`, `.ff.2`, `.norm2`.

use crate::compute::Compute;
use crate::error::{check_len, join, Error, Name};
use crate::nn::{attend, attention_scratch, gelu, quick_gelu, LayerNorm, Linear};
use crate::tensor::{f32_tensor, WeightSource};

/// The deepest encoder this crate builds (CLIP ViT-L has 12 text layers).
pub const MAX_TEXT_LAYERS: usize = 24;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize), serde(rename_all = "lowercase"))]
pub enum TextArch {
    Bert,
    Clip,
}

/// A text encoder's sizes: the config JSON of a text-encoder file (less its format fields).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize), serde(deny_unknown_fields))]
pub struct TextEncoderConfig {
    pub arch: TextArch,
    pub vocab: usize,
    pub width: usize,
    pub layers: usize,
    pub heads: usize,
    pub ffn: usize,
    pub max_positions: usize,
    /// Token-type embeddings (BERT: 2; CLIP: 0).
    #[cfg_attr(feature = "serde", serde(default))]
    pub types: usize,
    pub eps: f64,
}

impl TextEncoderConfig {
    pub fn validate(&self) -> Result<(), Error> {
        let bad = |field, reason, value: usize| Err(Error::Config { field, reason, value: value as f64 });
        if self.width == 0 || self.heads == 0 || !self.width.is_multiple_of(self.heads) {
            return bad("text.heads", "must divide the width", self.heads);
        }
        if self.layers == 0 || self.layers > MAX_TEXT_LAYERS {
            return bad("text.layers", "must be in 1..=24", self.layers);
        }
        if self.vocab == 0 || self.max_positions == 0 || self.ffn == 0 {
            return bad("text.vocab", "vocab, positions and ffn width must be positive", self.vocab);
        }
        if self.arch == TextArch::Bert && self.types == 0 {
            return bad("text.types", "BERT needs its token-type embeddings", 0);
        }
        Ok(())
    }

    /// Scratch floats for `tokens` tokens.
    pub fn workspace(&self, tokens: usize) -> usize {
        let nd = tokens * self.width;
        // x, normalised x, q, k, v, attention (scores + head outputs), gathered, FFN hidden
        nd * 6 + attention_scratch(tokens, tokens, self.width, self.heads) + tokens * self.ffn.max(self.width)
    }
}

#[derive(Clone, Copy, Debug)]
pub struct EncoderLayer<'w> {
    pub q: Linear<'w>,
    pub k: Linear<'w>,
    pub v: Linear<'w>,
    pub o: Linear<'w>,
    pub norm1: LayerNorm<'w>,
    pub ff0: Linear<'w>,
    pub ff2: Linear<'w>,
    pub norm2: LayerNorm<'w>,
}

#[derive(Clone, Debug)]
pub struct TextEncoder<'w> {
    pub config: TextEncoderConfig,
    pub token_embedding: &'w [f32],
    pub position_embedding: &'w [f32],
    pub type_embedding: Option<&'w [f32]>,
    pub embed_norm: Option<LayerNorm<'w>>,
    pub layers: heapless::Vec<EncoderLayer<'w>, MAX_TEXT_LAYERS>,
    pub final_norm: Option<LayerNorm<'w>>,
}

fn layer_name(i: usize, part: &str) -> Name {
    join(join("text.layers", i), part)
}

impl<'w> TextEncoder<'w> {
    pub fn load(config: TextEncoderConfig, src: &mut impl WeightSource<'w>) -> Result<Self, Error> {
        config.validate()?;
        let (d, eps) = (config.width, config.eps);
        let token_embedding = f32_tensor(src, "text.token_embedding.weight", &[config.vocab, d])?;
        let position_embedding = f32_tensor(src, "text.position_embedding.weight", &[config.max_positions, d])?;
        let bert = config.arch == TextArch::Bert;
        let type_embedding =
            if bert { Some(f32_tensor(src, "text.type_embedding.weight", &[config.types, d])?) } else { None };
        let embed_norm = if bert { Some(LayerNorm::load(src, "text.embed_norm", d, eps)?) } else { None };
        let mut layers = heapless::Vec::new();
        for i in 0..config.layers {
            let lin =
                |src: &mut _, part: &str, i_: usize, o_: usize| Linear::load(src, &layer_name(i, part), i_, o_, true);
            let layer = EncoderLayer {
                q: lin(src, "attn.q", d, d)?,
                k: lin(src, "attn.k", d, d)?,
                v: lin(src, "attn.v", d, d)?,
                o: lin(src, "attn.o", d, d)?,
                norm1: LayerNorm::load(src, &layer_name(i, "norm1"), d, eps)?,
                ff0: lin(src, "ff.0", d, config.ffn)?,
                ff2: lin(src, "ff.2", config.ffn, d)?,
                norm2: LayerNorm::load(src, &layer_name(i, "norm2"), d, eps)?,
            };
            let _ = layers.push(layer);
        }
        let final_norm = if bert { None } else { Some(LayerNorm::load(src, "text.final_norm", d, eps)?) };
        Ok(TextEncoder { config, token_embedding, position_embedding, type_embedding, embed_norm, layers, final_norm })
    }

    /// Token features `out` `[tokens, width]` of `ids`. BERT attends to the first `valid`
    /// tokens only (the rest is padding); CLIP is causal and ignores `valid`.
    pub fn forward(
        &self,
        cx: &dyn Compute,
        ids: &[u32],
        valid: usize,
        ws: &mut [f32],
        out: &mut [f32],
    ) -> Result<(), Error> {
        self.check_input(ids, valid, ws, out)?;
        let c = &self.config;
        let (n, d) = (ids.len(), c.width);
        let nd = n * d;
        let (x, rest) = ws.split_at_mut(nd);
        let (h, rest) = rest.split_at_mut(nd);
        let (q, rest) = rest.split_at_mut(nd);
        let (k, rest) = rest.split_at_mut(nd);
        let (v, rest) = rest.split_at_mut(nd);
        let (att, rest) = rest.split_at_mut(attention_scratch(n, n, d, c.heads));
        let (gathered, rest) = rest.split_at_mut(nd);
        let hidden = &mut rest[..n * c.ffn];
        self.embed(ids, x);
        if let Some(norm) = &self.embed_norm {
            norm.forward(cx, x, n, h);
            x.copy_from_slice(h);
        }
        let bert = c.arch == TextArch::Bert;
        for layer in &self.layers {
            // attention input: x (post-LN) or LN₁(x) (pre-LN)
            let input: &[f32] = if bert {
                x
            } else {
                layer.norm1.forward(cx, x, n, h);
                h
            };
            layer.q.forward(cx, input, n, q, false);
            layer.k.forward(cx, input, n, k, false);
            layer.v.forward(cx, input, n, v, false);
            // BERT masks padding keys; the bias sits in the FFN buffer, free until the FFN
            let key_bias = &mut hidden[..n];
            for (j, b) in key_bias.iter_mut().enumerate() {
                *b = if bert && j >= valid { f32::NEG_INFINITY } else { 0.0 };
            }
            let key_bias = &*key_bias;
            attend(cx, q, k, v, n, n, d, c.heads, Some(key_bias), !bert, att, gathered);
            if bert {
                // x ← LN₁(x + O·attn)
                layer.o.forward(cx, gathered, n, x, true);
                layer.norm1.forward(cx, x, n, h);
                x.copy_from_slice(h);
                // x ← LN₂(x + FFN(x))
                layer.ff0.forward(cx, x, n, hidden, false);
                gelu(hidden);
                layer.ff2.forward(cx, hidden, n, x, true);
                layer.norm2.forward(cx, x, n, h);
                x.copy_from_slice(h);
            } else {
                layer.o.forward(cx, gathered, n, x, true);
                layer.norm2.forward(cx, x, n, h);
                layer.ff0.forward(cx, h, n, hidden, false);
                quick_gelu(hidden);
                layer.ff2.forward(cx, hidden, n, x, true);
            }
        }
        match &self.final_norm {
            Some(norm) => norm.forward(cx, x, n, out),
            None => out.copy_from_slice(x),
        }
        Ok(())
    }

    /// The ids within the vocabulary and the model's positions, the buffers long enough.
    fn check_input(&self, ids: &[u32], valid: usize, ws: &[f32], out: &[f32]) -> Result<(), Error> {
        let c = &self.config;
        let (n, d) = (ids.len(), c.width);
        if n == 0 || valid == 0 {
            return Err(Error::Context { reason: "the text has no tokens" });
        }
        if n > c.max_positions {
            return Err(Error::ExceedsPlan { what: "text tokens", requested: n, planned: c.max_positions });
        }
        if ws.len() < c.workspace(n) {
            return Err(Error::BufferLength {
                what: "text encoder workspace",
                expected: c.workspace(n),
                found: ws.len(),
            });
        }
        check_len("text features", n * d, out.len())?;
        if ids.iter().any(|&t| t as usize >= c.vocab) {
            return Err(Error::Request { field: "text token ids", reason: "an id lies beyond the vocabulary" });
        }
        Ok(())
    }

    /// `x` `[tokens, width]` ← token embedding + position embedding (+ BERT's type 0).
    fn embed(&self, ids: &[u32], x: &mut [f32]) {
        let d = self.config.width;
        for (i, (&t, row)) in ids.iter().zip(x.chunks_exact_mut(d)).enumerate() {
            let tok = &self.token_embedding[t as usize * d..(t as usize + 1) * d];
            let pos = &self.position_embedding[i * d..(i + 1) * d];
            for j in 0..d {
                row[j] = tok[j] + pos[j];
            }
            if let Some(types) = self.type_embedding {
                row.iter_mut().zip(&types[..d]).for_each(|(r, t)| *r += t);
            }
        }
    }
}
