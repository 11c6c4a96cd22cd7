//! The model config: every architectural choice of `docs/MODEL.md` as a field. The runtime
//! reads it from the model file's JSON; [`Config::validate`] refuses values the U-Net cannot run.

use crate::error::Error;

/// The deepest U-Net this crate plans for (levels = `mults.len()`).
pub const MAX_LEVELS: usize = 6;

/// What the cross-modal blocks attend to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Conditioning {
    /// No condition: the blocks are self-attention over the frames.
    None,
    /// Log-mel frames `[tokens, input_dim]` → `Linear(input_dim, context_dim)`.
    Audio,
    /// Text-encoder token features `[tokens, input_dim]` → Linear → GELU → Linear.
    Text,
}

impl Conditioning {
    pub fn as_str(self) -> &'static str {
        match self {
            Conditioning::None => "none",
            Conditioning::Audio => "audio",
            Conditioning::Text => "text",
        }
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct Config {
    /// Motion channels C = 3 × joints.
    pub channels: usize,
    /// Width of level 0 and of the time embedding.
    pub dim: usize,
    /// Level widths are `dim × mults[l]`; `mults.len()` levels, `mults.len() - 1` downsamplings.
    pub mults: heapless::Vec<usize, MAX_LEVELS>,
    /// Kernel of the ResBlock convolutions (odd; padding `kernel / 2`).
    pub kernel: usize,
    /// GroupNorm groups.
    pub groups: usize,
    /// Attention heads of every cross-modal block.
    pub heads: usize,
    /// FFN hidden width = `ffn_mult × d`.
    pub ffn_mult: usize,
    /// Epsilon of GroupNorm and LayerNorm.
    pub norm_eps: f64,
    /// Base of the sinusoidal embeddings (timestep and frame time).
    pub time_embed_base: f64,
    /// Motion frame rate, frames per second.
    pub fps: f64,
    pub conditioning: Conditioning,
    /// Width of one context token as given to the model (80 mel bands, 384 MiniLM, 512 CLIP).
    pub context_input_dim: usize,
    /// Width of the projected context `c` that keys and values are computed from.
    pub context_dim: usize,
    /// Audio tokens per second (16000 / 512 = 31.25); unused for other kinds.
    pub tokens_per_second: f64,
    /// Diffusion steps T.
    pub diffusion_steps: u32,
    /// β₁ and β_T of the linear β schedule.
    pub beta_start: f64,
    pub beta_end: f64,
}

fn bad(field: &'static str, reason: &'static str, value: f64) -> Error {
    Error::Config { field, reason, value }
}

impl Config {
    /// Number of U-Net levels L.
    pub fn levels(&self) -> usize {
        self.mults.len()
    }

    /// Width d_l of level `l`.
    pub fn width(&self, level: usize) -> usize {
        self.dim * self.mults[level]
    }

    /// The frame count must be a multiple of this (2^(L−1)).
    pub fn frame_multiple(&self) -> usize {
        1 << (self.levels().max(1) - 1)
    }

    /// The width keys and values are projected from (the block width for self-attention).
    pub fn kv_input_dim(&self, block_width: usize) -> usize {
        match self.conditioning {
            Conditioning::None => block_width,
            _ => self.context_dim,
        }
    }

