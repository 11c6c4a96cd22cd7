//! The model config: every architectural fact of `docs/MODEL.md`, the one source the U-Net,
//! the plan, the sampler and the front ends read. With the `serde` feature it is the JSON of a
//! model file's `__metadata__["config"]` (less the file's own fields: format, skeleton,
//! window, prompt bank, which the runtime keeps). [`Config::validate`] refuses values the
//! U-Net cannot run and settings the front end does not implement, by field name.

use crate::audio::MelConfig;
use crate::error::Error;
#[cfg(feature = "serde")]
use serde::{Deserialize, Serialize};

/// The deepest U-Net this crate plans for (levels = `mults.len()`).
pub const MAX_LEVELS: usize = 6;

/// What the cross-modal blocks attend to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(Serialize, Deserialize), serde(rename_all = "lowercase"))]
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

/// `conditioning.*`: the condition and its projection.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(Serialize, Deserialize), serde(deny_unknown_fields))]
pub struct ConditioningConfig {
    pub kind: Conditioning,
    /// Width of one context token as given to the model (80 mel bands, 384 MiniLM, 512 CLIP).
    pub input_dim: usize,
    /// Width of the projected context `c` that keys and values are computed from.
    pub context_dim: usize,
    /// Audio tokens per second (16000 / 512 = 31.25); unused for other kinds.
    pub tokens_per_second: f64,
}

/// `text.*`: which text encoder's features the model was trained on, and the most tokens a
/// generation plans for.
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(Serialize, Deserialize), serde(deny_unknown_fields))]
pub struct TextConfig {
    pub encoder: heapless::String<64>,
    pub max_tokens: usize,
}

/// What the network predicts: the noise ε (the paper's), the clean motion x₀ (`sample`, as
/// MDM and EDGE) or v = √ᾱ·ε − √(1−ᾱ)·x₀.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(Serialize, Deserialize), serde(rename_all = "lowercase"))]
pub enum Prediction {
    Epsilon,
    Sample,
    V,
}

impl Prediction {
    pub fn as_str(self) -> &'static str {
        match self {
            Prediction::Epsilon => "epsilon",
            Prediction::Sample => "sample",
            Prediction::V => "v",
        }
    }
}

/// The β schedule: only linear in β (`torch.linspace(beta_start, beta_end, steps)`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(Serialize, Deserialize), serde(rename_all = "lowercase"))]
pub enum BetaSchedule {
    Linear,
}

/// How a frame of motion is laid out in channels (`docs/MODEL.md`, "Motion channels").
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(Serialize, Deserialize), serde(rename_all = "kebab-case"))]
pub enum RepresentationKind {
    /// The root's position, then every other joint relative to it: 3J channels.
    #[default]
    RootPositions,
    /// The root's planar velocity and heading change in its own heading frame and its
    /// height, every other joint relative to the root in that frame, then one contact channel
    /// per contact joint: 4 + 3(J−1) + K channels.
    RootVelocity,
}

/// The most contact joints a `root-velocity` representation may name.
pub const MAX_CONTACTS: usize = 8;

/// `representation.*` (absent: `root-positions`).
#[derive(Clone, Debug, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(Serialize, Deserialize), serde(deny_unknown_fields))]
pub struct Representation {
    pub kind: RepresentationKind,
    /// The left and right hip joints whose line gives a frame's heading (`root-velocity`).
    #[cfg_attr(feature = "serde", serde(default, skip_serializing_if = "Option::is_none"))]
    pub hips: Option<[usize; 2]>,
    /// The joints whose floor contact the model predicts (`root-velocity`), in channel order.
    #[cfg_attr(feature = "serde", serde(default))]
    pub contacts: heapless::Vec<usize, MAX_CONTACTS>,
}

/// `diffusion.*`
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(Serialize, Deserialize), serde(deny_unknown_fields))]
pub struct DiffusionConfig {
    /// Diffusion steps T.
    pub steps: u32,
    /// β₁ and β_T of the linear β schedule.
    pub beta_start: f64,
    pub beta_end: f64,
    pub schedule: BetaSchedule,
    pub prediction: Prediction,
    /// The probability training dropped the condition (what guidance's null condition is).
    pub cond_dropout: f64,
}

