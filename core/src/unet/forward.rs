//! Running the U-Net: preparing the context once per generation, then one denoiser call per
//! diffusion step, all inside the caller's [`Workspace`].

use super::cross_modal::{FrameTime, Keys};
use super::{Level, Resample, UNet};
use crate::compute::Compute;
use crate::config::Conditioning;
use crate::error::{check_finite, check_len, Error, Name};
use crate::nn::{add_sinusoidal, gelu, mish, sinusoidal};
use crate::plan::{Parts, Workspace};
use crate::probe::Probe;
use core::fmt::Write;

/// The conditioning of one generation.
#[derive(Clone, Copy, Debug)]
pub struct Context<'c> {
    /// `[tokens, input_dim]`: log-mel frames (audio) or text-encoder token features (text).
    pub features: &'c [f32],
    pub tokens: usize,
    /// `[tokens]`, true for a real token, false for padding; `None`: all real.
    pub mask: Option<&'c [bool]>,
}

fn probe_name(prefix: &str, a: usize, b: usize) -> Name {
    let mut n = Name::new();
    let _ = write!(n, "{prefix}.{a}.{b}");
    n
}

/// Where a context slot's features come from.
#[derive(Clone, Copy)]
enum Features<'c> {
    Given(&'c [f32]),
    /// The null condition of classifier-free guidance: every token's features are zero.
    Zeros,
}

impl<'w> UNet<'w> {
    fn check_plan(&self, ws: &Workspace) -> Result<(), Error> {
        if ws.plan.config != self.config {
            return Err(Error::Context { reason: "the workspace was planned for another model config" });
        }
        Ok(())
    }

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
        check_finite("context features", ctx.features)?;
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
        let cfg = &self.config;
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
        let kv_offsets = ws.plan.regions.kv_offsets.clone();
        let kv_base = slot * ws.plan.regions.kv_slot;
        let max_tokens = ws.plan.max_tokens;
        let (p, _) = ws.split();
        let bias = &mut p.bias[slot * max_tokens..(slot + 1) * max_tokens];
        for (j, b) in bias[..tokens].iter_mut().enumerate() {
            let real = mask.is_none_or(|m| m[j]);
            *b = if real { 0.0 } else { f32::NEG_INFINITY };
        }
        let cd = cfg.conditioning.context_dim;
        let c = match features {
            Features::Given(f) => {
                let (c, hidden) = p.scratch.split_at_mut(tokens * cd);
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
                let (row_in, rest) = p.scratch.split_at_mut(cfg.conditioning.input_dim);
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
        };
        let audio = cfg.conditioning.kind == Conditioning::Audio;
        let mut b = 0;
        self.for_each_block(|blk| {
            let d = blk.width;
            let at = kv_base + kv_offsets[b];
            let (k, v) = p.kv[at..at + 2 * max_tokens * d].split_at_mut(max_tokens * d);
            blk.to_k.forward(cx, c, tokens, k, false);
            if audio {
                // key j is the mel frame at j / tokens_per_second s, i.e. the motion frame j·fps/rate
                let step = cfg.fps / cfg.conditioning.tokens_per_second;
                for (j, row) in k[..tokens * d].chunks_exact_mut(d).enumerate() {
                    add_sinusoidal(j as f64 * step, cfg.time_embed_base, row);
                }
            }
            blk.to_v.forward(cx, c, tokens, v, false);
            b += 1;
        });
        ws.tokens[slot] = tokens;
        Ok(())
    }

