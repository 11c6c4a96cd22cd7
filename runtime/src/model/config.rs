//! The model file's config (`__metadata__["config"]`, JSON): the core's [`Config`] — every
//! architectural fact — plus the few fields that are the file's business (format, name,
//! skeleton, generation window, prompt bank). `docs/MODEL.md` documents every field; unknown
//! fields are refused by name.

use crate::error::LoadError;
use mofusion_core::config::RepresentationKind;
use mofusion_core::{Conditioning, Config};
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};

pub const FORMAT_VERSION: u32 = 1;

/// The most memory one window's workspace may plan (with guidance), bytes: 4 GiB unless
/// `MOFUSION_MEMORY_BUDGET_MB` says otherwise. A config that validates but would need more
/// (`window_frames` 100000 planned 80 GB) is refused at load and at convert, before any
/// memory is committed.
pub fn memory_budget() -> usize {
    std::env::var("MOFUSION_MEMORY_BUDGET_MB")
        .ok()
        .and_then(|v| v.trim().parse::<usize>().ok())
        .map_or(4 << 30, |mb| mb.saturating_mul(1 << 20))
}
pub const ARCHITECTURE: &str = "mofusion-unet1d";

/// A model file's config: the file's own fields and the core config.
#[derive(Clone, Debug, PartialEq)]
pub struct ModelConfig {
    pub file: FileFields,
    pub core: Config,
}

/// The fields of the config that are the file's, not the architecture's.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct FileFields {
    pub format_version: u32,
    pub architecture: String,
    #[serde(default)]
    pub name: String,
    /// J; must be `channels / 3` (stored for readers of the JSON).
    pub joints: usize,
    /// Frames one denoiser pass covers; longer requests are generated in overlapping windows.
    pub window_frames: usize,
    pub skeleton: Skeleton,
    /// Names of the prompt bank's entries: entry i is the tensor `prompt_bank.{i}`
    /// (`[tokens, conditioning.input_dim]` text-encoder features), for devices with no encoder.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub prompts: Vec<String>,
    /// How the model is meant to be sampled (what its card measured); absent in older files,
    /// which then get [`Sampler::default`]. The CLI, the C API and `bench` start from it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sampler: Option<Sampler>,
}

const FILE_KEYS: [&str; 8] =
    ["format_version", "architecture", "name", "joints", "window_frames", "skeleton", "prompts", "sampler"];

/// A model's recommended sampler: DDIM with `steps` steps, `eta`, trailing spacing, and the
/// guidance weight `guidance` (1: none).
#[derive(Clone, Copy, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Sampler {
    pub steps: u32,
    #[serde(default)]
    pub eta: f32,
    #[serde(default = "no_guidance")]
    pub guidance: f32,
}

fn no_guidance() -> f32 {
    1.0
}

impl Default for Sampler {
    /// DDIM-20, η 0, no guidance: what every model before the field was measured with.
    fn default() -> Sampler {
        Sampler { steps: 20, eta: 0.0, guidance: 1.0 }
    }
}

/// Joint names, parent indices (−1 for the root, joint 0), left/right mirror indices and
/// the rest pose.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Skeleton {
    pub names: Vec<String>,
    pub parents: Vec<i64>,
    pub mirror: Vec<usize>,
    /// The rest pose, metres, y up: each joint's offset from its parent with every rotation
    /// zero (the root's: its rest position). What a `.bvh` output is built on; empty in
    /// models made before it (the BVH writer then takes the output's mean bone lengths).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub offsets: Vec<[f64; 3]>,
}

fn field(path: &str, reason: impl Into<String>) -> LoadError {
    LoadError::ConfigJson { path: path.to_string(), reason: reason.into() }
}

/// Deserialise `value`; the error names the field path that does not fit.
fn parse<T: serde::de::DeserializeOwned>(value: Value) -> Result<T, LoadError> {
    serde_path_to_error::deserialize(value).map_err(|e| {
        let path = e.path().to_string();
        field(if path == "." { "(top level)" } else { &path }, e.inner().to_string())
    })
}

/// Split a config object into the file's own `keys` and the rest (the core's), then parse
/// each: `(file fields, core config)`.
pub(crate) fn split_parse<F, C>(value: Value, keys: &[&str]) -> Result<(F, C), LoadError>
where
    F: serde::de::DeserializeOwned,
    C: serde::de::DeserializeOwned,
{
    let Value::Object(mut all) = value else { return Err(field("(top level)", "the config is not a JSON object")) };
    let mut file = Map::new();
    for &key in keys {
        if let Some(v) = all.remove(key) {
            file.insert(key.to_string(), v);
        }
    }
    Ok((parse(Value::Object(file))?, parse(Value::Object(all))?))
}

/// The JSON object of `core` with the file's fields added.
pub(crate) fn join_json(core: &impl Serialize, file: &impl Serialize) -> String {
    let mut all = match serde_json::to_value(core) {
        Ok(Value::Object(m)) => m,
        _ => unreachable!("a config serialises as an object"),
    };
    if let Ok(Value::Object(f)) = serde_json::to_value(file) {
        all.extend(f);
    }
    Value::Object(all).to_string()
}