    /// Check every field; the error names the first one out of range.
    pub fn validate(&self) -> Result<(), Error> {
        let c = self.channels;
        if c == 0 || !c.is_multiple_of(3) || c > 3 * 1024 {
            return Err(bad("channels", "must be 3 × joints, 1 to 1024 joints", c as f64));
        }
        if self.dim < 4 || !self.dim.is_multiple_of(2) || self.dim > 8192 {
            return Err(bad("dim", "must be even and in 4..=8192", self.dim as f64));
        }
        if self.mults.is_empty() {
            return Err(bad("mults", "needs at least one level", 0.0));
        }
        for &m in &self.mults {
            if m == 0 || m > 64 {
                return Err(bad("mults", "each multiplier must be in 1..=64", m as f64));
            }
        }
        if self.kernel.is_multiple_of(2) || self.kernel > 31 {
            return Err(bad("kernel", "must be odd and at most 31", self.kernel as f64));
        }
        if self.groups == 0 {
            return Err(bad("groups", "must be at least 1", 0.0));
        }
        if self.heads == 0 {
            return Err(bad("heads", "must be at least 1", 0.0));
        }
        for l in 0..self.levels() {
            let d = self.width(l);
            if !d.is_multiple_of(self.groups) {
                return Err(bad("groups", "must divide every level width dim × mults[l]", self.groups as f64));
            }
            if !d.is_multiple_of(self.heads) {
                return Err(bad("heads", "must divide every level width dim × mults[l]", self.heads as f64));
            }
        }
        if self.ffn_mult == 0 || self.ffn_mult > 16 {
            return Err(bad("ffn_mult", "must be in 1..=16", self.ffn_mult as f64));
        }
        if !(self.norm_eps > 0.0 && self.norm_eps < 1.0) {
            return Err(bad("norm_eps", "must be in (0, 1)", self.norm_eps));
        }
        if !(self.time_embed_base > 1.0 && self.time_embed_base.is_finite()) {
            return Err(bad("time_embed_base", "must be a finite number above 1", self.time_embed_base));
        }
        if !(self.fps > 0.0 && self.fps <= 1000.0) {
            return Err(bad("fps", "must be in (0, 1000]", self.fps));
        }
        match self.conditioning {
            Conditioning::None => {}
            kind => {
                if self.context_input_dim == 0 || self.context_input_dim > 8192 {
                    return Err(bad("conditioning.input_dim", "must be in 1..=8192", self.context_input_dim as f64));
                }
                if self.context_dim == 0 || self.context_dim > 8192 {
                    return Err(bad("conditioning.context_dim", "must be in 1..=8192", self.context_dim as f64));
                }
                if kind == Conditioning::Audio && !(self.tokens_per_second > 0.0 && self.tokens_per_second <= 1000.0) {
                    return Err(bad(
                        "conditioning.tokens_per_second",
                        "audio needs a token rate in (0, 1000]",
                        self.tokens_per_second,
                    ));
                }
            }
        }
        if self.diffusion_steps == 0 || self.diffusion_steps > 100_000 {
            return Err(bad("diffusion.steps", "must be in 1..=100000", self.diffusion_steps as f64));
        }
        if !(self.beta_start > 0.0 && self.beta_start < 1.0) {
            return Err(bad("diffusion.beta_start", "must be in (0, 1)", self.beta_start));
        }
        if !(self.beta_end >= self.beta_start && self.beta_end < 1.0) {
            return Err(bad("diffusion.beta_end", "must be in [beta_start, 1)", self.beta_end));
        }
        Ok(())
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// The `tiny` config of `export/python/mofusion_ref/config.py`.
    pub fn tiny(conditioning: Conditioning) -> Config {
        let mut mults = heapless::Vec::new();
        for m in [1, 2, 4, 8] {
            mults.push(m).unwrap();
        }
        let (input, ctx) = match conditioning {
            Conditioning::None => (0, 0),
            Conditioning::Audio => (80, 16),
            Conditioning::Text => (384, 16),
        };
        Config {
            channels: 63,
            dim: 8,
            mults,
            kernel: 5,
            groups: 4,
            heads: 2,
            ffn_mult: 4,
            norm_eps: 1e-5,
            time_embed_base: 10000.0,
            fps: 30.0,
            conditioning,
            context_input_dim: input,
            context_dim: ctx,
            tokens_per_second: 31.25,
            diffusion_steps: 1000,
            beta_start: 1e-4,
            beta_end: 0.02,
        }
    }

    #[test]
    fn tiny_is_valid() {
        assert_eq!(tiny(Conditioning::Audio).validate(), Ok(()));
        assert_eq!(tiny(Conditioning::None).frame_multiple(), 8);
    }

    #[test]
    fn out_of_range_fields_are_named() {
        let mut c = tiny(Conditioning::Audio);
        c.groups = 3;
        assert!(matches!(c.validate(), Err(Error::Config { field: "groups", .. })));
        let mut c = tiny(Conditioning::Audio);
        c.kernel = 4;
        assert!(matches!(c.validate(), Err(Error::Config { field: "kernel", .. })));
        let mut c = tiny(Conditioning::Text);
        c.context_dim = 0;
        assert!(matches!(c.validate(), Err(Error::Config { field: "conditioning.context_dim", .. })));
        let mut c = tiny(Conditioning::None);
        c.beta_end = f64::NAN;
        assert!(matches!(c.validate(), Err(Error::Config { field: "diffusion.beta_end", .. })));
    }
}
