//! The context of a generation, prepared once: the condition's features (or the null
//! condition's zeros) embedded, and every cross-modal block's keys and values computed into the
//! workspace's slot for the denoiser calls to attend to.

use super::{ContextEmbed, UNet};
use crate::compute::Compute;
use crate::config::Conditioning;
use crate::error::{check_bounded, check_len, Error};
use crate::nn::{add_sinusoidal, gelu};
use crate::plan::Workspace;
use crate::probe::Probe;

/// The largest magnitude a context feature may have. Text-encoder features are O(1) and
/// log-mel values lie within about ±30; far larger values overflow the attention's scores.
pub const MAX_FEATURE: f32 = 1e4;

/// The conditioning of one generation.
#[derive(Clone, Copy, Debug)]
pub struct Context<'c> {
    /// `[tokens, input_dim]`: log-mel frames (audio) or text-encoder token features (text).
    pub features: &'c [f32],
    pub tokens: usize,
    /// `[tokens]`, true for a real token, false for padding; `None`: all real.
    pub mask: Option<&'c [bool]>,
}

/// Where a context slot's features come from.
#[derive(Clone, Copy)]
enum Features<'c> {
    Given(&'c [f32]),
    /// The null condition of classifier-free guidance: every token's features are zero.
    Zeros,
}

