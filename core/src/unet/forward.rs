//! Running the U-Net: preparing the context once per generation, then one denoiser call per
//! diffusion step, all inside the caller's [`Workspace`].

use super::cross_modal::{FrameTime, Keys};
use super::layout::{Stage, StageKind};
use super::{stage_prefix, Level, Resample, UNet};
use crate::compute::Compute;
use crate::config::Conditioning;
use crate::error::{check_finite, check_len, join, Error};
use crate::nn::{mish, sinusoidal};
use crate::plan::{Parts, Workspace};
use crate::probe::Probe;

/// One item of a batched denoiser call: its timestep and the context slot its blocks attend
/// to (0, or 1 for the null context of guidance).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Item {
    pub t: u32,
    pub slot: usize,
}

impl<'w> UNet<'w> {
    pub(super) fn check_plan(&self, ws: &Workspace) -> Result<(), Error> {
        if ws.plan.config != self.config {
            return Err(Error::Context { reason: "the workspace was planned for another model config" });
        }
        Ok(())
    }

    /// One denoiser call: `x_t` `[frames, channels]` at timestep `t` → the network output
    /// `[frames, channels]` (ε̂, x̂₀ or v̂, as `config.diffusion.prediction` says).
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
        out: &mut [f32],
        probe: &mut dyn Probe,
    ) -> Result<(), Error> {
        self.denoise_batch(cx, ws, x_t, frames, &[Item { t, slot: 0 }], out, probe)
    }

    /// A batch of denoiser calls over the same frame count: `x` `[batch, frames, channels]`,
    /// item i at `items[i].t` against the context of slot `items[i].slot` → `out`
    /// `[batch, frames, channels]`. At most the plan's `batch` items. Probes see the whole
    /// batch (`[batch, frames, width]`; `time_mlp` `[batch, dim]`).
    pub fn denoise_batch(
        &self,
        cx: &dyn Compute,
        ws: &mut Workspace,
        x: &[f32],
        frames: usize,
        items: &[Item],
        out: &mut [f32],
        probe: &mut dyn Probe,
    ) -> Result<(), Error> {
        self.check_plan(ws)?;
        self.check_frames(ws, frames)?;
        let n = items.len() * frames * self.config.channels;
        check_len("x_t", n, x.len())?;
        check_len("denoiser output", n, out.len())?;
        check_finite("x_t", x)?;
        let (parts, _) = ws.split();
        self.forward(cx, parts, x, frames, items, out, probe)
    }

    /// Frames a call may ask for: a positive multiple of the frame multiple, within the plan.
    pub(crate) fn check_frames(&self, ws: &Workspace, frames: usize) -> Result<(), Error> {
        let m = self.config.frame_multiple();
        if frames == 0 || !frames.is_multiple_of(m) {
            return Err(Error::Frames { frames, multiple: m });
        }
        if frames > ws.plan.max_frames {
            return Err(Error::ExceedsPlan { what: "frames", requested: frames, planned: ws.plan.max_frames });
        }
        Ok(())
    }

    /// The checks of the items: batch within the plan, timesteps in range, contexts prepared.
    fn check_items(&self, parts: &Parts, items: &[Item]) -> Result<(), Error> {
        let plan = parts.plan;
        if items.is_empty() || items.len() > plan.batch {
            return Err(Error::ExceedsPlan { what: "batch items", requested: items.len(), planned: plan.batch });
        }
        let conditioned = self.config.conditioning.kind != Conditioning::None;
        for it in items {
            if it.t >= self.config.diffusion.steps {
                return Err(Error::Timestep { t: it.t, steps: self.config.diffusion.steps });
            }
            if conditioned && (it.slot >= plan.slots || parts.tokens[it.slot] == 0) {
                return Err(Error::Context {
                    reason: if it.slot == 0 {
                        "set_context must be called before denoise"
                    } else {
                        "set_null_context must be called before guided sampling"
                    },
                });
            }
        }
        Ok(())
    }

    /// The denoiser over the workspace's denoiser regions, frames and lengths already checked
    /// (the sampler calls this with its own buffers beside them).
    pub(crate) fn forward(
        &self,
        cx: &dyn Compute,
        parts: Parts,
        x: &[f32],
        frames: usize,
        items: &[Item],
        out: &mut [f32],
        probe: &mut dyn Probe,
    ) -> Result<(), Error> {
        self.check_items(&parts, items)?;
        let cfg = &self.config;
        let conditioned = cfg.conditioning.kind != Conditioning::None;
        let plan = parts.plan;
        let (max_tokens, kv_slot) = (plan.max_tokens, plan.regions.kv_slot);
        let kv_offsets = &plan.regions.kv_offsets;
        let (skip_item, skip_offsets) = (plan.regions.skip_item, &plan.regions.skip_offsets);
        let Parts { kv, bias, temb, skips, act0, act1, scratch, tokens, frame_time, .. } = parts;
        let (kv, bias) = (&*kv, &*bias);
        let b = items.len();

        let (mish_te, tproj) = self.time_embedding(cx, temb, plan.batch, items, probe);

        // keys and values of block `blk` for item `i`
        let keys = |blk: usize, d: usize, i: usize| -> Keys<'_> {
            if !conditioned {
                return Keys::SelfAttention;
            }
            let slot = items[i].slot;
            let t = tokens[slot];
            let at = slot * kv_slot + kv_offsets[blk];
            let (k, v) = kv[at..at + 2 * max_tokens * d].split_at(max_tokens * d);
            let bias = &bias[slot * max_tokens..slot * max_tokens + t];
            Keys::Context { k: &k[..t * d], v: &v[..t * d], tokens: t, bias }
        };
        let (scratch_item, tproj_item) = (plan.regions.scratch_item, plan.regions.tproj_item);
        let frame_time_offsets = &plan.regions.frame_time_offsets[..];
        let base = cfg.time_embed_base;
        let run = Run { cx, items, mish_te, base, frame_time, frame_time_offsets, scratch_item, tproj_item };

        let (mut cur, mut nxt) = (act0, act1);
        let mut n = frames;
        let mut width = cfg.channels;
        for s in &self.stages {
            let p = stage_prefix(s);
            match s.kind {
                StageKind::Down => {
                    let lv = &self.downs[s.index];
                    let input: Option<&[f32]> = if s.index == 0 { Some(x) } else { None };
                    let keep = s.skip.then(|| (&mut *skips, skip_item, skip_offsets[s.level]));
                    n = run.level(lv, s, &p, input, &mut cur, &mut nxt, n, width, tproj, scratch, keep, &keys, probe);
                }
                StageKind::Mid => self.mid(&run, s, cur, nxt, n, width, scratch, tproj, &keys, probe),
                StageKind::Up => {
                    // concat(x, skip of this level) along channels, x first
                    let sd = s.input - width;
                    join_skip(&*cur, &*skips, &mut *nxt, b, n, width, sd, skip_item, skip_offsets[s.level]);
                    core::mem::swap(&mut cur, &mut nxt);
                    let lv = &self.ups[s.index];
                    n = run.level(lv, s, &p, None, &mut cur, &mut nxt, n, s.input, tproj, scratch, None, &keys, probe);
                }
            }
            width = s.width;
        }
        let (skips, skip_item, skip0) = (&*skips, skip_item, skip_offsets[0]);
        self.final_layers(&run, cur, nxt, skips, (skip_item, skip0), n, width, scratch, tproj, out, probe);
        Ok(())
    }

    /// The middle: ResBlock → block → ResBlock at the deepest level, `cur` → `cur`.
    // the buffers are the memory plan's, handed in one by one
    #[allow(clippy::too_many_arguments)]
    fn mid<'k>(
        &self,
        run: &Run,
        s: &Stage,
        cur: &mut [f32],
        nxt: &mut [f32],
        n: usize,
        width: usize,
        scratch: &mut [f32],
        tproj: &mut [f32],
        keys: &(impl Fn(usize, usize, usize) -> Keys<'k> + Sync),
        probe: &mut dyn Probe,
    ) {
        let (cx, b) = (run.cx, run.items.len());
        let d = s.width;
        let time = run.time(s);
        run.per_item(&*cur, &mut *nxt, n * width, n * d, scratch, tproj, |i, x, y, sc, tp| {
            self.mid_block1.forward(cx, x, n, run.temb(i), tp, sc, y)
        });
        probe.layer("mid_block1", &nxt[..b * n * d]);
        run.per_item_mut(&mut *nxt, n * d, scratch, |i, y, sc| {
            self.mid_attn.forward(cx, y, n, time, keys(s.first_block, d, i), sc)
        });
        probe.layer("mid_attn", &nxt[..b * n * d]);
        run.per_item(&*nxt, &mut *cur, n * d, n * d, scratch, tproj, |i, x, y, sc, tp| {
            self.mid_block2.forward(cx, x, n, run.temb(i), tp, sc, y)
        });
        probe.layer("mid_block2", &cur[..b * n * d]);
    }

    /// The time embeddings of every item: sinusoidal(t) → Linear → Mish → Linear (probed as
    /// `time_mlp`); returns Mish(temb), which the ResBlocks take, `[batch, dim]`, and the rest
    /// of `temb` for their time projections.
    fn time_embedding<'t>(
        &self,
        cx: &dyn Compute,
        temb: &'t mut [f32],
        batch: usize,
        items: &[Item],
        probe: &mut dyn Probe,
    ) -> (&'t [f32], &'t mut [f32]) {
        let cfg = &self.config;
        let (dim, b) = (cfg.dim, items.len());
        let (sin, rest) = temb.split_at_mut(batch * dim);
        let (hidden, rest) = rest.split_at_mut(batch * 4 * dim);
        let (te, rest) = rest.split_at_mut(batch * dim);
        let (mish_te, tproj) = rest.split_at_mut(batch * dim);
        for (i, it) in items.iter().enumerate() {
            sinusoidal(it.t as f64, cfg.time_embed_base, &mut sin[i * dim..(i + 1) * dim]);
        }
        self.time1.forward(cx, &sin[..b * dim], b, hidden, false);
        mish(&mut hidden[..b * 4 * dim]);
        self.time2.forward(cx, &hidden[..b * 4 * dim], b, te, false);
        probe.layer("time_mlp", &te[..b * dim]);
        mish_te[..b * dim].copy_from_slice(&te[..b * dim]);
        mish(&mut mish_te[..b * dim]);
        (&mish_te[..b * dim], tproj)
    }

    /// The last layers, from the up path's output in `cur` (`[batch, n, width]`):
    /// [concat(x, skip of level 0) →] Conv1dBlock → Conv1d(dim, C, 1) into `out`.
    // the buffers are the memory plan's, handed in one by one
    #[allow(clippy::too_many_arguments)]
    fn final_layers<'a>(
        &self,
        run: &Run,
        mut cur: &'a mut [f32],
        mut nxt: &'a mut [f32],
        skips: &[f32],
        (skip_item, skip0): (usize, usize),
        n: usize,
        mut width: usize,
        scratch: &mut [f32],
        tproj: &mut [f32],
        out: &mut [f32],
        probe: &mut dyn Probe,
    ) {
        let (cfg, cx, b) = (&self.config, run.cx, run.items.len());
        let dim = cfg.dim;
        if cfg.level0_skip {
            join_skip(&*cur, skips, &mut *nxt, b, n, width, dim, skip_item, skip0);
            core::mem::swap(&mut cur, &mut nxt);
            width += dim;
        }
        run.per_item(&*cur, &mut *nxt, n * width, n * dim, scratch, tproj, |_, x, y, _, _| {
            self.final_block.forward(cx, x, n, y, None)
        });
        probe.layer("final_conv.0", &nxt[..b * n * dim]);
        let c = cfg.channels;
        run.per_item(&*nxt, &mut *out, n * dim, n * c, scratch, tproj, |_, x, y, _, _| {
            self.final_conv.forward(cx, x, n, y, false)
        });
        probe.layer("final_conv.1", &out[..b * n * c]);
    }
}

