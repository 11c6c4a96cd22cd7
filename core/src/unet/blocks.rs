//! The convolutional blocks of the temporal U-Net: `Conv1dBlock` and `ResBlock`.

use crate::compute::Compute;
use crate::compute::WeightMat;
use crate::error::join;
use crate::error::Error;
use crate::nn::{for_rows, Activation, Conv1d, GroupNorm, Linear};
use crate::tensor::WeightSource;

/// Conv1d(i, o, k, padding k/2) → GroupNorm → Mish; tensors `{prefix}.block.0` and `.block.1`.
#[derive(Clone, Copy, Debug)]
pub struct Conv1dBlock<'w> {
    pub conv: Conv1d<'w>,
    pub norm: GroupNorm<'w>,
}

impl<'w> Conv1dBlock<'w> {
    pub fn load(
        src: &mut impl WeightSource<'w>,
        prefix: &str,
        input: usize,
        output: usize,
        kernel: usize,
        groups: usize,
        eps: f64,
    ) -> Result<Self, Error> {
        let conv = Conv1d::load(src, &join(prefix, "block.0"), input, output, kernel, 1, kernel / 2)?;
        let norm = GroupNorm::load(src, &join(prefix, "block.1"), groups, output, eps)?;
        Ok(Conv1dBlock { conv, norm })
    }

    /// Call `f(b, k, n)` for every weight matrix, as [`crate::UNet::matrices`].
    pub fn matrices(&self, f: &mut dyn FnMut(WeightMat<'w>, usize, usize)) {
        self.conv.matrices(f)
    }

    /// `x` `[frames, input]` → `y` `[frames, output]`, plus `add` `[output]` on every row
    /// after the Mish when given. The norm's statistics on this thread, then one pass of
    /// norm, Mish and the addition over the rows in parallel.
    pub fn forward(&self, cx: &dyn Compute, x: &[f32], frames: usize, y: &mut [f32], add: Option<&[f32]>) {
        let o = self.conv.output;
        let y = &mut y[..frames * o];
        self.conv.forward(cx, x, frames, y, false);
        let stats = cx.group_stats(&self.norm, y, frames);
        let pass = Activation::GroupNormMish { norm: self.norm, stats: &stats, add };
        for_rows(cx, y, o, &|rows| cx.activation(pass, rows));
    }
}

/// `h = Conv1dBlock(i,o)(x) + Linear(Mish(temb)); h = Conv1dBlock(o,o)(h); out = h + residual(x)`,
/// the residual a 1×1 Conv1d when `i ≠ o`, else the identity.
#[derive(Clone, Copy, Debug)]
pub struct ResBlock<'w> {
    pub block0: Conv1dBlock<'w>,
    pub block1: Conv1dBlock<'w>,
    pub time: Linear<'w>,
    pub residual: Option<Conv1d<'w>>,
    pub input: usize,
    pub output: usize,
}

/// The fields of the config a block is built from.
#[derive(Clone, Copy, Debug)]
pub struct BlockShape {
    pub kernel: usize,
    pub groups: usize,
    pub eps: f64,
    pub temb: usize,
}

impl<'w> ResBlock<'w> {
    pub fn load(
        src: &mut impl WeightSource<'w>,
        prefix: &str,
        input: usize,
        output: usize,
        s: BlockShape,
    ) -> Result<Self, Error> {
        let block0 = Conv1dBlock::load(src, &join(prefix, "blocks.0"), input, output, s.kernel, s.groups, s.eps)?;
        let block1 = Conv1dBlock::load(src, &join(prefix, "blocks.1"), output, output, s.kernel, s.groups, s.eps)?;
        let time = Linear::load(src, &join(prefix, "time_mlp.1"), s.temb, output, true)?;
        let residual = if input != output {
            Some(Conv1d::load(src, &join(prefix, "residual_conv"), input, output, 1, 1, 0)?)
        } else {
            None
        };
        Ok(ResBlock { block0, block1, time, residual, input, output })
    }

    /// Call `f(b, k, n)` for every weight matrix, as [`crate::UNet::matrices`].
    pub fn matrices(&self, f: &mut dyn FnMut(WeightMat<'w>, usize, usize)) {
        self.block0.matrices(f);
        self.block1.matrices(f);
        self.time.matrices(f);
        if let Some(conv) = &self.residual {
            conv.matrices(f);
        }
    }

    /// Scratch floats [`ResBlock::forward`] needs (its hidden `h`) for `frames` frames.
    pub fn scratch(frames: usize, output: usize) -> usize {
        frames * output
    }

    /// `x` `[frames, input]`, `mish_temb` = Mish(temb) `[temb]` → `out` `[frames, output]`.
    /// `h` (`[frames, output]`) and `tproj` (`[output]`) are scratch.
    pub fn forward(
        &self,
        cx: &dyn Compute,
        x: &[f32],
        frames: usize,
        mish_temb: &[f32],
        tproj: &mut [f32],
        h: &mut [f32],
        out: &mut [f32],
    ) {
        let o = self.output;
        let h = &mut h[..frames * o];
        let tproj = &mut tproj[..o];
        self.time.forward(cx, mish_temb, 1, tproj, false);
        self.block0.forward(cx, x, frames, h, Some(tproj));
        self.block1.forward(cx, h, frames, out, None);
        let out = &mut out[..frames * o];
        match &self.residual {
            Some(conv) => conv.forward(cx, x, frames, out, true),
            None => out.iter_mut().zip(&x[..frames * o]).for_each(|(v, x)| *v += x),
        }
    }
}
