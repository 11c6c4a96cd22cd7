//! The [`Workspace`]: a caller's buffer carved into the regions a [`Plan`] lays out.

use super::regions::Plan;
use crate::error::Error;
use crate::unet::layout::stages;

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
        let stages = stages(&plan.config);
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
