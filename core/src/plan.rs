//! The memory plan: exactly how many `f32` one denoiser needs for (config, frames, tokens,
//! batch), and the [`Workspace`] that carves a caller's buffer into the regions the U-Net
//! uses. The sizes come from the U-Net's own layout (`unet::layout`, `Plan::new`).

use crate::config::{Config, MAX_LEVELS};
use crate::error::Error;

/// Cross-modal blocks of the deepest U-Net: 2 per down level, 1 in the middle, 2 per up level.
pub const MAX_BLOCKS: usize = 4 * MAX_LEVELS - 1;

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
    /// Per item: sinusoid `[dim]`, hidden `[4·dim]`, temb `[dim]`, Mish(temb) `[dim]`; then
    /// each item's ResBlock time projection (`tproj_item` = the widest level).
    pub temb: usize,
    pub tproj_item: usize,
    /// The kept skips (`[n_l, d_l]` each) of every item; one item's length and each level's
    /// offset inside it.
    pub skips: usize,
    pub skip_item: usize,
    pub skip_offsets: heapless::Vec<usize, MAX_LEVELS>,
    /// Each of the two ping-pong activation buffers (the whole batch).
    pub act: usize,
    /// Every item's scratch (`scratch_item` each; `set_context` uses the whole region).
    pub scratch: usize,
    pub scratch_item: usize,
    /// The sampler's buffers: the batch input, the batch output and a noise draw
    /// (`[max_frames, channels]` each per item).
    pub sampler: usize,
    /// The frame-time encodings the cross-modal blocks add to their queries (and
    /// self-attention keys), one table per stage (`[max_frames >> level, width]`), written
    /// once by [`Workspace::new`]; each block's table offset inside the region (0 and none
    /// unless [`Plan::with_frame_tables`]).
    pub frame_time: usize,
    pub frame_time_offsets: heapless::Vec<usize, MAX_BLOCKS>,
}

/// How much memory one denoiser needs, and how it is laid out.
#[derive(Clone, Debug, PartialEq)]
pub struct Plan {
    pub config: Config,
    /// The most frames a call may ask for (a multiple of `config.frame_multiple()`).
    pub max_frames: usize,
    /// The most context tokens (0 without conditioning).
    pub max_tokens: usize,
    /// Items per denoiser call: 1, or 2 for classifier-free guidance (conditional and null).
    pub batch: usize,
    /// Context slots: one per item of a conditioned model (the second holds the null context).
    pub slots: usize,
    /// Total workspace length in `f32`.
    pub floats: usize,
    pub(crate) regions: Regions,
}

impl Plan {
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
    pub frame_time: &'b [f32],
}

impl<'a> Workspace<'a> {
    /// Fails with [`Error::BufferLength`] when `buf` is shorter than `plan.floats`. Writes the
    /// frame-time tables when the plan has them (the only part of the buffer kept from here on).
    pub fn new(plan: Plan, buf: &'a mut [f32]) -> Result<Self, Error> {
        if buf.len() < plan.floats {
            return Err(Error::BufferLength { what: "workspace buffer", expected: plan.floats, found: buf.len() });
        }
        let r = &plan.regions;
        let Some(at) = plan.floats.checked_sub(r.frame_time) else {
            return Err(Error::BufferLength { what: "workspace plan", expected: r.frame_time, found: plan.floats });
        };
        let tables = &mut buf[at..plan.floats];
        let stages = crate::unet::layout::stages(&plan.config);
        for (i, s) in stages.iter().enumerate().filter(|_| r.frame_time > 0) {
            let rows = plan.max_frames >> s.level;
            let off = r.frame_time_offsets[s.first_block];
            if stages[..i].iter().any(|e| r.frame_time_offsets[e.first_block] == off) {
                continue; // a shared table, written for the earlier stage
            }
            let table = &mut tables[off..off + rows * s.width];
            table.fill(0.0);
            crate::nn::add_sinusoidal_rows(1 << s.level, plan.config.time_embed_base, s.width, table, None);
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
        let (sampler, rest) = rest.split_at_mut(r.sampler);
        let frame_time = &rest[..r.frame_time];
        (
            Parts { plan: &self.plan, tokens: self.tokens, kv, bias, temb, skips, act0, act1, scratch, frame_time },
            sampler,
        )
    }
}
