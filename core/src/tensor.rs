//! Weight views borrowed from a model file's bytes, and the trait the U-Net loads them through.

use crate::error::Error;

/// One weight tensor as the model file stores it, in PyTorch's layout.
#[derive(Clone, Copy, Debug)]
pub enum Weight<'w> {
    F32(&'w [f32]),
}

impl<'w> Weight<'w> {
    /// Number of elements.
    pub fn len(&self) -> usize {
        match self {
            Weight::F32(d) => d.len(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The values as f32.
    pub fn f32(&self) -> &'w [f32] {
        match *self {
            Weight::F32(d) => d,
        }
    }
}

/// Where the U-Net gets its tensors: a model file in `runtime`, a `static` table in firmware.
pub trait WeightSource<'w> {
    /// The tensor called `name` with exactly `shape`, holding `shape.iter().product()` values.
    /// Fails with [`Error::MissingTensor`] or [`Error::TensorShape`] naming it otherwise.
    fn tensor(&mut self, name: &str, shape: &[usize]) -> Result<Weight<'w>, Error>;
}

/// Records every `(name, shape)` the model asks for and hands out empty views: the list of
/// tensors a config implies, for validation and conversion. The U-Net built with it is only
/// a by-product and must not be run.
pub struct SpecRecorder<F: FnMut(&str, &[usize])> {
    pub visit: F,
}

impl<'w, F: FnMut(&str, &[usize])> WeightSource<'w> for SpecRecorder<F> {
    fn tensor(&mut self, name: &str, shape: &[usize]) -> Result<Weight<'w>, Error> {
        (self.visit)(name, shape);
        Ok(Weight::F32(&[]))
    }
}
