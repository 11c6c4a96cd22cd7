//! The one error type of the core. Messages say what went wrong, where, and with which values.

use core::fmt;

/// A tensor or field name carried by an error, without allocation.
pub type Name = heapless::String<96>;

/// Build a [`Name`] from a `&str`, cutting it at the capacity (names here are far shorter).
pub fn name(s: &str) -> Name {
    let mut n = Name::new();
    for c in s.chars() {
        if n.push(c).is_err() {
            break;
        }
    }
    n
}

/// `prefix.suffix` as a tensor or module name (`join("downs", 2)`, `join(&level, "conv")`):
/// the one name builder of the crate.
pub fn join(prefix: impl fmt::Display, suffix: impl fmt::Display) -> Name {
    use core::fmt::Write;
    let mut n = Name::new();
    // Names are built from the module tree and stay far below the capacity.
    let _ = write!(n, "{prefix}.{suffix}");
    n
}

/// A tensor shape as reported in errors.
pub type Shape = heapless::Vec<usize, 4>;

/// Build a [`Shape`] from a slice (at most four dimensions are kept).
pub fn shape(dims: &[usize]) -> Shape {
    let mut s = Shape::new();
    for &d in dims.iter().take(4) {
        let _ = s.push(d);
    }
    s
}

#[derive(Debug, Clone, PartialEq)]
pub enum Error {
    /// A config field is out of range or inconsistent with another.
    Config { field: &'static str, reason: &'static str, value: f64 },
    /// The model needs a tensor that the weight source does not have.
    MissingTensor { name: Name },
    /// A tensor exists with another shape than the config implies.
    TensorShape { name: Name, expected: Shape, found: Shape },
    /// A tensor exists with a data type this build cannot use.
    TensorDtype { name: Name, found: &'static str },
    /// The frame count is zero or not a multiple of the U-Net's downsampling factor.
    Frames { frames: usize, multiple: usize },
    /// More frames or context tokens than the workspace was planned for.
    ExceedsPlan { what: &'static str, requested: usize, planned: usize },
    /// A caller buffer has the wrong length.
    BufferLength { what: &'static str, expected: usize, found: usize },
    /// A value is NaN or infinite.
    NonFinite { what: &'static str, index: usize },
    /// A tokenizer's vocabulary cannot be used.
    Vocabulary { reason: &'static str },
    /// A finite value beyond what a model can take (`limit` in magnitude).
    Magnitude { what: &'static str, index: usize, value: f32, limit: f32 },
    /// The sampler's motion stopped being finite at step `step` (timestep `t`).
    Diverged { step: usize, t: u32 },
    /// The timestep is outside `0..steps`.
    Timestep { t: u32, steps: u32 },
    /// The context is missing, empty, all masked, or given to a model without conditioning.
    Context { reason: &'static str },
    /// A sampling request field is out of range (steps, η, guidance, …).
    Request { field: &'static str, reason: &'static str },
    /// A model file's bytes are not a well-formed safetensors file (`offset`: where).
    File { reason: &'static str, offset: usize },
    /// A tensor cannot be viewed in place.
    Misaligned { name: Name, reason: &'static str },
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::Config { field, reason, value } => {
                // 1e300 in full is 301 digits: large and tiny values in exponent form
                if value.abs() >= 1e9 || (*value != 0.0 && value.abs() < 1e-4) {
                    write!(f, "config field `{field}` = {value:e}: {reason}")
                } else {
                    write!(f, "config field `{field}` = {value}: {reason}")
                }
            }
            Error::MissingTensor { name } => write!(f, "missing tensor `{name}`"),
            Error::TensorShape { name, expected, found } => {
                write!(f, "tensor `{name}` has shape {found:?}, the config implies {expected:?}")
            }
            Error::TensorDtype { name, found } => {
                write!(f, "tensor `{name}` has data type {found}; biases, norms and embeddings must be F32")
            }
            Error::Frames { frames, multiple } => write!(
                f,
                "{frames} frames: the denoiser takes a positive multiple of {multiple} \
                 (the sampler pads and crops)"
            ),
            Error::ExceedsPlan { what, requested, planned } => {
                write!(f, "{requested} {what} requested, the workspace was planned for at most {planned}")
            }
            Error::BufferLength { what, expected, found } => {
                write!(f, "{what} has {found} values, expected {expected}")
            }
            Error::NonFinite { what, index } => {
                write!(f, "{what} holds a NaN or infinite value at index {index}")
            }
            Error::Magnitude { what, index, value, limit } => {
                write!(f, "{what} holds {value:e} at index {index}, beyond ±{limit:e}: not a value a model takes")
            }
            Error::Vocabulary { reason } => write!(f, "the vocabulary {reason}"),
            Error::Diverged { step, t } => write!(
                f,
                "the motion is no longer finite after sampler step {step} (t = {t}): the request's numbers \
                 (condition, guidance, η, known motion) are beyond what the model can take"
            ),
            Error::Timestep { t, steps } => {
                write!(f, "timestep {t} is outside 0..{steps}")
            }
            Error::Context { reason } => write!(f, "context: {reason}"),
            Error::Request { field, reason } => write!(f, "request `{field}`: {reason}"),
            Error::File { reason, offset } => write!(f, "not a valid model file: {reason} (at byte {offset})"),
            Error::Misaligned { name, reason } => write!(f, "tensor `{name}` cannot be read in place: {reason}"),
        }
    }
}

/// Fail with [`Error::NonFinite`] at the first NaN or infinity of `xs`.
pub fn check_finite(what: &'static str, xs: &[f32]) -> Result<(), Error> {
    match xs.iter().position(|x| !x.is_finite()) {
        Some(index) => Err(Error::NonFinite { what, index }),
        None => Ok(()),
    }
}

/// Fail with [`Error::NonFinite`] or [`Error::Magnitude`] at the first value of `xs` that is
/// not finite or whose magnitude exceeds `limit`.
pub fn check_bounded(what: &'static str, xs: &[f32], limit: f32) -> Result<(), Error> {
    check_finite(what, xs)?;
    match xs.iter().position(|x| x.abs() > limit) {
        Some(index) => Err(Error::Magnitude { what, index, value: xs[index], limit }),
        None => Ok(()),
    }
}

/// Fail with [`Error::BufferLength`] unless `found == expected`.
pub fn check_len(what: &'static str, expected: usize, found: usize) -> Result<(), Error> {
    if expected == found {
        Ok(())
    } else {
        Err(Error::BufferLength { what, expected, found })
    }
}

#[cfg(test)]
mod tests {
    use super::Error;
    use core::fmt::Write;

    /// A config value of 1e300 printed in full was 301 digits: large and tiny values print in
    /// exponent form, ordinary ones as they are.
    #[test]
    fn config_values_print_short() {
        let mut s = heapless::String::<128>::new();
        for (value, want) in [
            (1e300, "config field `fps` = 1e300: must be in [1, 1000]"),
            (1e-30, "config field `fps` = 1e-30: must be in [1, 1000]"),
            (2000.0, "config field `fps` = 2000: must be in [1, 1000]"),
        ] {
            s.clear();
            write!(s, "{}", Error::Config { field: "fps", reason: "must be in [1, 1000]", value }).unwrap();
            assert_eq!(s.as_str(), want);
        }
    }
}
