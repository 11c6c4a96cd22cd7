//! How a [`Plan`] is sized: from the U-Net's own stage list (`unet::layout`), so the memory
//! follows the same order of levels and blocks as loading and the forward.

use super::regions::{Plan, Regions};
use crate::config::{Conditioning, Config, MAX_LEVELS};
use crate::error::Error;
use crate::unet::blocks::ResBlock;
use crate::unet::cross_modal::CrossModalBlock;
use crate::unet::layout::{frames_of, stages, Stage, StageKind, MAX_BLOCKS};

impl Plan {
    /// Plan one denoiser call for up to `max_frames` frames (rounded down to the U-Net's
    /// frame multiple) and `max_tokens` context tokens (ignored without conditioning), batch 1.
    pub fn new(config: &Config, max_frames: usize, max_tokens: usize) -> Result<Plan, Error> {
        Plan::build(config, max_frames, max_tokens, 1, false)
    }

    /// Plan a whole sampling run (the denoiser plus the sampler's buffers); `guided` reserves
    /// the null-context slot of classifier-free guidance and runs both passes as one batch of 2.
    pub fn sampling(config: &Config, max_frames: usize, max_tokens: usize, guided: bool) -> Result<Plan, Error> {
        let guided = guided && config.conditioning.kind != Conditioning::None;
        Plan::build(config, max_frames, max_tokens, if guided { 2 } else { 1 }, true)
    }

    /// The plan of a generator over `window` frames: a whole sampling run with as many tokens
    /// as the window's condition has, and the frame-time tables (written once per generator,
    /// not by every block on every step).
    pub fn generation(config: &Config, window: usize, guided: bool) -> Result<Plan, Error> {
        Plan::sampling(config, window, config.tokens_for(window), guided)?.with_frame_tables()
    }

    /// `batch` items per denoiser call (each with its own timestep and context slot; as many
    /// slots as items).
    pub fn build(
        config: &Config,
        max_frames: usize,
        max_tokens: usize,
        batch: usize,
        sampling: bool,
    ) -> Result<Plan, Error> {
        config.validate()?;
        let m = config.frame_multiple();
        let n = max_frames / m * m;
        if n == 0 {
            return Err(Error::Frames { frames: max_frames, multiple: m });
        }
        if batch == 0 || batch > 2 {
            return Err(Error::Request { field: "batch", reason: "a plan holds 1 or 2 items (guidance) per call" });
        }
        let conditioned = config.conditioning.kind != Conditioning::None;
        let tokens = if conditioned { max_tokens } else { 0 };
        if conditioned && tokens == 0 {
            return Err(Error::Context { reason: "a conditioned model needs max_tokens ≥ 1" });
        }
        let too_big =
            Error::ExceedsPlan { what: "floats of workspace", requested: usize::MAX, planned: isize::MAX as usize };
        let mul = |a: usize, b: usize| a.checked_mul(b).ok_or(too_big.clone());
        let slots = if conditioned { batch } else { 1 };
        let stages = stages(config);

        let Sizes { kv_offsets, kv_slot, scratch, act, skips, skip_offsets } =
            stage_sizes(config, &stages, n, tokens, conditioned)?;
        // every item of a batch has its own scratch (items run side by side)
        let scratch_item = scratch;
        let mut scratch = mul(batch, scratch_item)?;
        // the final block: concat(x, skip of level 0) when the config has it
        let final_in = if config.level0_skip { 2 * config.dim } else { config.dim };
        let act = act.max(mul(n, final_in)?);
        // set_context: c and the text hidden layer; the null context: one zero row, its hidden
        // row and its embedding, then c broadcast
        let (cd, id) = (config.conditioning.context_dim, config.conditioning.input_dim);
        scratch = scratch.max(match config.conditioning.kind {
            Conditioning::None => 0,
            Conditioning::Audio => mul(tokens, cd)?.max(id + cd + mul(tokens, cd)?),
            Conditioning::Text => mul(2 * tokens, cd)?.max(id + 2 * cd + mul(tokens, cd)?),
        });
        let max_width = (0..config.levels()).map(|l| config.width(l)).max().unwrap_or(0);
        // per item: sinusoid [dim], hidden [4·dim], temb [dim], Mish(temb) [dim]; then each
        // item's ResBlock time projection [max width]
        let temb = batch * (7 * config.dim + max_width);
        let motion = mul(n, config.channels)?;
        // the sampler: the batch's input x (guided: x twice), its output, and a noise draw
        let sampler = if sampling { mul(2 * batch + 1, motion)? } else { 0 };
        let regions = Regions {
            kv: mul(slots, kv_slot)?,
            kv_slot,
            kv_offsets,
            bias: slots * tokens,
            temb,
            skips: mul(batch, skips)?,
            skip_item: skips,
            skip_offsets,
            act: mul(batch, act)?,
            scratch,
            scratch_item,
            tproj_item: max_width,
            sampler,
            frame_time: 0,
            frame_time_offsets: heapless::Vec::new(),
        };
        let floats =
            [regions.kv, regions.bias, regions.temb, regions.skips, regions.act, regions.act, scratch, sampler]
                .iter()
                .try_fold(0usize, |a, &b| a.checked_add(b))
                .ok_or(too_big)?;
        Ok(Plan { config: config.clone(), max_frames: n, max_tokens: tokens, batch, slots, floats, regions })
    }
}