impl ModelConfig {
    /// Parse and check the JSON; the error names the field that does not fit.
    pub fn from_json(json: &str) -> Result<ModelConfig, LoadError> {
        let value: Value = serde_json::from_str(json).map_err(|e| field("(top level)", e.to_string()))?;
        ModelConfig::from_value(value)
    }

    /// [`ModelConfig::from_json`] on parsed JSON.
    pub fn from_value(value: Value) -> Result<ModelConfig, LoadError> {
        let (file, core) = split_parse(value, &FILE_KEYS)?;
        let config = ModelConfig { file, core };
        config.check()?;
        Ok(config)
    }

    pub fn to_json(&self) -> String {
        join_json(&self.core, &self.file)
    }

    /// The checks only this level knows (format, architecture, skeleton, window), then the
    /// core's.
    fn check(&self) -> Result<(), LoadError> {
        let f = &self.file;
        if f.format_version != FORMAT_VERSION {
            return Err(field(
                "format_version",
                format!("{} is not supported (this runtime reads {FORMAT_VERSION})", f.format_version),
            ));
        }
        if f.architecture != ARCHITECTURE {
            return Err(field("architecture", format!("`{}` is not `{ARCHITECTURE}`", f.architecture)));
        }
        self.core.validate()?;
        self.check_audio_rate()?;
        self.check_skeleton()?;
        self.check_sampler()?;
        let multiple = self.core.frame_multiple();
        if f.window_frames == 0 || !f.window_frames.is_multiple_of(multiple) || f.window_frames > 100_000 {
            return Err(field(
                "window_frames",
                format!("{} is not a positive multiple of {multiple} (at most 100000)", f.window_frames),
            ));
        }
        let c = &self.core;
        let plan = mofusion_core::Plan::generation(c, f.window_frames, true)?;
        let budget = memory_budget();
        if plan.bytes() > budget {
            return Err(field(
                "window_frames",
                format!(
                    "a {}-frame window plans {:.1} GB of workspace, above the {:.1} GB budget \
                     (MOFUSION_MEMORY_BUDGET_MB raises it)",
                    f.window_frames,
                    plan.bytes() as f64 / 1e9,
                    budget as f64 / 1e9
                ),
            ));
        }
        Ok(())
    }

    /// An audio model's tokens are its front end's mel frames: as many a second as
    /// `sample_rate / hop` (a file claiming 1000 a second once had its music blamed as too short).
    fn check_audio_rate(&self) -> Result<(), LoadError> {
        let c = &self.core;
        if c.conditioning.kind != mofusion_core::Conditioning::Audio {
            return Ok(());
        }
        let made = c.audio.sample_rate as f64 / c.audio.hop as f64;
        let said = c.conditioning.tokens_per_second;
        if (said - made).abs() > 1e-9 * made {
            return Err(field(
                "conditioning.tokens_per_second",
                format!(
                    "{said} does not match the audio front end, which makes {made} mel frames a second \
                     (sample_rate {} / hop {})",
                    c.audio.sample_rate, c.audio.hop
                ),
            ));
        }
        Ok(())
    }

    /// The model's recommended sampler, or the default for a file without one.
    pub fn sampler(&self) -> Sampler {
        self.file.sampler.unwrap_or_default()
    }

    fn check_sampler(&self) -> Result<(), LoadError> {
        let Some(s) = self.file.sampler else { return Ok(()) };
        let t = self.core.diffusion.steps;
        if s.steps == 0 || s.steps > t {
            return Err(field("sampler.steps", format!("{} is not in 1..={t} (the diffusion steps)", s.steps)));
        }
        if !(0.0..=1.0).contains(&s.eta) {
            return Err(field("sampler.eta", format!("{} is not in 0..=1", s.eta)));
        }
        if !(0.0..=100.0).contains(&s.guidance)
            || (s.guidance != 1.0 && self.core.conditioning.kind == Conditioning::None)
        {
            return Err(field(
                "sampler.guidance",
                format!("{} is not a weight in 0..=100 (1 for a model without conditioning)", s.guidance),
            ));
        }
        Ok(())
    }

    fn check_skeleton(&self) -> Result<(), LoadError> {
        let s = &self.file.skeleton;
        let j = self.file.joints;
        let bad = |reason: String| Err(LoadError::Skeleton { reason });
        let (want, layout) = match self.core.representation.kind {
            RepresentationKind::RootPositions => (3 * j, "3 × joints"),
            RepresentationKind::RootVelocity => {
                (4 + 3 * j.saturating_sub(1) + self.core.contacts().len(), "4 + 3 × (joints − 1) + contacts")
            }
        };
        if self.core.channels != want {
            return bad(format!("channels {} is not {layout} ({want} for {j} joints)", self.core.channels));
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
        if !s.offsets.is_empty() && s.offsets.len() != j {
            return bad(format!("{j} joints but {} offsets", s.offsets.len()));
        }
        if let Some(i) = s.offsets.iter().position(|o| o.iter().any(|v| !v.is_finite() || v.abs() > 100.0)) {
            return bad(format!("offset of joint {i} is not a finite length within 100 m"));
        }
        for (i, &m) in s.mirror.iter().enumerate() {
            if m >= j || s.mirror[m] != i {
                return bad(format!("mirror of joint {i} is {m}, which does not mirror back"));
            }
        }
        Ok(())
    }
}