#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(Serialize, Deserialize), serde(deny_unknown_fields))]
pub struct Config {
    /// Motion channels C: 3J for `root-positions`, 4 + 3(J−1) + K for `root-velocity`.
    pub channels: usize,
    /// The layout of the channels.
    #[cfg_attr(feature = "serde", serde(default))]
    pub representation: Representation,
    /// Width of level 0 and of the time embedding.
    pub dim: usize,
    /// Level widths are `dim × mults[l]`; `mults.len()` levels, `mults.len() - 1` downsamplings.
    #[cfg_attr(feature = "serde", serde(deserialize_with = "levels"))]
    pub mults: heapless::Vec<usize, MAX_LEVELS>,
    /// Kernel of the ResBlock convolutions (odd; padding `kernel / 2`).
    pub kernel: usize,
    /// GroupNorm groups.
    pub groups: usize,
    /// Attention heads of every cross-modal block.
    pub heads: usize,
    /// The final block also takes the skip of level 0 (full resolution), concatenated after
    /// the up path's output: the path that lets a small model carry the motion through.
    /// Diffuser's up path (false) uses the skips of levels 1 … L−1 only.
    #[cfg_attr(feature = "serde", serde(default))]
    pub level0_skip: bool,
    /// FFN hidden width = `ffn_mult × d`.
    pub ffn_mult: usize,
    /// Epsilon of GroupNorm and LayerNorm.
    pub norm_eps: f64,
    /// Base of the sinusoidal embeddings (timestep and frame time).
    pub time_embed_base: f64,
    /// Motion frame rate, frames per second.
    pub fps: f64,
    pub conditioning: ConditioningConfig,
    /// The log-mel front end of audio models.
    pub audio: MelConfig,
    pub text: TextConfig,
    pub diffusion: DiffusionConfig,
}