/// `dst` item i ← concat(`cur` item i `[n, width]`, its kept skip `[n, sd]`) along channels.
fn join_skip(
    cur: &[f32],
    skips: &[f32],
    dst: &mut [f32],
    batch: usize,
    n: usize,
    width: usize,
    sd: usize,
    skip_item: usize,
    offset: usize,
) {
    for i in 0..batch {
        let x = &cur[i * n * width..(i + 1) * n * width];
        let skip = &skips[i * skip_item + offset..i * skip_item + offset + n * sd];
        let d = &mut dst[i * n * (width + sd)..(i + 1) * n * (width + sd)];
        for ((row, xr), sr) in d.chunks_exact_mut(width + sd).zip(x.chunks_exact(width)).zip(skip.chunks_exact(sd)) {
            row[..width].copy_from_slice(xr);
            row[width..].copy_from_slice(sr);
        }
    }
}

/// What every stage of one forward call shares.
struct Run<'r> {
    cx: &'r dyn Compute,
    items: &'r [Item],
    /// Mish(temb) of every item, `[batch, dim]`.
    mish_te: &'r [f32],
    base: f64,
    /// The workspace's frame-time tables and each block's offset among them (none: each
    /// block computes its own).
    frame_time: &'r [f32],
    frame_time_offsets: &'r [usize],
    /// Each item's piece of the scratch and of the time projections.
    scratch_item: usize,
    tproj_item: usize,
}

