//! The 1D U-Net denoiser f(x_t, t, c) → ε̂ of `docs/MODEL.md` (the temporal U-Net of Diffuser
//! with a cross-modal transformer block after every ResBlock).

pub mod blocks;
pub mod cross_modal;
mod forward;

use crate::config::{Conditioning, Config, MAX_LEVELS};
use crate::error::{Error, Name};
use crate::nn::{join, Conv1d, ConvTranspose1d, Linear};
use crate::tensor::{Role, SpecRecorder, WeightSource};
use blocks::{BlockShape, Conv1dBlock, ResBlock};
use core::fmt::Write;
use cross_modal::CrossModalBlock;

pub use forward::Context;

/// Between levels: a stride-2 Conv1d (down), a stride-2 ConvTranspose1d (up), or nothing.
#[derive(Clone, Copy, Debug)]
pub enum Resample<'w> {
    None,
    Down(Conv1d<'w>),
    Up(ConvTranspose1d<'w>),
}

/// One U-Net level: ResBlock → block → ResBlock → block → resample (`downs.l.*`, `ups.u.*`).
#[derive(Clone, Copy, Debug)]
pub struct Level<'w> {
    pub res0: ResBlock<'w>,
    pub attn0: CrossModalBlock<'w>,
    pub res1: ResBlock<'w>,
    pub attn1: CrossModalBlock<'w>,
    pub resample: Resample<'w>,
}

/// The context projection: `Linear` (audio) or `Linear → GELU → Linear` (text).
#[derive(Clone, Copy, Debug)]
pub struct ContextEmbed<'w> {
    pub first: Linear<'w>,
    pub second: Option<Linear<'w>>,
}

/// The denoiser, its weights borrowed for `'w`.
#[derive(Clone, Debug)]
pub struct UNet<'w> {
    pub config: Config,
    pub time1: Linear<'w>,
    pub time2: Linear<'w>,
    pub context: Option<ContextEmbed<'w>>,
    pub downs: heapless::Vec<Level<'w>, MAX_LEVELS>,
    pub mid_block1: ResBlock<'w>,
    pub mid_attn: CrossModalBlock<'w>,
    pub mid_block2: ResBlock<'w>,
    pub ups: heapless::Vec<Level<'w>, MAX_LEVELS>,
    pub final_block: Conv1dBlock<'w>,
    pub final_conv: Conv1d<'w>,
}

fn block<'w>(
    src: &mut impl WeightSource<'w>,
    cfg: &Config,
    prefix: &str,
    d: usize,
) -> Result<CrossModalBlock<'w>, Error> {
    CrossModalBlock::load(src, prefix, d, cfg.kv_input_dim(d), cfg.heads, cfg.ffn_mult, cfg.norm_eps)
}

fn indexed(prefix: &str, a: usize, b: usize) -> Name {
    let mut n = Name::new();
    let _ = write!(n, "{prefix}.{a}.{b}");
    n
}

impl<'w> UNet<'w> {
    /// Take every tensor the config implies from `src`, checking each shape. The first
    /// missing or mis-shaped tensor is the error.
    pub fn load(config: &Config, src: &mut impl WeightSource<'w>) -> Result<Self, Error> {
        config.validate()?;
        let cfg = config;
        let dim = cfg.dim;
        let shape = BlockShape { kernel: cfg.kernel, groups: cfg.groups, eps: cfg.norm_eps, temb: dim };
        let time1 = Linear::load(src, "time_mlp.1", dim, 4 * dim, true)?;
        let time2 = Linear::load(src, "time_mlp.3", 4 * dim, dim, true)?;
        let context = match cfg.conditioning.kind {
            Conditioning::None => None,
            Conditioning::Audio => Some(ContextEmbed {
                first: Linear::load(
                    src,
                    "context_embed.0",
                    cfg.conditioning.input_dim,
                    cfg.conditioning.context_dim,
                    true,
                )?,
                second: None,
            }),
            Conditioning::Text => Some(ContextEmbed {
                first: Linear::load(
                    src,
                    "context_embed.0",
                    cfg.conditioning.input_dim,
                    cfg.conditioning.context_dim,
                    true,
                )?,
                second: Some(Linear::load(
                    src,
                    "context_embed.2",
                    cfg.conditioning.context_dim,
                    cfg.conditioning.context_dim,
                    true,
                )?),
            }),
        };
        let levels = cfg.levels();
        let mut downs = heapless::Vec::new();
        for l in 0..levels {
            let input = if l == 0 { cfg.channels } else { cfg.width(l - 1) };
            let d = cfg.width(l);
            let resample = if l + 1 < levels {
                Resample::Down(Conv1d::load(src, &join(&indexed("downs", l, 4), "conv"), d, d, 3, 2, 1)?)
            } else {
                Resample::None
            };
            let level = Level {
                res0: ResBlock::load(src, &indexed("downs", l, 0), input, d, shape)?,
                attn0: block(src, cfg, &indexed("downs", l, 1), d)?,
                res1: ResBlock::load(src, &indexed("downs", l, 2), d, d, shape)?,
                attn1: block(src, cfg, &indexed("downs", l, 3), d)?,
                resample,
            };
            let _ = downs.push(level);
        }
        let deep = cfg.width(levels - 1);
        let mid_block1 = ResBlock::load(src, "mid_block1", deep, deep, shape)?;
        let mid_attn = block(src, cfg, "mid_attn", deep)?;
        let mid_block2 = ResBlock::load(src, "mid_block2", deep, deep, shape)?;
        let mut ups = heapless::Vec::new();
        for (u, l) in (1..levels).rev().enumerate() {
            let o = cfg.width(l - 1);
            let level = Level {
                res0: ResBlock::load(src, &indexed("ups", u, 0), 2 * cfg.width(l), o, shape)?,
                attn0: block(src, cfg, &indexed("ups", u, 1), o)?,
                res1: ResBlock::load(src, &indexed("ups", u, 2), o, o, shape)?,
                attn1: block(src, cfg, &indexed("ups", u, 3), o)?,
                resample: Resample::Up(ConvTranspose1d::load(
                    src,
                    &join(&indexed("ups", u, 4), "conv"),
                    o,
                    o,
                    4,
                    2,
                    1,
                )?),
            };
            let _ = ups.push(level);
        }
        let final_block = Conv1dBlock::load(src, "final_conv.0", dim, dim, cfg.kernel, cfg.groups, cfg.norm_eps)?;
        let final_conv = Conv1d::load(src, "final_conv.1", dim, cfg.channels, 1, 1, 0)?;
        Ok(UNet {
            config: cfg.clone(),
            time1,
            time2,
            context,
            downs,
            mid_block1,
            mid_attn,
            mid_block2,
            ups,
            final_block,
            final_conv,
        })
    }

    /// Call `visit(name, shape, role)` for every tensor the config implies, in load order.
    pub fn tensor_specs(config: &Config, visit: impl FnMut(&str, &[usize], Role)) -> Result<(), Error> {
        let mut rec = SpecRecorder { visit };
        UNet::load(config, &mut rec).map(|_| ())
    }
}