/// `mults` with an error that says how many levels are supported.
#[cfg(feature = "serde")]
fn levels<'de, D: serde::Deserializer<'de>>(d: D) -> Result<heapless::Vec<usize, MAX_LEVELS>, D::Error> {
    struct Visit;
    impl<'de> serde::de::Visitor<'de> for Visit {
        type Value = heapless::Vec<usize, MAX_LEVELS>;
        fn expecting(&self, f: &mut core::fmt::Formatter) -> core::fmt::Result {
            write!(f, "a list of at most {MAX_LEVELS} level multipliers")
        }
        fn visit_seq<A: serde::de::SeqAccess<'de>>(self, mut seq: A) -> Result<Self::Value, A::Error> {
            let mut v = heapless::Vec::new();
            let mut n = 0;
            while let Some(m) = seq.next_element::<usize>()? {
                n += 1;
                let _ = v.push(m);
            }
            if n > MAX_LEVELS {
                return Err(serde::de::Error::custom(format_args!("{n} levels, at most {MAX_LEVELS} are supported")));
            }
            Ok(v)
        }
    }
    d.deserialize_seq(Visit)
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

    /// Joints J: C / 3, or (C − 4 − K) / 3 + 1 for `root-velocity`.
    pub fn joints(&self) -> usize {
        match self.representation.kind {
            RepresentationKind::RootPositions => self.channels / 3,
            RepresentationKind::RootVelocity => {
                self.channels.saturating_sub(4 + self.representation.contacts.len()) / 3 + 1
            }
        }
    }

    /// The contact joints whose channels the model predicts (none for `root-positions`).
    pub fn contacts(&self) -> &[usize] {
        &self.representation.contacts
    }

    /// The frame count must be a multiple of this (2^(L−1)).
    pub fn frame_multiple(&self) -> usize {
        1 << (self.levels().clamp(1, MAX_LEVELS) - 1)
    }

    /// The width keys and values are projected from (the block width for self-attention).
    pub fn kv_input_dim(&self, block_width: usize) -> usize {
        match self.conditioning.kind {
            Conditioning::None => block_width,
            _ => self.conditioning.context_dim,
        }
    }

    /// Audio token `j` is the mel frame at `j / tokens_per_second` s: the motion frame
    /// `j · fps / tokens_per_second` (where its key's time encoding puts it).
    pub fn token_frame(&self, token: usize) -> f64 {
        token as f64 * self.fps / self.conditioning.tokens_per_second
    }

    /// The first audio token at or before motion frame `frame`: ⌊frame · rate / fps⌋.
    pub fn token_at(&self, frame: usize) -> usize {
        libm::floor(frame as f64 * self.conditioning.tokens_per_second / self.fps) as usize
    }

    /// Audio tokens covering frames `0 .. frames`: ⌈frames · rate / fps⌉.
    pub fn tokens_covering(&self, frames: usize) -> usize {
        libm::ceil(frames as f64 * self.conditioning.tokens_per_second / self.fps) as usize
    }

    /// Context tokens a generation of `frames` frames plans for: the audio tokens covering the
    /// same time (plus one each side for a window that starts between mel frames), the text
    /// limit, or none.
    pub fn tokens_for(&self, frames: usize) -> usize {
        match self.conditioning.kind {
            Conditioning::None => 0,
            Conditioning::Audio => self.tokens_covering(frames) + 2,
            Conditioning::Text => self.text.max_tokens,
        }
    }

    /// The `tiny` test size of `export/python/mofusion_ref/config.py` (dim 8, four levels, the
    /// 21-joint rig), the model of the committed reference vectors and of `ensure_no_std`.
    pub fn tiny(kind: Conditioning) -> Config {
        let mut mults = heapless::Vec::new();
        for m in [1, 2, 4, 8] {
            let _ = mults.push(m);
        }
        let (input_dim, context_dim) = match kind {
            Conditioning::None => (0, 0),
            Conditioning::Audio => (80, 16),
            Conditioning::Text => (384, 16),
        };
        let mut encoder = heapless::String::new();
        let _ = encoder.push_str("all-MiniLM-L6-v2");
        Config {
            channels: 63,
            representation: Representation::default(),
            dim: 8,
            mults,
            kernel: 5,
            groups: 4,
            heads: 2,
            level0_skip: false,
            ffn_mult: 4,
            norm_eps: 1e-5,
            time_embed_base: 10000.0,
            fps: 30.0,
            conditioning: ConditioningConfig {
                kind,
                input_dim,
                context_dim,
                tokens_per_second: if kind == Conditioning::Audio { 31.25 } else { 0.0 },
            },
            audio: MelConfig::MOFUSION,
            text: TextConfig { encoder, max_tokens: 77 },
            diffusion: DiffusionConfig {
                steps: 1000,
                beta_start: 1e-4,
                beta_end: 0.02,
                schedule: BetaSchedule::Linear,
                prediction: Prediction::Epsilon,
                cond_dropout: 0.1,
            },
        }
    }

    /// Check every field; the error names the first one out of range.
    pub fn validate(&self) -> Result<(), Error> {
        self.validate_representation()?;
        self.validate_network()?;
        self.validate_conditioning()?;
        self.validate_diffusion()
    }

    /// The channels the representation needs, its hips and contact joints.
    fn validate_representation(&self) -> Result<(), Error> {
        let c = self.channels;
        let rep = &self.representation;
        match rep.kind {
            RepresentationKind::RootPositions => {
                if c == 0 || !c.is_multiple_of(3) || c > 3 * 1024 {
                    return Err(bad("channels", "must be 3 × joints, 1 to 1024 joints", c as f64));
                }
                if rep.hips.is_some() || !rep.contacts.is_empty() {
                    return Err(bad("representation", "root-positions has no hips or contacts", 0.0));
                }
            }
            RepresentationKind::RootVelocity => {
                let k = rep.contacts.len();
                let rest = c.checked_sub(4 + k);
                if rest.is_none_or(|r| r < 3 || !r.is_multiple_of(3) || r > 3 * 1023) {
                    return Err(bad(
                        "channels",
                        "root-velocity needs 4 + 3 × (joints − 1) + contacts channels, 2 to 1024 joints",
                        c as f64,
                    ));
                }
                let joints = self.joints();
                let Some([l, r]) = rep.hips else {
                    return Err(bad("representation.hips", "root-velocity needs the left and right hip joints", 0.0));
                };
                if l == 0 || r == 0 || l >= joints || r >= joints || l == r {
                    return Err(bad("representation.hips", "must be two different non-root joints", l.max(r) as f64));
                }
                for (i, &j) in rep.contacts.iter().enumerate() {
                    if j >= joints || rep.contacts[..i].contains(&j) {
                        return Err(bad(
                            "representation.contacts",
                            "must be different joints of the skeleton",
                            j as f64,
                        ));
                    }
                }
            }
        }
        Ok(())
    }

    /// The U-Net's sizes: width, levels, kernel, groups and heads that divide every level.
    fn validate_network(&self) -> Result<(), Error> {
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
        if self.groups > crate::nn::MAX_GROUPS {
            return Err(bad("groups", "must be at most 128", self.groups as f64));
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
        if !(self.fps >= 1.0 && self.fps <= 1000.0) {
            return Err(bad("fps", "must be in [1, 1000]", self.fps));
        }
        Ok(())
    }

    /// The condition's sizes and, for audio, its front end and token rate.
    fn validate_conditioning(&self) -> Result<(), Error> {
        let cond = &self.conditioning;
        match cond.kind {
            Conditioning::None => {}
            kind => {
                if cond.input_dim == 0 || cond.input_dim > 8192 {
                    return Err(bad("conditioning.input_dim", "must be in 1..=8192", cond.input_dim as f64));
                }
                if cond.context_dim == 0 || cond.context_dim > 8192 {
                    return Err(bad("conditioning.context_dim", "must be in 1..=8192", cond.context_dim as f64));
                }
                if kind == Conditioning::Audio {
                    if !(cond.tokens_per_second >= 1.0 && cond.tokens_per_second <= 1000.0) {
                        return Err(bad(
                            "conditioning.tokens_per_second",
                            "audio needs a token rate in [1, 1000]",
                            cond.tokens_per_second,
                        ));
                    }
                    self.audio.validate()?;
                    if cond.input_dim != self.audio.n_mels {
                        return Err(bad(
                            "conditioning.input_dim",
                            "an audio model's tokens are its mel frames: input_dim must equal audio.n_mels",
                            cond.input_dim as f64,
                        ));
                    }
                }
                if kind == Conditioning::Text && (self.text.max_tokens == 0 || self.text.max_tokens > 512) {
                    return Err(bad("text.max_tokens", "must be in 1..=512", self.text.max_tokens as f64));
                }
            }
        }
        Ok(())
    }

    /// The noise schedule and condition dropout.
    fn validate_diffusion(&self) -> Result<(), Error> {
        let d = &self.diffusion;
        if d.steps == 0 || d.steps > 100_000 {
            return Err(bad("diffusion.steps", "must be in 1..=100000", d.steps as f64));
        }
        if !(d.beta_start > 0.0 && d.beta_start < 1.0) {
            return Err(bad("diffusion.beta_start", "must be in (0, 1)", d.beta_start));
        }
        if !(d.beta_end >= d.beta_start && d.beta_end < 1.0) {
            return Err(bad("diffusion.beta_end", "must be in [beta_start, 1)", d.beta_end));
        }
        if !(d.cond_dropout >= 0.0 && d.cond_dropout < 1.0) {
            return Err(bad("diffusion.cond_dropout", "must be in [0, 1)", d.cond_dropout));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tiny_is_valid() {
        assert_eq!(Config::tiny(Conditioning::Audio).validate(), Ok(()));
        assert_eq!(Config::tiny(Conditioning::None).frame_multiple(), 8);
    }

    #[test]
    fn token_time_is_frame_time() {
        let c = Config::tiny(Conditioning::Audio);
        // 31.25 tokens/s at 30 fps: token 25 is 0.8 s, frame 24
        assert_eq!(c.token_frame(25), 24.0);
        assert_eq!(c.token_at(24), 25);
        assert_eq!(c.token_at(23), 23); // 23 · 31.25 / 30 = 23.96
        assert_eq!(c.tokens_covering(300), 313); // 312.5 ↑
        assert_eq!(c.tokens_for(300), 315);
        assert_eq!(Config::tiny(Conditioning::Text).tokens_for(300), 77);
        assert_eq!(Config::tiny(Conditioning::None).tokens_for(300), 0);
    }

    #[test]
    fn out_of_range_fields_are_named() {
        let mut c = Config::tiny(Conditioning::Audio);
        c.groups = 3;
        assert!(matches!(c.validate(), Err(Error::Config { field: "groups", .. })));
        let mut c = Config::tiny(Conditioning::Audio);
        c.kernel = 4;
        assert!(matches!(c.validate(), Err(Error::Config { field: "kernel", .. })));
        let mut c = Config::tiny(Conditioning::Text);
        c.conditioning.context_dim = 0;
        assert!(matches!(c.validate(), Err(Error::Config { field: "conditioning.context_dim", .. })));
        let mut c = Config::tiny(Conditioning::None);
        c.diffusion.beta_end = f64::NAN;
        assert!(matches!(c.validate(), Err(Error::Config { field: "diffusion.beta_end", .. })));
        let mut c = Config::tiny(Conditioning::Audio);
        c.audio.center = false;
        assert!(matches!(c.validate(), Err(Error::Config { field: "audio.center", .. })));
        let mut c = Config::tiny(Conditioning::Audio);
        c.audio.power = 1.0;
        assert!(matches!(c.validate(), Err(Error::Config { field: "audio.power", .. })));
        let mut c = Config::tiny(Conditioning::Audio);
        c.conditioning.input_dim = 64;
        assert!(matches!(c.validate(), Err(Error::Config { field: "conditioning.input_dim", .. })));
    }
}