    fn for_each_block(&self, mut f: impl FnMut(&super::CrossModalBlock<'w>)) {
        for lv in &self.downs {
            f(&lv.attn0);
            f(&lv.attn1);
        }
        f(&self.mid_attn);
        for lv in &self.ups {
            f(&lv.attn0);
            f(&lv.attn1);
        }
    }

    /// One denoiser call: `x_t` `[frames, channels]` at timestep `t` → `eps` `[frames, channels]`.
    ///
    /// `frames` must be a positive multiple of `config.frame_multiple()` and at most the plan's
    /// `max_frames`; a conditioned model needs [`UNet::set_context`] first. Allocates nothing.
    pub fn denoise(
        &self,
        cx: &dyn Compute,
        ws: &mut Workspace,
        x_t: &[f32],
        frames: usize,
        t: u32,
        eps: &mut [f32],
        probe: &mut dyn Probe,
    ) -> Result<(), Error> {
        self.check_plan(ws)?;
        self.check_call(ws, x_t, frames, t, eps)?;
        let (parts, _) = ws.split();
        self.denoise_parts(cx, parts, 0, x_t, frames, t, eps, probe)
    }

    /// The checks of [`UNet::denoise`] that do not depend on the context slot.
    pub(crate) fn check_call(
        &self,
        ws: &Workspace,
        x_t: &[f32],
        frames: usize,
        t: u32,
        eps: &[f32],
    ) -> Result<(), Error> {
        let cfg = &self.config;
        let m = cfg.frame_multiple();
        if frames == 0 || !frames.is_multiple_of(m) {
            return Err(Error::Frames { frames, multiple: m });
        }
        if frames > ws.plan.max_frames {
            return Err(Error::ExceedsPlan { what: "frames", requested: frames, planned: ws.plan.max_frames });
        }
        check_len("x_t", frames * cfg.channels, x_t.len())?;
        check_len("eps output", frames * cfg.channels, eps.len())?;
        check_finite("x_t", x_t)?;
        if t >= cfg.diffusion.steps {
            return Err(Error::Timestep { t, steps: cfg.diffusion.steps });
        }
        Ok(())
    }

    /// The denoiser on context slot `slot` over the workspace's denoiser regions, inputs
    /// already checked (the sampler calls this with its own buffers beside them).
    pub(crate) fn denoise_parts(
        &self,
        cx: &dyn Compute,
        parts: Parts,
        slot: usize,
        x_t: &[f32],
        frames: usize,
        t: u32,
        eps: &mut [f32],
        probe: &mut dyn Probe,
    ) -> Result<(), Error> {
        let cfg = &self.config;
        let conditioned = cfg.conditioning.kind != Conditioning::None;
        let tokens = parts.tokens[slot];
        if conditioned && tokens == 0 {
            return Err(Error::Context {
                reason: if slot == 0 {
                    "set_context must be called before denoise"
                } else {
                    "set_null_context must be called before guided sampling"
                },
            });
        }
        let plan = parts.plan;
        let max_tokens = plan.max_tokens;
        let kv_base = slot * plan.regions.kv_slot;
        let kv_offsets = &plan.regions.kv_offsets;
        let skip_offsets = &plan.regions.skip_offsets;
        let Parts { kv, bias, temb, skips, act0, act1, scratch, .. } = parts;
        let (kv, bias) = (&*kv, &bias[slot * max_tokens..slot * max_tokens + tokens]);

        // time embedding: sinusoidal(t) → Linear → Mish → Linear; ResBlocks take Mish(temb)
        let dim = cfg.dim;
        let (sin, rest) = temb.split_at_mut(dim);
        let (hidden, rest) = rest.split_at_mut(4 * dim);
        let (te, rest) = rest.split_at_mut(dim);
        let (mish_te, tproj) = rest.split_at_mut(dim);
        sinusoidal(t as f64, cfg.time_embed_base, sin);
        self.time1.forward(cx, sin, 1, hidden, false);
        mish(hidden);
        self.time2.forward(cx, hidden, 1, te, false);
        probe.layer("time_mlp", te);
        mish_te.copy_from_slice(te);
        mish(mish_te);
        let mish_te = &*mish_te;

        let mut block_index = 0;
        let mut keys = |d: usize| -> Keys<'_> {
            let b = block_index;
            block_index += 1;
            if !conditioned {
                return Keys::SelfAttention;
            }
            let at = kv_base + kv_offsets[b];
            let (k, v) = kv[at..at + 2 * max_tokens * d].split_at(max_tokens * d);
            Keys::Context { k: &k[..tokens * d], v: &v[..tokens * d], tokens, bias }
        };

        let (mut cur, mut nxt) = (act0, act1);
        let mut n = frames;
        let base = cfg.time_embed_base;
        let levels = cfg.levels();
        // down
        for (l, lv) in self.downs.iter().enumerate() {
            let time = FrameTime { stride: 1 << l, base };
            let input: &[f32] = if l == 0 { x_t } else { cur };
            let d = lv.res0.output;
            lv.res0.forward(cx, input, n, mish_te, tproj, scratch, nxt);
            probe.layer(&probe_name("downs", l, 0), &nxt[..n * d]);
            lv.attn0.forward(cx, nxt, n, time, keys(d), scratch);
            probe.layer(&probe_name("downs", l, 1), &nxt[..n * d]);
            lv.res1.forward(cx, nxt, n, mish_te, tproj, scratch, cur);
            probe.layer(&probe_name("downs", l, 2), &cur[..n * d]);
            lv.attn1.forward(cx, cur, n, time, keys(d), scratch);
            probe.layer(&probe_name("downs", l, 3), &cur[..n * d]);
            if l >= 1 {
                skips[skip_offsets[l]..skip_offsets[l] + n * d].copy_from_slice(&cur[..n * d]);
            }
            if let Resample::Down(conv) = &lv.resample {
                conv.forward(cx, cur, n, nxt, false);
                n = conv.output_frames(n);
                probe.layer(&probe_name("downs", l, 4), &nxt[..n * d]);
                core::mem::swap(&mut cur, &mut nxt);
            }
        }
        // middle
        let time = FrameTime { stride: 1 << (levels - 1), base };
        let d = self.mid_block1.output;
        self.mid_block1.forward(cx, cur, n, mish_te, tproj, scratch, nxt);
        probe.layer("mid_block1", &nxt[..n * d]);
        self.mid_attn.forward(cx, nxt, n, time, keys(d), scratch);
        probe.layer("mid_attn", &nxt[..n * d]);
        self.mid_block2.forward(cx, nxt, n, mish_te, tproj, scratch, cur);
        probe.layer("mid_block2", &cur[..n * d]);
        // up: concat(x, skip of level l) → level
        let mut width = d;
        for (u, lv) in self.ups.iter().enumerate() {
            let l = levels - 1 - u;
            let sd = cfg.width(l);
            let skip = &skips[skip_offsets[l]..skip_offsets[l] + n * sd];
            for (i, row) in nxt[..n * (width + sd)].chunks_exact_mut(width + sd).enumerate() {
                row[..width].copy_from_slice(&cur[i * width..(i + 1) * width]);
                row[width..].copy_from_slice(&skip[i * sd..(i + 1) * sd]);
            }
            core::mem::swap(&mut cur, &mut nxt);
            width = self.up_level(cx, lv, u, l, &mut cur, &mut nxt, &mut n, mish_te, tproj, scratch, &mut keys, probe);
        }
        // final: Conv1dBlock(dim, dim) → Conv1d(dim, C, 1)
        self.final_block.forward(cx, cur, n, nxt);
        probe.layer("final_conv.0", &nxt[..n * width]);
        self.final_conv.forward(cx, nxt, n, eps, false);
        probe.layer("final_conv.1", eps);
        Ok(())
    }

