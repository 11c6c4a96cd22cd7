//! A model file in memory: safetensors with the config in its metadata, every tensor checked
//! against the config at load time.

pub mod config;
pub mod tensors;
pub mod text_encoder;

use crate::error::LoadError;
use crate::model::tensors::TensorStore;
pub use crate::model::tensors::{TensorEntry, SCALE_SUFFIX};
use config::ModelConfig;
use mofusion_core::tensor::f32_tensor;
use mofusion_core::{Config, Error, UNet};
use std::collections::BTreeMap;
use std::path::Path;

/// Tensors outside the denoiser: the data statistics used to de-normalise the motion.
pub const STATS_MEAN: &str = "stats.mean";
pub const STATS_STD: &str = "stats.std";
/// The largest magnitude of a motion statistic (metres, radians, contact values).
pub const MAX_STAT: f32 = 1e4;

/// The tensor of prompt-bank entry `i`.
pub fn prompt_tensor(i: usize) -> String {
    format!("prompt_bank.{i}")
}

/// A prompt the model file's bank does not hold; `known` lists those it does.
#[derive(Debug, Clone, PartialEq)]
pub struct PromptError {
    pub name: String,
    pub known: Vec<String>,
}

/// A bank longer than this is named by its prompts nearest the one asked for (a shipped bank
/// holds 156: every one of them is a screenful).
const PROMPTS_NAMED: usize = 10;

impl PromptError {
    /// The bank's prompts nearest the one asked for — the most words in common for the words
    /// of both (Jaccard's index of the two sets of words), bank order among equals — at most
    /// [`PROMPTS_NAMED`].
    fn nearest(&self) -> Vec<&str> {
        let words = |s: &str| -> std::collections::BTreeSet<String> {
            s.split_whitespace().map(|w| w.to_lowercase()).collect()
        };
        let asked = words(&self.name);
        let mut scored: Vec<(f64, usize)> = (self.known.iter().enumerate())
            .map(|(i, k)| {
                let k = words(k);
                let shared = k.intersection(&asked).count();
                (shared as f64 / (k.len() + asked.len() - shared).max(1) as f64, i)
            })
            .collect();
        scored.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
        scored.iter().take(PROMPTS_NAMED).map(|&(_, i)| self.known[i].as_str()).collect()
    }
}

impl std::fmt::Display for PromptError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.known.is_empty() {
            write!(f, "unknown prompt `{}`: this model file has no prompt bank", self.name)
        } else if self.known.len() <= PROMPTS_NAMED {
            write!(f, "unknown prompt `{}`; the prompt bank holds: {}", self.name, self.known.join(", "))
        } else {
            write!(
                f,
                "unknown prompt `{}`; the prompt bank holds: {} (the {} nearest of {}; `mofusion info MODEL` lists \
                 every one)",
                self.name,
                self.nearest().join(", "),
                PROMPTS_NAMED,
                self.known.len()
            )
        }
    }
}

impl std::error::Error for PromptError {}

/// A loaded and validated model.
#[derive(Debug)]
pub struct Model {
    pub config: ModelConfig,
    store: TensorStore,
    /// `prompt_tensor(i)` of every bank entry (so that a lookup allocates nothing).
    prompt_tensors: Vec<String>,
}

impl Model {
    /// Read and validate a model file.
    pub fn load(path: impl AsRef<Path>) -> Result<Model, LoadError> {
        let path = path.as_ref();
        let bytes = crate::read::read_capped(path, crate::read::MAX_MODEL_BYTES)
            .map_err(|source| LoadError::Io { path: path.to_path_buf(), source })?;
        Model::from_bytes(&bytes)
    }

    /// Parse and validate a model file's bytes (copied into the model).
    pub fn from_bytes(bytes: &[u8]) -> Result<Model, LoadError> {
        Model::from_store(TensorStore::from_bytes(bytes)?)
    }

    /// Parse and validate a model image that stays where it is (`include_bytes!`, a
    /// memory-mapped file, flash): the weights are views of `image`, not copies, when it and
    /// its tensors are aligned (see [`Model::in_place`]).
    pub fn from_static(image: &'static [u8]) -> Result<Model, LoadError> {
        Model::from_store(TensorStore::from_image(image)?)
    }

    /// Whether the weights are views of a borrowed image ([`Model::from_static`]).
    pub fn in_place(&self) -> bool {
        self.store.in_place
    }

    fn from_store(store: TensorStore) -> Result<Model, LoadError> {
        let json = store.metadata.get("config").ok_or(LoadError::NoConfig)?;
        let config = ModelConfig::from_json(json)?;
        let prompt_tensors = (0..config.file.prompts.len()).map(prompt_tensor).collect();
        let model = Model { config, store, prompt_tensors };
        model.validate()?;
        Ok(model)
    }

