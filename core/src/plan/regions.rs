//! What a plan is: the regions of a workspace and their lengths in `f32`.

use crate::config::{Config, MAX_LEVELS};
use crate::unet::layout::MAX_BLOCKS;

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