    /// One up level on `cur` (the concatenated input); leaves its output in `cur` and
    /// returns its width.
    fn up_level<'a, 'k>(
        &self,
        cx: &dyn Compute,
        lv: &Level<'w>,
        u: usize,
        l: usize,
        cur: &mut &'a mut [f32],
        nxt: &mut &'a mut [f32],
        n: &mut usize,
        mish_te: &[f32],
        tproj: &mut [f32],
        scratch: &mut [f32],
        keys: &mut impl FnMut(usize) -> Keys<'k>,
        probe: &mut dyn Probe,
    ) -> usize {
        let time = FrameTime { stride: 1 << l, base: self.config.time_embed_base };
        let d = lv.res0.output;
        let f = *n;
        lv.res0.forward(cx, cur, f, mish_te, tproj, scratch, nxt);
        probe.layer(&probe_name("ups", u, 0), &nxt[..f * d]);
        lv.attn0.forward(cx, nxt, f, time, keys(d), scratch);
        probe.layer(&probe_name("ups", u, 1), &nxt[..f * d]);
        lv.res1.forward(cx, nxt, f, mish_te, tproj, scratch, cur);
        probe.layer(&probe_name("ups", u, 2), &cur[..f * d]);
        lv.attn1.forward(cx, cur, f, time, keys(d), scratch);
        probe.layer(&probe_name("ups", u, 3), &cur[..f * d]);
        if let Resample::Up(conv) = &lv.resample {
            conv.forward(cx, cur, f, nxt);
            *n = conv.output_frames(f);
            probe.layer(&probe_name("ups", u, 4), &nxt[..*n * d]);
            core::mem::swap(cur, nxt);
        }
        d
    }
}