    /// Every tensor the config implies is present with its shape, and nothing else is there.
    fn validate(&self) -> Result<(), LoadError> {
        let mut src = self.store.source();
        UNet::load(&self.config.core, &mut src)?;
        let c = self.config.core.channels;
        for stat in [STATS_MEAN, STATS_STD] {
            f32_tensor(&mut src, stat, &[c])?;
        }
        let width = self.config.core.conditioning.input_dim;
        for (i, name) in self.config.file.prompts.iter().enumerate() {
            let tensor = prompt_tensor(i);
            let tokens = self.store.tensors.get(&tensor).map(|t| t.shape.first().copied().unwrap_or(0));
            match tokens {
                Some(n) if n > 0 => {
                    f32_tensor(&mut src, &tensor, &[n, width])?;
                }
                _ => return Err(LoadError::Model(Error::MissingTensor { name: mofusion_core::error::name(&tensor) })),
            }
            if self.config.file.prompts[..i].contains(name) {
                return Err(LoadError::ConfigJson {
                    path: "prompts".into(),
                    reason: format!("`{name}` is listed twice"),
                });
            }
        }
        if let Some(extra) = self.store.first_unused(&src.used) {
            return Err(LoadError::UnexpectedTensor { name: extra.to_string() });
        }
        // a NaN or infinite weight, statistic or scale makes every output NaN: refused here
        for (name, entry) in self.tensors() {
            if let Some(index) = self.store.first_non_finite(name) {
                return Err(LoadError::NonFinite { name: name.clone(), index, shape: entry.shape.clone() });
            }
        }
        if let Some(i) = self.stats_std().iter().position(|&s| !(s > 0.0 && s.is_finite())) {
            return Err(LoadError::Model(Error::NonFinite {
                what: "stats.std (must be positive and finite)",
                index: i,
            }));
        }
        // statistics far outside any motion's make the de-normalised output overflow
        mofusion_core::error::check_bounded("stats.std", self.stats_std(), MAX_STAT)?;
        mofusion_core::error::check_bounded("stats.mean", self.stats_mean(), MAX_STAT)?;
        Ok(())
    }

    /// The prompt bank's entry `name`: text-encoder features `[tokens, input_dim]` and the
    /// token count; the error lists the known prompts.
    pub fn prompt(&self, name: &str) -> Result<(&[f32], usize), PromptError> {
        let prompts = &self.config.file.prompts;
        match prompts.iter().position(|p| p == name) {
            Some(i) => {
                let t = &self.prompt_tensors[i];
                let values = self.store.f32_values(t);
                Ok((values, self.store.tensors[t].shape[0]))
            }
            None => Err(PromptError { name: name.to_string(), known: prompts.clone() }),
        }
    }

    /// The denoiser over this model's weights.
    /// (The file was validated at load, so only a core error can come back.)
    pub fn unet(&self) -> Result<UNet<'_>, Error> {
        UNet::load(&self.config.core, &mut self.store.source())
    }

    pub fn core_config(&self) -> &Config {
        &self.config.core
    }

    /// The per-channel mean of the training data `[channels]`.
    pub fn stats_mean(&self) -> &[f32] {
        self.store.f32_values(STATS_MEAN)
    }

    /// The per-channel standard deviation of the training data `[channels]`.
    pub fn stats_std(&self) -> &[f32] {
        self.store.f32_values(STATS_STD)
    }

    pub fn tensors(&self) -> &BTreeMap<String, TensorEntry> {
        &self.store.tensors
    }

    /// Parameters of the denoiser (every tensor but the statistics and int8 scales).
    pub fn parameters(&self) -> usize {
        self.store
            .tensors
            .iter()
            .filter(|(n, _)| !n.starts_with("stats.") && !n.starts_with("prompt_bank.") && !n.ends_with(SCALE_SUFFIX))
            .map(|(_, t)| t.shape.iter().product::<usize>())
            .sum()
    }

    pub fn file_bytes(&self) -> usize {
        self.store.file_bytes
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_long_bank_is_named_by_its_nearest_prompts() {
        let known: Vec<String> =
            (0..30).map(|i| format!("a person walks style{i}")).chain(["a person runs normally".into()]).collect();
        let e = PromptError { name: "a person runs fast".into(), known };
        let text = e.to_string();
        assert!(
            text.starts_with(
                "unknown prompt `a person runs fast`; the prompt bank holds: a person runs normally, a person walks style0, "
            ),
            "{text}"
        );
        assert!(
            text.ends_with("a person walks style8 (the 10 nearest of 31; `mofusion info MODEL` lists every one)"),
            "{text}"
        );
    }
}