impl Run<'_> {
    /// The frame-time encoding of stage `s`'s blocks.
    fn time(&self, s: &Stage) -> FrameTime<'_> {
        match self.frame_time_offsets.get(s.first_block) {
            Some(&at) => FrameTime::Table(&self.frame_time[at..]),
            None => FrameTime::Computed { stride: 1 << s.level, base: self.base },
        }
    }

    fn temb(&self, i: usize) -> &[f32] {
        let dim = self.mish_te.len() / self.items.len();
        &self.mish_te[i * dim..(i + 1) * dim]
    }

    /// `f(i, x_i, y_i, scratch_i, tproj_i)` for each item, side by side on the backend
    /// ([`Compute::for_each_item`]): `x`, `y` are `[batch, …]` buffers of `xn` and `yn`
    /// floats per item, and each item has its own scratch and ResBlock time projection.
    fn per_item(
        &self,
        x: &[f32],
        y: &mut [f32],
        xn: usize,
        yn: usize,
        scratch: &mut [f32],
        tproj: &mut [f32],
        f: impl Fn(usize, &[f32], &mut [f32], &mut [f32], &mut [f32]) + Sync,
    ) {
        let bufs = [(y, yn), (scratch, self.scratch_item), (tproj, self.tproj_item)];
        self.cx.for_each_item(self.items.len(), bufs, &|i, [y, sc, tp]| f(i, &x[i * xn..(i + 1) * xn], y, sc, tp));
    }

    /// `f(i, y_i, scratch_i)` for each item, in place, side by side.
    fn per_item_mut(
        &self,
        y: &mut [f32],
        yn: usize,
        scratch: &mut [f32],
        f: impl Fn(usize, &mut [f32], &mut [f32]) + Sync,
    ) {
        let bufs = [(y, yn), (scratch, self.scratch_item), (&mut [][..], 0)];
        self.cx.for_each_item(self.items.len(), bufs, &|i, [y, sc, _]| f(i, y, sc));
    }

    /// One level, down or up: ResBlock → block → ResBlock → block → [keep the skip] →
    /// [resample]. The input is `input` (the motion, at level 0) or `cur`, `[batch, n, in_width]`;
    /// the output is left in `cur`. Returns the frames after resampling.
    // a level's buffers are the caller's (the memory plan's), handed in one by one
    #[allow(clippy::too_many_arguments)]
    fn level<'a, 'k>(
        &self,
        lv: &Level,
        s: &Stage,
        prefix: &str,
        input: Option<&[f32]>,
        cur: &mut &'a mut [f32],
        nxt: &mut &'a mut [f32],
        n: usize,
        in_width: usize,
        tproj: &mut [f32],
        scratch: &mut [f32],
        keep: Option<(&mut [f32], usize, usize)>,
        keys: &(impl Fn(usize, usize, usize) -> Keys<'k> + Sync),
        probe: &mut dyn Probe,
    ) -> usize {
        let (cx, b, d) = (self.cx, self.items.len(), s.width);
        let time = self.time(s);
        let src: &[f32] = match input {
            Some(x) => x,
            None => cur,
        };
        self.per_item(src, nxt, n * in_width, n * d, scratch, tproj, |i, x, y, sc, tp| {
            lv.res0.forward(cx, x, n, self.temb(i), tp, sc, y)
        });
        probe.layer(&join(prefix, 0), &nxt[..b * n * d]);
        self.per_item_mut(nxt, n * d, scratch, |i, y, sc| {
            lv.attn0.forward(cx, y, n, time, keys(s.first_block, d, i), sc)
        });
        probe.layer(&join(prefix, 1), &nxt[..b * n * d]);
        self.per_item(nxt, cur, n * d, n * d, scratch, tproj, |i, x, y, sc, tp| {
            lv.res1.forward(cx, x, n, self.temb(i), tp, sc, y)
        });
        probe.layer(&join(prefix, 2), &cur[..b * n * d]);
        self.per_item_mut(cur, n * d, scratch, |i, y, sc| {
            lv.attn1.forward(cx, y, n, time, keys(s.first_block + 1, d, i), sc)
        });
        probe.layer(&join(prefix, 3), &cur[..b * n * d]);
        if let Some((skips, item, offset)) = keep {
            for i in 0..b {
                skips[i * item + offset..i * item + offset + n * d].copy_from_slice(&cur[i * n * d..(i + 1) * n * d]);
            }
        }
        let out_n = match &lv.resample {
            Resample::None => return n,
            Resample::Down(conv) => {
                let m = conv.output_frames(n);
                self.per_item(cur, nxt, n * d, m * d, scratch, tproj, |_, x, y, _, _| conv.forward(cx, x, n, y, false));
                m
            }
            Resample::Up(conv) => {
                let m = conv.output_frames(n);
                self.per_item(cur, nxt, n * d, m * d, scratch, tproj, |_, x, y, _, _| conv.forward(cx, x, n, y));
                m
            }
        };
        probe.layer(&join(prefix, 4), &nxt[..b * out_n * d]);
        core::mem::swap(cur, nxt);
        out_n
    }
}
