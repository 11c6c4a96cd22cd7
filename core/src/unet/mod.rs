//! The 1D U-Net denoiser f(x_t, t, c) → ε̂ of `docs/MODEL.md` (the temporal U-Net of Diffuser
//! with a cross-modal transformer block after every ResBlock).

pub mod blocks;
mod context;
pub mod cross_modal;
mod forward;
pub mod layout;

use crate::compute::WeightMat;
use crate::config::{Conditioning, Config, MAX_LEVELS};
use crate::error::{join, Error, Name};
use crate::nn::{Conv1d, ConvTranspose1d, Linear};
use crate::tensor::{Numbered, Role, SpecRecorder, WeightSource};
use blocks::{BlockShape, Conv1dBlock, ResBlock};
use cross_modal::CrossModalBlock;
use layout::{stages, Stage, StageKind, MAX_STAGES};

pub use context::Context;
pub use forward::Item;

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
    /// The stages in forward order (`layout::stages` of the config).
    pub stages: heapless::Vec<Stage, MAX_STAGES>,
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

/// The module path of a stage (`downs.l`, `ups.u`; the middle's modules have names of their own).
pub fn stage_prefix(s: &Stage) -> Name {
    match s.kind {
        StageKind::Down => join("downs", s.index),
        StageKind::Up => join("ups", s.index),
        StageKind::Mid => crate::error::name("mid"),
    }
}

impl<'w> Level<'w> {
    fn load(src: &mut impl WeightSource<'w>, cfg: &Config, s: &Stage, shape: BlockShape) -> Result<Self, Error> {
        let p = stage_prefix(s);
        let d = s.width;
        let res0 = ResBlock::load(src, &join(&p, 0), s.input, d, shape)?;
        let attn0 = block(src, cfg, &join(&p, 1), d)?;
        let res1 = ResBlock::load(src, &join(&p, 2), d, d, shape)?;
        let attn1 = block(src, cfg, &join(&p, 3), d)?;
        let conv = join(join(&p, 4), "conv");
        let resample = match (s.kind, s.resample) {
            (StageKind::Down, true) => Resample::Down(Conv1d::load(src, &conv, d, d, 3, 2, 1)?),
            (StageKind::Up, true) => Resample::Up(ConvTranspose1d::load(src, &conv, d, d, 4, 2, 1)?),
            _ => Resample::None,
        };
        Ok(Level { res0, attn0, res1, attn1, resample })
    }

    fn matrices(&self, f: &mut dyn FnMut(WeightMat<'w>, usize, usize)) {
        self.res0.matrices(f);
        self.attn0.matrices(f);
        self.res1.matrices(f);
        self.attn1.matrices(f);
        match &self.resample {
            Resample::None => {}
            Resample::Down(conv) => conv.matrices(f),
            Resample::Up(conv) => conv.matrices(f),
        }
    }
}

impl<'w> UNet<'w> {
    /// Take every tensor the config implies from `src`, checking each shape. The first
    /// missing or mis-shaped tensor is the error. Its weight matrices are numbered 0, 1, … in
    /// load order ([`WeightMat::slot`]).
    pub fn load(config: &Config, src: &mut impl WeightSource<'w>) -> Result<Self, Error> {
        config.validate()?;
        let src = &mut Numbered { src, next: 0 };
        let cfg = config;
        let dim = cfg.dim;
        let shape = BlockShape { kernel: cfg.kernel, groups: cfg.groups, eps: cfg.norm_eps, temb: dim };
        let time1 = Linear::load(src, "time_mlp.1", dim, 4 * dim, true)?;
        let time2 = Linear::load(src, "time_mlp.3", 4 * dim, dim, true)?;
        let (input, context_dim) = (cfg.conditioning.input_dim, cfg.conditioning.context_dim);
        let context = match cfg.conditioning.kind {
            Conditioning::None => None,
            Conditioning::Audio => Some(ContextEmbed {
                first: Linear::load(src, "context_embed.0", input, context_dim, true)?,
                second: None,
            }),
            Conditioning::Text => Some(ContextEmbed {
                first: Linear::load(src, "context_embed.0", input, context_dim, true)?,
                second: Some(Linear::load(src, "context_embed.2", context_dim, context_dim, true)?),
            }),
        };
        let stages = stages(cfg);
        let (mut downs, mut ups) = (heapless::Vec::new(), heapless::Vec::new());
        let mut mid = None;
        for s in &stages {
            match s.kind {
                StageKind::Down => {
                    let _ = downs.push(Level::load(src, cfg, s, shape)?);
                }
                StageKind::Up => {
                    let _ = ups.push(Level::load(src, cfg, s, shape)?);
                }
                StageKind::Mid => {
                    let d = s.width;
                    mid = Some((
                        ResBlock::load(src, "mid_block1", d, d, shape)?,
                        block(src, cfg, "mid_attn", d)?,
                        ResBlock::load(src, "mid_block2", d, d, shape)?,
                    ));
                }
            }
        }
        let (mid_block1, mid_attn, mid_block2) = mid.expect("every U-Net has a middle stage");
        let final_in = if cfg.level0_skip { 2 * dim } else { dim };
        let final_block = Conv1dBlock::load(src, "final_conv.0", final_in, dim, cfg.kernel, cfg.groups, cfg.norm_eps)?;
        let final_conv = Conv1d::load(src, "final_conv.1", dim, cfg.channels, 1, 1, 0)?;
        Ok(UNet {
            config: cfg.clone(),
            stages,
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

    /// The cross-modal blocks of a stage, in forward order.
    fn stage_blocks(&self, s: &Stage) -> ([&CrossModalBlock<'w>; 2], usize) {
        match s.kind {
            StageKind::Down => ([&self.downs[s.index].attn0, &self.downs[s.index].attn1], 2),
            StageKind::Up => ([&self.ups[s.index].attn0, &self.ups[s.index].attn1], 2),
            StageKind::Mid => ([&self.mid_attn, &self.mid_attn], 1),
        }
    }

    /// Call `f(b, k, n)` for every `k × n` weight matrix its products multiply by (each Linear's,
    /// each tap of each convolution), each numbered ([`WeightMat::slot`]): what a backend
    /// packs at load.
    pub fn matrices(&self, f: &mut dyn FnMut(WeightMat<'w>, usize, usize)) {
        self.time1.matrices(f);
        self.time2.matrices(f);
        if let Some(c) = &self.context {
            c.first.matrices(f);
            if let Some(second) = &c.second {
                second.matrices(f);
            }
        }
        self.downs.iter().for_each(|l| l.matrices(f));
        self.mid_block1.matrices(f);
        self.mid_attn.matrices(f);
        self.mid_block2.matrices(f);
        self.ups.iter().for_each(|l| l.matrices(f));
        self.final_block.matrices(f);
        self.final_conv.matrices(f);
    }

    /// Call `visit(name, shape, role)` for every tensor the config implies, in load order.
    pub fn tensor_specs(config: &Config, visit: impl FnMut(&str, &[usize], Role)) -> Result<(), Error> {
        let mut rec = SpecRecorder { visit };
        UNet::load(config, &mut rec).map(|_| ())
    }
}