impl UNet<'_> {
    /// Embed the context and compute every block's keys and values once, for all the
    /// denoiser calls of a generation. A model without conditioning takes `None` only.
    pub fn set_context(
        &self,
        cx: &dyn Compute,
        ws: &mut Workspace,
        context: Option<Context>,
        probe: &mut dyn Probe,
    ) -> Result<(), Error> {
        self.check_plan(ws)?;
        ws.tokens[0] = 0;
        let cfg = &self.config;
        let ctx = match (&self.context, context) {
            (None, None) => return Ok(()),
            (None, Some(_)) => {
                return Err(Error::Context { reason: "this model has no conditioning; pass no context" })
            }
            (Some(_), None) => {
                return Err(Error::Context { reason: "this model is conditioned; a context is required" })
            }
            (Some(_), Some(c)) => c,
        };
        check_len("context features", ctx.tokens * cfg.conditioning.input_dim, ctx.features.len())?;
        check_bounded("context features", ctx.features, MAX_FEATURE)?;
        self.prepare_slot(cx, ws, 0, ctx.tokens, Features::Given(ctx.features), ctx.mask, probe)
    }

    /// Prepare the second slot with the null condition of classifier-free guidance: `tokens`
    /// tokens of zero features, with the same padding `mask` as the real context. Needs a
    /// plan made by [`crate::Plan::sampling`] with guidance.
    pub fn set_null_context(
        &self,
        cx: &dyn Compute,
        ws: &mut Workspace,
        tokens: usize,
        mask: Option<&[bool]>,
    ) -> Result<(), Error> {
        self.check_plan(ws)?;
        ws.tokens[1] = 0;
        if self.context.is_none() {
            return Err(Error::Context { reason: "guidance needs a conditioned model" });
        }
        if ws.plan.slots < 2 {
            return Err(Error::Context { reason: "the workspace was planned without guidance (no null-context slot)" });
        }
        self.prepare_slot(cx, ws, 1, tokens, Features::Zeros, mask, &mut crate::probe::NoProbe)
    }

    fn prepare_slot(
        &self,
        cx: &dyn Compute,
        ws: &mut Workspace,
        slot: usize,
        tokens: usize,
        features: Features,
        mask: Option<&[bool]>,
        probe: &mut dyn Probe,
    ) -> Result<(), Error> {
        let Some(embed) = &self.context else {
            return Err(Error::Context { reason: "this model has no conditioning" });
        };
        if tokens == 0 {
            return Err(Error::Context { reason: "the context has no tokens" });
        }
        if tokens > ws.plan.max_tokens {
            return Err(Error::ExceedsPlan { what: "context tokens", requested: tokens, planned: ws.plan.max_tokens });
        }
        if let Some(mask) = mask {
            check_len("context mask", tokens, mask.len())?;
            if !mask.iter().any(|&m| m) {
                return Err(Error::Context { reason: "every context token is masked as padding" });
            }
        }
        let (kv_base, max_tokens) = (slot * ws.plan.regions.kv_slot, ws.plan.max_tokens);
        let (p, _) = ws.split();
        let bias = &mut p.bias[slot * max_tokens..(slot + 1) * max_tokens];
        for (j, b) in bias[..tokens].iter_mut().enumerate() {
            let real = mask.is_none_or(|m| m[j]);
            *b = if real { 0.0 } else { f32::NEG_INFINITY };
        }
        let c = self.embed_context(cx, embed, features, tokens, p.scratch, probe);
        self.keys_values(cx, c, tokens, &mut p.kv[kv_base..], &p.plan.regions.kv_offsets, max_tokens);
        ws.tokens[slot] = tokens;
        Ok(())
    }

    /// The context's features (or the null condition's zeros) through the context embedding,
    /// `[tokens, context_dim]`, in `scratch`.
    fn embed_context<'s>(
        &self,
        cx: &dyn Compute,
        embed: &ContextEmbed,
        features: Features,
        tokens: usize,
        scratch: &'s mut [f32],
        probe: &mut dyn Probe,
    ) -> &'s [f32] {
        let cfg = &self.config;
        let cd = cfg.conditioning.context_dim;
        match features {
            Features::Given(f) => {
                let (c, hidden) = scratch.split_at_mut(tokens * cd);
                match embed.second {
                    None => embed.first.forward(cx, f, tokens, c, false),
                    Some(second) => {
                        let hidden = &mut hidden[..tokens * cd];
                        embed.first.forward(cx, f, tokens, hidden, false);
                        gelu(hidden);
                        second.forward(cx, hidden, tokens, c, false);
                    }
                }
                probe.layer("context_embed", c);
                &*c
            }
            Features::Zeros => {
                // every token embeds the same zero row: compute it once, then broadcast
                let (row_in, rest) = scratch.split_at_mut(cfg.conditioning.input_dim);
                let (hidden, rest) = rest.split_at_mut(cd);
                let (row, c) = rest.split_at_mut(cd);
                row_in.fill(0.0);
                match embed.second {
                    None => embed.first.forward(cx, row_in, 1, row, false),
                    Some(second) => {
                        embed.first.forward(cx, row_in, 1, hidden, false);
                        gelu(hidden);
                        second.forward(cx, hidden, 1, row, false);
                    }
                }
                let c = &mut c[..tokens * cd];
                for r in c.chunks_exact_mut(cd) {
                    r.copy_from_slice(row);
                }
                &*c
            }
        }
    }

    /// Every cross-modal block's keys and values of the embedded context `c`, into the slot's
    /// `kv` (the blocks' pieces at `kv_offsets`, each `max_tokens` rows long); audio keys
    /// carry the time of their mel frame.
    fn keys_values(
        &self,
        cx: &dyn Compute,
        c: &[f32],
        tokens: usize,
        kv: &mut [f32],
        kv_offsets: &[usize],
        max_tokens: usize,
    ) {
        let cfg = &self.config;
        let audio = cfg.conditioning.kind == Conditioning::Audio;
        for s in &self.stages {
            let (blocks, count) = self.stage_blocks(s);
            for (j, blk) in blocks[..count].iter().enumerate() {
                let d = blk.width;
                let at = kv_offsets[s.first_block + j];
                let (k, v) = kv[at..at + 2 * max_tokens * d].split_at_mut(max_tokens * d);
                blk.to_k.forward(cx, c, tokens, k, false);
                if audio {
                    // key j is the mel frame at j / tokens_per_second s
                    for (j, row) in k[..tokens * d].chunks_exact_mut(d).enumerate() {
                        add_sinusoidal(cfg.token_frame(j), cfg.time_embed_base, row);
                    }
                }
                blk.to_v.forward(cx, c, tokens, v, false);
            }
        }
    }
}
