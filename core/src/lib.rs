//! `mofusion-core`: the MoFusion denoiser for any target, with no allocator.
//!
//! Everything here works on caller-owned memory. A model is a set of borrowed weight views
//! ([`UNet::load`]); a [`Plan`] says how many `f32` one denoiser call needs for a given number of
//! frames and context tokens; [`UNet::denoise`] runs inside that buffer and allocates nothing.
//! Matrix products and parallel loops go through the [`Compute`] trait, whose [`Scalar`]
//! implementation here is the reference that faster ones are tested against.
//!
//! Layout: activations are `[frames, channels]` row-major (a token per frame), weights keep
//! PyTorch's layout (`Linear` `[out, in]`, `Conv1d` `[out, in, k]`, `ConvTranspose1d`
//! `[in, out, k]`), so a checkpoint's tensors are used as they are.
#![no_std]
#![forbid(unsafe_code)]

pub mod audio;
pub mod compute;
pub mod config;
pub mod diffusion;
pub mod error;
pub mod file;
pub mod motion;
pub mod nn;
pub mod ops;
pub mod plan;
pub mod probe;
pub mod robot;
pub mod tensor;
pub mod text;
pub mod unet;

pub use compute::{Compute, MatMut, MatRef, Product, Scalar, Taps, WeightMat};
pub use config::{Conditioning, Config};
pub use diffusion::{Method, NoiseSource, Rng, Sampling, Schedule, Spacing};
pub use error::{Error, Name};
pub use plan::Plan;
pub use probe::{NoProbe, Probe};
pub use tensor::{seeded_table, Role, SeededWeights, Weight, WeightSource};
pub use unet::{Context, UNet};
