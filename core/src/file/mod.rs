//! Model files read in place, with no allocation: the safetensors header and tensor table
//! ([`SafeTensors`]), the config JSON of its metadata ([`config`]), and a [`WeightSource`]
//! serving the U-Net borrowed views of the file's bytes ([`FileWeights`]). A firmware image
//! holds the file (`include_bytes!`, flash) and the denoiser reads its weights where they lie.

pub mod config;
pub mod json;
pub mod safetensors;

pub use safetensors::{Dtype, SafeTensors, TensorView};

use crate::error::{join, name, Error};
use crate::tensor::{Role, Weight, WeightSource};

/// Suffix of an int8 weight's per-output-channel scales: `X.weight` → `X.weight.scale`.
pub const SCALE_SUFFIX: &str = "scale";

/// The tensors of a model file as weight views over its bytes.
pub struct FileWeights<'a> {
    pub file: SafeTensors<'a>,
}

impl<'a> FileWeights<'a> {
    /// An F32 tensor of exactly `shape` (statistics, the prompt bank's entries).
    pub fn f32_tensor(&self, tensor: &str, shape: &[usize]) -> Result<&'a [f32], Error> {
        let t = self.file.tensor(tensor)?.ok_or(Error::MissingTensor { name: name(tensor) })?;
        if t.shape.as_slice() != shape {
            return Err(Error::TensorShape {
                name: name(tensor),
                expected: crate::error::shape(shape),
                found: t.error_shape(),
            });
        }
        t.f32s(tensor)
    }

    /// The first dimension of tensor `tensor` (a prompt's token count), if it exists.
    pub fn rows(&self, tensor: &str) -> Result<Option<usize>, Error> {
        Ok(self.file.tensor(tensor)?.and_then(|t| t.shape.first().copied()))
    }
}

impl<'a> WeightSource<'a> for FileWeights<'a> {
    fn tensor(&mut self, tensor: &str, expected: &[usize], role: Role) -> Result<Weight<'a>, Error> {
        let t = self.file.tensor(tensor)?.ok_or(Error::MissingTensor { name: name(tensor) })?;
        if t.shape.as_slice() != expected {
            return Err(Error::TensorShape {
                name: name(tensor),
                expected: crate::error::shape(expected),
                found: t.error_shape(),
            });
        }
        Ok(match (t.dtype, role) {
            (Dtype::F32, _) => Weight::F32(t.f32s(tensor)?),
            (Dtype::F16, Role::Matrix { .. }) => Weight::F16(t.f16s(tensor)?),
            (Dtype::I8, Role::Matrix { .. }) => {
                let scale_name = join(tensor, SCALE_SUFFIX);
                let s = self.file.tensor(&scale_name)?.ok_or(Error::MissingTensor { name: scale_name.clone() })?;
                Weight::I8 { q: t.i8s(tensor)?, scale: s.f32s(&scale_name)? }
            }
            (d, _) => return Err(Error::TensorDtype { name: name(tensor), found: d.as_str() }),
        })
    }
}
