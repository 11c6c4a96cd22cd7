//! A model file in memory: safetensors with the config in its metadata, every tensor checked
//! against the config at load time.

use crate::config::ModelConfig;
use crate::error::LoadError;
use half::f16;
use mofusion_core::error::{name, shape};
use mofusion_core::{Config, Error, Role, UNet, Weight, WeightSource};
use safetensors::tensor::Dtype;
use safetensors::SafeTensors;
use std::collections::{BTreeMap, BTreeSet};
use std::ops::Range;
use std::path::Path;

/// Tensors outside the denoiser: the data statistics used to de-normalise the motion.
pub const STATS_MEAN: &str = "stats.mean";
pub const STATS_STD: &str = "stats.std";

/// Where a tensor's values are: a range of the buffer of its type.
#[derive(Clone, Debug)]
enum Storage {
    F32(Range<usize>),
    F16(Range<usize>),
    I8(Range<usize>),
}

/// One tensor of the file: its data type as stored, shape, and where its values are.
#[derive(Clone, Debug)]
pub struct TensorEntry {
    pub dtype: String,
    pub shape: Vec<usize>,
    storage: Storage,
}

/// Suffix of the per-output-channel scales of an int8 weight: `X.weight` → `X.weight.scale`.
pub const SCALE_SUFFIX: &str = ".scale";

/// A loaded and validated model.
#[derive(Debug)]
pub struct Model {
    pub config: ModelConfig,
    core: Config,
    /// The values of every tensor, native-endian and aligned, one buffer per stored type.
    f32s: Vec<f32>,
    f16s: Vec<f16>,
    i8s: Vec<i8>,
    tensors: BTreeMap<String, TensorEntry>,
    file_bytes: usize,
}

/// Serves a [`Model`]'s tensors to the core, recording which ones were asked for.
struct Source<'m> {
    model: &'m Model,
    used: BTreeSet<String>,
}

impl<'m> WeightSource<'m> for Source<'m> {
    fn tensor(&mut self, tensor: &str, expected: &[usize], _role: Role) -> Result<Weight<'m>, Error> {
        let entry = self.model.tensors.get(tensor).ok_or_else(|| Error::MissingTensor { name: name(tensor) })?;
        if entry.shape != expected {
            return Err(Error::TensorShape {
                name: name(tensor),
                expected: shape(expected),
                found: shape(&entry.shape),
            });
        }
        self.used.insert(tensor.to_string());
        let m = self.model;
        Ok(match &entry.storage {
            Storage::F32(r) => Weight::F32(&m.f32s[r.clone()]),
            Storage::F16(r) => Weight::F16(&m.f16s[r.clone()]),
            Storage::I8(r) => {
                let scale_name = format!("{tensor}{SCALE_SUFFIX}");
                let scale = match m.tensors.get(&scale_name).map(|e| &e.storage) {
                    Some(Storage::F32(sr)) => &m.f32s[sr.clone()],
                    Some(_) => return Err(Error::TensorDtype { name: name(&scale_name), found: "not F32" }),
                    None => return Err(Error::MissingTensor { name: name(&scale_name) }),
                };
                self.used.insert(scale_name);
                Weight::I8 { q: &m.i8s[r.clone()], scale }
            }
        })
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
        let (mut f32s, mut f16s, mut i8s) = (Vec::with_capacity(total), Vec::new(), Vec::new());
        let mut tensors = BTreeMap::new();
        for n in names {
            let view = st.tensor(&n).map_err(|e| LoadError::Format { reason: e.to_string() })?;
            let data = view.data();
            let storage = match view.dtype() {
                Dtype::F32 => {
                    let start = f32s.len();
                    f32s.extend(data.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])));
                    Storage::F32(start..f32s.len())
                }
                Dtype::F16 => {
                    let start = f16s.len();
                    f16s.extend(data.chunks_exact(2).map(|b| f16::from_bits(u16::from_le_bytes([b[0], b[1]]))));
                    Storage::F16(start..f16s.len())
                }
                Dtype::I8 => {
                    let start = i8s.len();
                    i8s.extend(data.iter().map(|&b| b as i8));
                    Storage::I8(start..i8s.len())
                }
                other => return Err(LoadError::Dtype { name: n, dtype: format!("{other:?}") }),
            };
            let entry = TensorEntry { dtype: format!("{:?}", view.dtype()), shape: view.shape().to_vec(), storage };
            tensors.insert(n, entry);
        }
        let model = Model { config, core, f32s, f16s, i8s, tensors, file_bytes: bytes.len() };
        model.validate()?;
        Ok(model)
    }

    /// Every tensor the config implies is present with its shape, and nothing else is there.
    fn validate(&self) -> Result<(), LoadError> {
        let mut src = Source { model: self, used: BTreeSet::new() };
        UNet::load(&self.core, &mut src)?;
        let c = self.core.channels;
        for stat in [STATS_MEAN, STATS_STD] {
            mofusion_core::tensor::f32_tensor(&mut src, stat, &[c])?;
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

    fn f32_values(&self, tensor: &str) -> &[f32] {
        match &self.tensors[tensor].storage {
            Storage::F32(r) => &self.f32s[r.clone()],
            _ => &[], // validate() made sure the statistics are F32
        }
    }

    /// The per-channel mean of the training data `[channels]`.
    pub fn stats_mean(&self) -> &[f32] {
        self.f32_values(STATS_MEAN)
    }

    /// The per-channel standard deviation of the training data `[channels]`.
    pub fn stats_std(&self) -> &[f32] {
        self.f32_values(STATS_STD)
    }

    pub fn tensors(&self) -> &BTreeMap<String, TensorEntry> {
        &self.tensors
    }

    /// Parameters of the denoiser (every tensor but the statistics and int8 scales).
    pub fn parameters(&self) -> usize {
        self.tensors
            .iter()
            .filter(|(n, _)| !n.starts_with("stats.") && !n.ends_with(SCALE_SUFFIX))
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
