//! The memory plan: exactly how many `f32` one denoiser needs for (config, frames, tokens),
//! and the [`Workspace`] that carves a caller's buffer into the regions the U-Net uses.

use crate::config::{Conditioning, Config, MAX_LEVELS};
use crate::error::Error;
use crate::unet::cross_modal::cross_modal_scratch;

/// Cross-modal blocks of the deepest U-Net: 2 per down level, 1 in the middle, 2 per up level.
pub const MAX_BLOCKS: usize = 4 * MAX_LEVELS - 1;

/// `(level, width)` of every cross-modal block in forward order: down levels `l` (width d_l,
/// twice), the middle (d_{L−1}), then up levels `l = L−1 … 1` (width d_{l−1}, twice).
pub fn blocks(cfg: &Config) -> heapless::Vec<(usize, usize), MAX_BLOCKS> {
    let mut v = heapless::Vec::new();
    let levels = cfg.levels();
    for l in 0..levels {
        let _ = v.push((l, cfg.width(l)));
        let _ = v.push((l, cfg.width(l)));
    }
    let _ = v.push((levels - 1, cfg.width(levels - 1)));
    for l in (1..levels).rev() {
        let _ = v.push((l, cfg.width(l - 1)));
        let _ = v.push((l, cfg.width(l - 1)));
    }
    v
}

/// Region lengths in `f32`, in buffer order.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Regions {
    /// Context keys and values of every block (`[max_tokens, d_b]` each), conditioned models
    /// only, once per context slot.
    pub kv: usize,
    /// Length of one slot's keys and values, and each block's offset inside a slot.
    pub kv_slot: usize,
    pub kv_offsets: heapless::Vec<usize, MAX_BLOCKS>,
    /// Additive key bias `[slots, max_tokens]`: 0 for a token, −∞ for padding.
    pub bias: usize,
    /// sinusoid `[dim]`, hidden `[4·dim]`, temb `[dim]`, Mish(temb) `[dim]`, ResBlock time projection `[max width]`.
    pub temb: usize,
    /// The skips of levels 1 … L−1 (`[n_l, d_l]` each).
    pub skips: usize,
    pub skip_offsets: heapless::Vec<usize, MAX_LEVELS>,
    /// Each of the two ping-pong activation buffers.
    pub act: usize,
    pub scratch: usize,
    /// The sampler's buffers: ε̂, the noise draw, and the unconditional ε̂ when guided (`[max_frames, channels]` each).
    pub sampler: usize,
}

/// How much memory one denoiser needs, and how it is laid out.
#[derive(Clone, Debug, PartialEq)]
pub struct Plan {
    pub config: Config,
    /// The most frames a call may ask for (a multiple of `config.frame_multiple()`).
    pub max_frames: usize,
    /// The most context tokens (0 without conditioning).
    pub max_tokens: usize,
    /// Context slots: 1, or 2 for classifier-free guidance (the second holds the null context).
    pub slots: usize,
    /// Total workspace length in `f32`.
    pub floats: usize,
    pub(crate) regions: Regions,
}

impl Plan {
    /// Plan one denoiser for up to `max_frames` frames (rounded down to the U-Net's frame
    /// multiple) and `max_tokens` context tokens (ignored without conditioning).
    pub fn new(config: &Config, max_frames: usize, max_tokens: usize) -> Result<Plan, Error> {
        Plan::build(config, max_frames, max_tokens, false, false)
    }

    /// Plan a whole sampling run (the denoiser plus the sampler's buffers); `guided` reserves
    /// the second context slot and ε̂ buffer of classifier-free guidance.
    pub fn sampling(config: &Config, max_frames: usize, max_tokens: usize, guided: bool) -> Result<Plan, Error> {
        Plan::build(config, max_frames, max_tokens, true, guided)
    }

