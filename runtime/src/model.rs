//! A model file in memory: safetensors with the config in its metadata, every tensor checked
//! against the config at load time.

use crate::config::ModelConfig;
use crate::error::LoadError;
use mofusion_core::error::{name, shape};
use mofusion_core::{Config, Error, UNet, Weight, WeightSource};
use safetensors::tensor::Dtype;
use safetensors::SafeTensors;
use std::collections::{BTreeMap, BTreeSet};
use std::ops::Range;
use std::path::Path;

/// Tensors outside the denoiser: the data statistics used to de-normalise the motion.
pub const STATS_MEAN: &str = "stats.mean";
pub const STATS_STD: &str = "stats.std";

/// One tensor of the file: its data type as stored, shape, and where its values are.
#[derive(Clone, Debug)]
pub struct TensorEntry {
    pub dtype: String,
    pub shape: Vec<usize>,
    /// Range in [`Model::values`] (f32 tensors).
    range: Range<usize>,
}

/// A loaded and validated model.
#[derive(Debug)]
pub struct Model {
    pub config: ModelConfig,
    core: Config,
    /// The values of every tensor, converted to native-endian f32 in one aligned buffer.
    values: Vec<f32>,
    tensors: BTreeMap<String, TensorEntry>,
    file_bytes: usize,
}

/// Serves a [`Model`]'s tensors to the core, recording which ones were asked for.
struct Source<'m> {
    model: &'m Model,
    used: BTreeSet<String>,
}

impl<'m> WeightSource<'m> for Source<'m> {
    fn tensor(&mut self, tensor: &str, expected: &[usize]) -> Result<Weight<'m>, Error> {
        let entry = self.model.tensors.get(tensor).ok_or_else(|| Error::MissingTensor { name: name(tensor) })?;
        if entry.shape != expected {
            return Err(Error::TensorShape {
                name: name(tensor),
                expected: shape(expected),
                found: shape(&entry.shape),
            });
        }
        self.used.insert(tensor.to_string());
        Ok(Weight::F32(&self.model.values[entry.range.clone()]))
    }
}

impl Model {
    /// Read and validate a model file.
    pub fn load(path: impl AsRef<Path>) -> Result<Model, LoadError> {
        let path = path.as_ref();
        let bytes = std::fs::read(path).map_err(|source| LoadError::Io { path: path.to_path_buf(), source })?;
        Model::from_bytes(&bytes)
    }

    /// Parse and validate a model file's bytes.
    pub fn from_bytes(bytes: &[u8]) -> Result<Model, LoadError> {
        let st =
            SafeTensors::deserialize(bytes).map_err(|e| LoadError::Format { reason: describe(&e, bytes.len()) })?;
        let (_, meta) = SafeTensors::read_metadata(bytes).map_err(|e| LoadError::Format { reason: e.to_string() })?;
        let json = meta.metadata().as_ref().and_then(|m| m.get("config")).ok_or(LoadError::NoConfig)?;
        let config = ModelConfig::from_json(json)?;
        let core = config.to_core()?;

        let mut names: Vec<String> = st.names().into_iter().map(String::from).collect();
        names.sort();
        let total: usize =
            names.iter().map(|n| st.tensor(n).map(|t| t.shape().iter().product::<usize>()).unwrap_or(0)).sum();
        let mut values = Vec::with_capacity(total);
        let mut tensors = BTreeMap::new();
        for n in names {
            let view = st.tensor(&n).map_err(|e| LoadError::Format { reason: e.to_string() })?;
            if view.dtype() != Dtype::F32 {
                return Err(LoadError::Dtype { name: n, dtype: format!("{:?}", view.dtype()) });
            }
            let start = values.len();
            values.extend(view.data().chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])));
            let entry = TensorEntry { dtype: "F32".into(), shape: view.shape().to_vec(), range: start..values.len() };
            tensors.insert(n, entry);
        }
        let model = Model { config, core, values, tensors, file_bytes: bytes.len() };
        model.validate()?;
        Ok(model)
    }

    /// Every tensor the config implies is present with its shape, and nothing else is there.
    fn validate(&self) -> Result<(), LoadError> {
        let mut src = Source { model: self, used: BTreeSet::new() };
        UNet::load(&self.core, &mut src)?;
        let c = self.core.channels;
        for stat in [STATS_MEAN, STATS_STD] {
            src.tensor(stat, &[c])?;
        }
        if let Some(extra) = self.tensors.keys().find(|n| !src.used.contains(*n)) {
            return Err(LoadError::UnexpectedTensor { name: extra.clone() });
        }
        if let Some(i) = self.stats_std().iter().position(|&s| !(s > 0.0 && s.is_finite())) {
            return Err(LoadError::Model(Error::NonFinite {
                what: "stats.std (must be positive and finite)",
                index: i,
            }));
        }
        Ok(())
    }

    /// The denoiser over this model's weights.
    pub fn unet(&self) -> Result<UNet<'_>, LoadError> {
        let mut src = Source { model: self, used: BTreeSet::new() };
        Ok(UNet::load(&self.core, &mut src)?)
    }

    pub fn core_config(&self) -> &Config {
        &self.core
    }

    /// The per-channel mean of the training data `[channels]`.
    pub fn stats_mean(&self) -> &[f32] {
        &self.values[self.tensors[STATS_MEAN].range.clone()]
    }

    /// The per-channel standard deviation of the training data `[channels]`.
    pub fn stats_std(&self) -> &[f32] {
        &self.values[self.tensors[STATS_STD].range.clone()]
    }

    pub fn tensors(&self) -> &BTreeMap<String, TensorEntry> {
        &self.tensors
    }

    /// Parameters of the denoiser (every tensor but the statistics).
    pub fn parameters(&self) -> usize {
        self.tensors
            .iter()
            .filter(|(n, _)| !n.starts_with("stats."))
            .map(|(_, t)| t.shape.iter().product::<usize>())
            .sum()
    }

    pub fn file_bytes(&self) -> usize {
        self.file_bytes
    }
}

fn describe(e: &safetensors::SafeTensorError, len: usize) -> String {
    use safetensors::SafeTensorError as E;
    match e {
        E::HeaderTooSmall => format!("{len} bytes is too short for a safetensors header (truncated?)"),
        E::InvalidHeaderLength => format!("the header length runs past the end of the {len}-byte file (truncated?)"),
        E::MetadataIncompleteBuffer => {
            format!("the tensor data does not end where the file ends ({len} bytes): truncated or padded")
        }
        other => other.to_string(),
    }
}