impl Plan {
    /// This plan with a region for the cross-modal blocks' frame-time tables (one per stage,
    /// `[max_frames >> level, width]`), which [`crate::plan::Workspace::new`] then writes once instead
    /// of every block computing its table on every call (libm sines and cosines: 2.4 % of a
    /// `small` step's instructions, on one thread). The same bits either way; more memory
    /// (+9.6 % for the no_std profile's generation), so a choice: the runtime's generator takes
    /// it, the fixed-buffer profile does not.
    pub fn with_frame_tables(mut self) -> Result<Plan, Error> {
        let too_big =
            Error::ExceedsPlan { what: "floats of workspace", requested: usize::MAX, planned: isize::MAX as usize };
        let (mut total, mut offsets) = (0usize, heapless::Vec::<usize, MAX_BLOCKS>::new());
        let stages = stages(&self.config);
        for (i, s) in stages.iter().enumerate() {
            // a stage at the level and width of an earlier one (the middle and the deepest
            // down stage) shares its table
            let at = match stages[..i].iter().find(|e| (e.level, e.width) == (s.level, s.width)) {
                Some(e) => offsets[e.first_block],
                None => {
                    let rows = frames_of(s, self.max_frames).0;
                    let at = total;
                    total = rows.checked_mul(s.width).and_then(|t| t.checked_add(total)).ok_or(too_big.clone())?;
                    at
                }
            };
            for _ in 0..s.blocks {
                let _ = offsets.push(at);
            }
        }
        let extra = total - self.regions.frame_time;
        self.floats = self.floats.checked_add(extra).ok_or(too_big)?;
        self.regions.frame_time = total;
        self.regions.frame_time_offsets = offsets;
        Ok(self)
    }
}

/// What the stages need of one item, at most `n` frames and `tokens` context tokens.
struct Sizes {
    /// Each block's keys and values within a context slot, and a slot's floats.
    kv_offsets: heapless::Vec<usize, MAX_BLOCKS>,
    kv_slot: usize,
    /// The largest scratch of any block, the largest activation, and the skips kept.
    scratch: usize,
    act: usize,
    skips: usize,
    skip_offsets: heapless::Vec<usize, MAX_LEVELS>,
}

/// The keys and values of every block (once per context slot), the scratch and activations
/// the stages need, and where each level's skip is kept.
fn stage_sizes(config: &Config, stages: &[Stage], n: usize, tokens: usize, conditioned: bool) -> Result<Sizes, Error> {
    let too_big =
        Error::ExceedsPlan { what: "floats of workspace", requested: usize::MAX, planned: isize::MAX as usize };
    let mul = |a: usize, b: usize| a.checked_mul(b).ok_or(too_big.clone());
    let (heads, ffn) = (config.heads, config.ffn_mult);
    let mut kv_offsets = heapless::Vec::new();
    let mut kv_slot = 0usize;
    let mut scratch = 0usize;
    let mut act = mul(n, config.dim.max(config.channels))?;
    let mut skips = 0usize;
    let mut skip_offsets: heapless::Vec<usize, MAX_LEVELS> = heapless::Vec::new();
    for _ in 0..config.levels() {
        let _ = skip_offsets.push(0);
    }
    for s in stages {
        let (here, out) = frames_of(s, n);
        let d = s.width;
        for _ in 0..s.blocks {
            let _ = kv_offsets.push(kv_slot);
            if conditioned {
                kv_slot += mul(mul(2, tokens)?, d)?;
            }
            let keys = if conditioned { tokens } else { here };
            scratch = scratch.max(CrossModalBlock::scratch(here, keys, d, heads, ffn, !conditioned));
        }
        scratch = scratch.max(ResBlock::scratch(here, d));
        act = act.max(mul(here, s.input)?).max(mul(here, d)?).max(mul(out, d)?);
        if s.kind == StageKind::Down && s.skip {
            skip_offsets[s.level] = skips;
            skips += mul(here, d)?;
        }
    }
    Ok(Sizes { kv_offsets, kv_slot, scratch, act, skips, skip_offsets })
}