    fn build(
        config: &Config,
        max_frames: usize,
        max_tokens: usize,
        sampling: bool,
        guided: bool,
    ) -> Result<Plan, Error> {
        config.validate()?;
        let m = config.frame_multiple();
        let n = max_frames / m * m;
        if n == 0 {
            return Err(Error::Frames { frames: max_frames, multiple: m });
        }
        let conditioned = config.conditioning.kind != Conditioning::None;
        let tokens = if conditioned { max_tokens } else { 0 };
        if conditioned && tokens == 0 {
            return Err(Error::Context { reason: "a conditioned model needs max_tokens ≥ 1" });
        }
        let levels = config.levels();
        let frames = |l: usize| n >> l;
        let max_width = (0..levels).map(|l| config.width(l)).max().unwrap_or(0);
        let (heads, ffn) = (config.heads, config.ffn_mult);

        let slots = if conditioned && guided { 2 } else { 1 };
        let mut kv_offsets = heapless::Vec::new();
        let mut kv = 0;
        let mut scratch = 0;
        for (l, d) in blocks(config) {
            let _ = kv_offsets.push(kv);
            if conditioned {
                kv += 2 * tokens * d;
            }
            let keys = if conditioned { tokens } else { frames(l) };
            scratch = scratch.max(cross_modal_scratch(frames(l), keys, d, heads, ffn, !conditioned));
        }
        // set_context: c and the text hidden layer; the null context: one zero row, its hidden
        // row and its embedding, then c broadcast
        let (cd, id) = (config.conditioning.context_dim, config.conditioning.input_dim);
        scratch = scratch.max(match config.conditioning.kind {
            Conditioning::None => 0,
            Conditioning::Audio => (tokens * cd).max(id + cd + tokens * cd),
            Conditioning::Text => (2 * tokens * cd).max(id + 2 * cd + tokens * cd),
        });

        let mut skip_offsets = heapless::Vec::new();
        let mut skips = 0;
        let mut act = 0;
        for l in 0..levels {
            let (nl, d) = (frames(l), config.width(l));
            let _ = skip_offsets.push(skips);
            if l >= 1 {
                skips += nl * d;
            }
            // down: ResBlock outputs, ResBlock hidden, downsample output
            act = act.max(nl * d);
            scratch = scratch.max(nl * d);
            if l + 1 < levels {
                act = act.max(frames(l + 1) * d);
            }
            if l >= 1 {
                // up: concat input, ResBlock outputs and hidden, upsample output
                let o = config.width(l - 1);
                act = act.max(nl * 2 * d).max(nl * o).max(frames(l - 1) * o);
                scratch = scratch.max(nl * o);
            }
        }
        act = act.max(n * config.dim);
        let temb = 7 * config.dim + max_width;
        let kv_slot = kv;
        let kv = slots * kv_slot;
        let bias = slots * tokens;
        let sampler = if sampling { (if slots == 2 { 3 } else { 2 }) * n * config.channels } else { 0 };
        let floats = kv + bias + temb + skips + 2 * act + scratch + sampler;
        let regions = Regions { kv, kv_slot, kv_offsets, bias, temb, skips, skip_offsets, act, scratch, sampler };
        Ok(Plan { config: config.clone(), max_frames: n, max_tokens: tokens, slots, floats, regions })
    }

    /// Workspace size in bytes.
    pub fn bytes(&self) -> usize {
        self.floats * core::mem::size_of::<f32>()
    }
}

/// A caller's buffer, carved by a [`Plan`]. It also holds the prepared context between
/// [`crate::UNet::set_context`] and the denoiser calls of one generation.
pub struct Workspace<'a> {
    pub(crate) plan: Plan,
    pub(crate) buf: &'a mut [f32],
    /// Context tokens prepared in each slot by `set_context` / `set_null_context` (0: none yet).
    pub(crate) tokens: [usize; 2],
}

/// The regions of a workspace, borrowed at once.
pub(crate) struct Parts<'b> {
    pub plan: &'b Plan,
    pub tokens: [usize; 2],
    pub kv: &'b mut [f32],
    pub bias: &'b mut [f32],
    pub temb: &'b mut [f32],
    pub skips: &'b mut [f32],
    pub act0: &'b mut [f32],
    pub act1: &'b mut [f32],
    pub scratch: &'b mut [f32],
}

impl<'a> Workspace<'a> {
    /// Fails with [`Error::BufferLength`] when `buf` is shorter than `plan.floats`.
    pub fn new(plan: Plan, buf: &'a mut [f32]) -> Result<Self, Error> {
        if buf.len() < plan.floats {
            return Err(Error::BufferLength { what: "workspace buffer", expected: plan.floats, found: buf.len() });
        }
        Ok(Workspace { plan, buf, tokens: [0; 2] })
    }

    pub fn plan(&self) -> &Plan {
        &self.plan
    }

    /// The denoiser's regions and the sampler's, borrowed at once.
    pub(crate) fn split(&mut self) -> (Parts<'_>, &mut [f32]) {
        let r = &self.plan.regions;
        let (kv, rest) = self.buf.split_at_mut(r.kv);
        let (bias, rest) = rest.split_at_mut(r.bias);
        let (temb, rest) = rest.split_at_mut(r.temb);
        let (skips, rest) = rest.split_at_mut(r.skips);
        let (act0, rest) = rest.split_at_mut(r.act);
        let (act1, rest) = rest.split_at_mut(r.act);
        let (scratch, rest) = rest.split_at_mut(r.scratch);
        let sampler = &mut rest[..r.sampler];
        (Parts { plan: &self.plan, tokens: self.tokens, kv, bias, temb, skips, act0, act1, scratch }, sampler)
    }
}
