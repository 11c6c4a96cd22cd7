//! The model config as stored in the file (`__metadata__["config"]`, JSON), and its mapping
//! onto the core's [`mofusion_core::Config`]. `docs/MODEL.md` documents every field.

use crate::error::LoadError;
use mofusion_core::config::MAX_LEVELS;
use mofusion_core::{Conditioning, Config};
use serde::{Deserialize, Serialize};

pub const FORMAT_VERSION: u32 = 1;
pub const ARCHITECTURE: &str = "mofusion-unet1d";

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct ModelConfig {
    pub format_version: u32,
    pub architecture: String,
    #[serde(default)]
    pub name: String,
    pub joints: usize,
    pub channels: usize,
    pub dim: usize,
    pub mults: Vec<usize>,
    pub kernel: usize,
    pub groups: usize,
    pub heads: usize,
    pub ffn_mult: usize,
    pub norm_eps: f64,
    pub time_embed_base: f64,
    pub fps: f64,
    /// Frames one denoiser pass covers; longer requests are generated in overlapping windows.
    pub window_frames: usize,
    pub conditioning: ConditioningConfig,
    pub audio: AudioConfig,
    pub text: TextConfig,
    pub diffusion: DiffusionConfig,
    pub skeleton: Skeleton,
    /// Names of the prompt bank's entries: entry i is the tensor `prompt_bank.{i}`
    /// (`[tokens, conditioning.input_dim]` text-encoder features), for devices with no encoder.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub prompts: Vec<String>,
}

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct ConditioningConfig {
    /// `none`, `audio` or `text`.
    pub kind: String,
    pub input_dim: usize,
    pub context_dim: usize,
    pub tokens_per_second: f64,
}

/// The log-mel front end (librosa `feature.melspectrogram` settings).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct AudioConfig {
    pub sample_rate: u32,
    pub n_mels: usize,
    pub n_fft: usize,
    pub hop: usize,
    pub fmin: f64,
    pub fmax: f64,
    pub window: String,
    pub center: bool,
    pub pad_mode: String,
    pub power: f64,
    pub mel_scale: String,
    pub mel_norm: String,
    pub log: String,
}

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct TextConfig {
    pub encoder: String,
    pub max_tokens: usize,
}

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct DiffusionConfig {
    pub steps: u32,
    pub beta_start: f64,
    pub beta_end: f64,
    pub schedule: String,
    pub prediction: String,
    pub cond_dropout: f64,
}

/// Joint names, parent indices (−1 for the root, joint 0) and left/right mirror indices.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Skeleton {
    pub names: Vec<String>,
    pub parents: Vec<i64>,
    pub mirror: Vec<usize>,
}

fn field(path: &str, reason: impl Into<String>) -> LoadError {
    LoadError::ConfigJson { path: path.to_string(), reason: reason.into() }
}

impl ModelConfig {
    /// Parse the JSON; the error names the field that does not fit.
    pub fn from_json(json: &str) -> Result<ModelConfig, LoadError> {
        let de = &mut serde_json::Deserializer::from_str(json);
        serde_path_to_error::deserialize(de).map_err(|e| {
            let path = e.path().to_string();
            // the field path says where; the JSON position adds nothing to it
            let reason = e.inner().to_string();
            let reason = reason.split(" at line ").next().unwrap_or(&reason).to_string();
            field(if path == "." { "(top level)" } else { &path }, reason)
        })
    }

    pub fn to_json(&self) -> String {
        serde_json::to_string(self).expect("a config always serialises")
    }

    /// The core config; checks the fields only this level knows (format, kinds, skeleton).
    pub fn to_core(&self) -> Result<Config, LoadError> {
        if self.format_version != FORMAT_VERSION {
            return Err(field(
                "format_version",
                format!("{} is not supported (this runtime reads {FORMAT_VERSION})", self.format_version),
            ));
        }
        if self.architecture != ARCHITECTURE {
            return Err(field("architecture", format!("`{}` is not `{ARCHITECTURE}`", self.architecture)));
        }
        let conditioning = match self.conditioning.kind.as_str() {
            "none" => Conditioning::None,
            "audio" => Conditioning::Audio,
            "text" => Conditioning::Text,
            other => return Err(field("conditioning.kind", format!("`{other}` is not one of none, audio, text"))),
        };
        if self.mults.len() > MAX_LEVELS {
            return Err(field("mults", format!("{} levels, at most {MAX_LEVELS} are supported", self.mults.len())));
        }
        if self.diffusion.schedule != "linear" || self.diffusion.prediction != "epsilon" {
            return Err(field("diffusion", "only the linear β schedule with ε-prediction is supported"));
        }
        self.check_skeleton()?;
        let multiple = 1usize << self.mults.len().max(1).saturating_sub(1).min(16);
        if self.window_frames == 0 || !self.window_frames.is_multiple_of(multiple) || self.window_frames > 100_000 {
            return Err(field(
                "window_frames",
                format!("{} is not a positive multiple of {multiple} (at most 100000)", self.window_frames),
            ));
        }
        let mut mults = heapless::Vec::new();
        for &m in &self.mults {
            let _ = mults.push(m);
        }
        let config = Config {
            channels: self.channels,
            dim: self.dim,
            mults,
            kernel: self.kernel,
            groups: self.groups,
            heads: self.heads,
            ffn_mult: self.ffn_mult,
            norm_eps: self.norm_eps,
            time_embed_base: self.time_embed_base,
            fps: self.fps,
            conditioning,
            context_input_dim: self.conditioning.input_dim,
            context_dim: self.conditioning.context_dim,
            tokens_per_second: self.conditioning.tokens_per_second,
            diffusion_steps: self.diffusion.steps,
            beta_start: self.diffusion.beta_start,
            beta_end: self.diffusion.beta_end,
        };
        config.validate()?;
        Ok(config)
    }

    fn check_skeleton(&self) -> Result<(), LoadError> {
        let s = &self.skeleton;
        let j = self.joints;
        let bad = |reason: String| Err(LoadError::Skeleton { reason });
        if self.channels != 3 * j {
            return bad(format!("channels {} is not 3 × joints ({j})", self.channels));
        }
        if s.names.len() != j || s.parents.len() != j || s.mirror.len() != j {
            return bad(format!(
                "{j} joints but {} names, {} parents, {} mirror entries",
                s.names.len(),
                s.parents.len(),
                s.mirror.len()
            ));
        }
        for (i, &p) in s.parents.iter().enumerate() {
            let ok = if i == 0 { p == -1 } else { p >= 0 && (p as usize) < i };
            if !ok {
                return bad(format!("joint {i} (`{}`) has parent {p}; the root is joint 0 with parent -1 and every other parent comes earlier", s.names[i]));
            }
        }
        for (i, &m) in s.mirror.iter().enumerate() {
            if m >= j || s.mirror[m] != i {
                return bad(format!("mirror of joint {i} is {m}, which does not mirror back"));
            }
        }
        Ok(())
    }
}
