//! Weight views borrowed from a model file's bytes, and the trait the U-Net loads them through.

use crate::error::{name, Error};
use half::f16;

/// One weight tensor as the model file stores it, in PyTorch's layout.
#[derive(Clone, Copy, Debug)]
pub enum Weight<'w> {
    F32(&'w [f32]),
    F16(&'w [f16]),
    /// Symmetric int8 with one f32 scale per output channel: w = q · scale[out].
    I8 {
        q: &'w [i8],
        scale: &'w [f32],
    },
}

impl<'w> Weight<'w> {
    /// Number of elements.
    pub fn len(&self) -> usize {
        match self {
            Weight::F32(d) => d.len(),
            Weight::F16(d) => d.len(),
            Weight::I8 { q, .. } => q.len(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The stored type's name, as in safetensors (`F32`, `F16`, `I8`).
    pub fn dtype(&self) -> &'static str {
        match self {
            Weight::F32(_) => "F32",
            Weight::F16(_) => "F16",
            Weight::I8 { .. } => "I8",
        }
    }

    /// The values as f32, for tensors that are always stored in f32 (biases, norms).
    pub fn as_f32(&self) -> Option<&'w [f32]> {
        match *self {
            Weight::F32(d) => Some(d),
            _ => None,
        }
    }
}

/// What a tensor is to the model: what it may be stored as.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Role {
    /// A weight matrix or convolution kernel: f32, f16 or int8, whose output channels run
    /// along dimension `out_axis` (0 for Linear and Conv1d, 1 for ConvTranspose1d).
    Matrix { out_axis: usize },
    /// A bias, norm parameter or statistic: always f32.
    Vector,
}

/// Where the U-Net gets its tensors: a model file in `runtime`, a `static` table in firmware.
pub trait WeightSource<'w> {
    /// The tensor called `name` with exactly `shape`, holding `shape.iter().product()` values
    /// (an int8 tensor with its per-output-channel scales). Fails with
    /// [`Error::MissingTensor`] or [`Error::TensorShape`] naming it otherwise.
    fn tensor(&mut self, name: &str, shape: &[usize], role: Role) -> Result<Weight<'w>, Error>;

    /// The first of `count` consecutive slots for one layer's weight matrices (a Linear's one,
    /// a convolution's one per tap), when this source numbers them ([`Numbered`]): a backend
    /// keeps a packed copy of each matrix at its slot. `None` (the default): not numbered.
    fn slots(&mut self, count: usize) -> Option<u32> {
        let _ = count;
        None
    }
}

/// `src` with every weight matrix it hands out numbered in load order, from `next` on.
pub struct Numbered<'s, S> {
    pub src: &'s mut S,
    pub next: u32,
}

impl<'w, S: WeightSource<'w>> WeightSource<'w> for Numbered<'_, S> {
    fn tensor(&mut self, name: &str, shape: &[usize], role: Role) -> Result<Weight<'w>, Error> {
        self.src.tensor(name, shape, role)
    }

    fn slots(&mut self, count: usize) -> Option<u32> {
        let first = self.next;
        self.next += count as u32;
        Some(first)
    }
}

/// A tensor that must be f32 (biases, norms, embeddings stay f32 in every weight type).
pub fn f32_tensor<'w>(src: &mut impl WeightSource<'w>, tensor: &str, shape: &[usize]) -> Result<&'w [f32], Error> {
    let w = src.tensor(tensor, shape, Role::Vector)?;
    w.as_f32().ok_or(Error::TensorDtype { name: name(tensor), found: w.dtype() })
}

/// A weight matrix or kernel in any weight type; an int8 one must carry one scale per output
/// channel (`shape[out_axis]` of them).
pub fn weight_tensor<'w>(
    src: &mut impl WeightSource<'w>,
    tensor: &str,
    shape: &[usize],
    out_axis: usize,
) -> Result<Weight<'w>, Error> {
    let w = src.tensor(tensor, shape, Role::Matrix { out_axis })?;
    let outputs = shape[out_axis];
    if let Weight::I8 { scale, .. } = w {
        if scale.len() != outputs && !(scale.is_empty() && shape.iter().product::<usize>() == 0) {
            return Err(Error::TensorShape {
                name: crate::error::join(tensor, "scale"),
                expected: crate::error::shape(&[outputs]),
                found: crate::error::shape(&[scale.len()]),
            });
        }
    }
    Ok(w)
}

/// Records every `(name, shape)` the model asks for and hands out empty views: the list of
/// tensors a config implies, for validation and conversion. The U-Net built with it is only
/// a by-product and must not be run.
pub struct SpecRecorder<F: FnMut(&str, &[usize], Role)> {
    pub visit: F,
}

impl<'w, F: FnMut(&str, &[usize], Role)> WeightSource<'w> for SpecRecorder<F> {
    fn tensor(&mut self, name: &str, shape: &[usize], role: Role) -> Result<Weight<'w>, Error> {
        (self.visit)(name, shape, role);
        Ok(Weight::F32(&[]))
    }
}

/// A table of `N` deterministic values in [−0.5, 0.5) (xorshift64 from `seed`), for
/// [`SeededWeights`]; a `const fn`, so the table can be a `static` of a firmware image.
pub const fn seeded_table<const N: usize>(seed: u64) -> [f32; N] {
    let mut t = [0.0f32; N];
    let mut s = seed | 1;
    let mut i = 0;
    while i < N {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        t[i] = ((s >> 40) as f32) / ((1u64 << 24) as f32) - 0.5;
        i += 1;
    }
    t
}

/// Weights for a self-test on any target: every tensor is a window of one table, placed by a
/// hash of its name, so a build that computes the denoiser differently from the host's gives
/// a different output (`ensure_no_std/` checks its ε̂ against the host's this way).
pub struct SeededWeights<'w> {
    pub table: &'w [f32],
}

impl<'w> WeightSource<'w> for SeededWeights<'w> {
    fn tensor(&mut self, tensor: &str, shape: &[usize], _role: Role) -> Result<Weight<'w>, Error> {
        let n: usize = shape.iter().product();
        if n > self.table.len() {
            return Err(Error::MissingTensor { name: name(tensor) });
        }
        // FNV-1a of the name picks the window
        let hash = tensor.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| (h ^ b as u64).wrapping_mul(0x100_0000_01b3));
        let start = (hash % (self.table.len() - n + 1) as u64) as usize;
        Ok(Weight::F32(&self.table[start..start + n]))
    }
}
