//! Errors of loading and running a model file.

use std::fmt;
use std::path::PathBuf;

#[derive(Debug)]
pub enum LoadError {
    /// The file could not be read.
    Io { path: PathBuf, source: std::io::Error },
    /// Not a complete safetensors file (truncated, a broken header, offsets out of range).
    Format { reason: String },
    /// No `config` entry in the safetensors `__metadata__`.
    NoConfig,
    /// The config JSON does not parse or has a field of the wrong type; `path` names the field.
    ConfigJson { path: String, reason: String },
    /// The config or the tensors are inconsistent (from the core: a field out of range, a
    /// missing or mis-shaped tensor).
    Model(mofusion_core::Error),
    /// The file holds a tensor the config does not imply.
    UnexpectedTensor { name: String },
    /// A tensor's data type is not one this runtime runs.
    Dtype { name: String, dtype: String },
    /// The skeleton tables disagree with each other or with the channel count.
    Skeleton { reason: String },
    /// A tensor holds a NaN or an infinity (at flat `index`).
    NonFinite { name: String, index: usize, shape: Vec<usize> },
}

impl fmt::Display for LoadError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            LoadError::Io { path, source } => write!(f, "cannot read {}: {source}", path.display()),
            LoadError::Format { reason } => write!(f, "not a valid safetensors model file: {reason}"),
            LoadError::NoConfig => write!(f, "the model file has no `config` entry in its safetensors metadata"),
            LoadError::ConfigJson { path, reason } => write!(f, "config field `{path}`: {reason}"),
            LoadError::Model(e) => write!(f, "{e}"),
            LoadError::UnexpectedTensor { name } => {
                write!(f, "tensor `{name}` is not part of the model its config describes")
            }
            LoadError::Dtype { name, dtype } => {
                write!(f, "tensor `{name}` has data type {dtype}; model files hold F32, F16 and I8 (with scales)")
            }
            LoadError::Skeleton { reason } => write!(f, "skeleton: {reason}"),
            LoadError::NonFinite { name, index, shape } => {
                write!(f, "tensor `{name}` {shape:?} holds a NaN or infinite value at flat index {index}")
            }
        }
    }
}

impl std::error::Error for LoadError {}

impl From<mofusion_core::Error> for LoadError {
    fn from(e: mofusion_core::Error) -> Self {
        LoadError::Model(e)
    }
}
