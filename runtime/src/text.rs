//! Text-encoder files: safetensors with the encoder's config in `__metadata__["config"]`,
//! tensors named as `mofusion_core::text::encoder` documents (`mofusion-export text-encoder`
//! writes them from a BERT or CLIP checkpoint).

use crate::error::LoadError;
use crate::store::{TensorEntry, TensorStore};
use mofusion_core::text::{TextArch, TextEncoder, TextEncoderConfig};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

pub const TEXT_ARCHITECTURE: &str = "mofusion-text-encoder";

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct TextModelConfig {
    pub format_version: u32,
    pub architecture: String,
    #[serde(default)]
    pub name: String,
    /// `bert` or `clip`.
    pub arch: String,
    pub vocab: usize,
    pub width: usize,
    pub layers: usize,
    pub heads: usize,
    pub ffn: usize,
    pub max_positions: usize,
    #[serde(default)]
    pub types: usize,
    pub eps: f64,
}

impl TextModelConfig {
    pub fn to_core(&self) -> Result<TextEncoderConfig, LoadError> {
        let bad = |path: &str, reason: String| LoadError::ConfigJson { path: path.into(), reason };
        if self.architecture != TEXT_ARCHITECTURE {
            return Err(bad("architecture", format!("`{}` is not `{TEXT_ARCHITECTURE}`", self.architecture)));
        }
        let arch = match self.arch.as_str() {
            "bert" => TextArch::Bert,
            "clip" => TextArch::Clip,
            other => return Err(bad("arch", format!("`{other}` is not bert or clip"))),
        };
        let c = TextEncoderConfig {
            arch,
            vocab: self.vocab,
            width: self.width,
            layers: self.layers,
            heads: self.heads,
            ffn: self.ffn,
            max_positions: self.max_positions,
            types: self.types,
            eps: self.eps,
        };
        c.validate()?;
        Ok(c)
    }
}

#[derive(Debug)]
pub struct TextModel {
    pub config: TextModelConfig,
    core: TextEncoderConfig,
    store: TensorStore,
}

impl TextModel {
    pub fn load(path: impl AsRef<Path>) -> Result<TextModel, LoadError> {
        let path = path.as_ref();
        let bytes = std::fs::read(path).map_err(|source| LoadError::Io { path: path.to_path_buf(), source })?;
        TextModel::from_bytes(&bytes)
    }

    pub fn from_bytes(bytes: &[u8]) -> Result<TextModel, LoadError> {
        let store = TensorStore::from_bytes(bytes)?;
        let json = store.metadata.get("config").ok_or(LoadError::NoConfig)?;
        let config: TextModelConfig = serde_json::from_str(json)
            .map_err(|e| LoadError::ConfigJson { path: "(text encoder)".into(), reason: e.to_string() })?;
        let core = config.to_core()?;
        let mut src = store.source();
        TextEncoder::load(core, &mut src)?;
        if let Some(extra) = store.first_unused(&src.used) {
            return Err(LoadError::UnexpectedTensor { name: extra.to_string() });
        }
        Ok(TextModel { config, core, store })
    }

    pub fn encoder(&self) -> Result<TextEncoder<'_>, LoadError> {
        Ok(TextEncoder::load(self.core, &mut self.store.source())?)
    }

    pub fn core_config(&self) -> &TextEncoderConfig {
        &self.core
    }

    pub fn tensors(&self) -> &BTreeMap<String, TensorEntry> {
        &self.store.tensors
    }
}
