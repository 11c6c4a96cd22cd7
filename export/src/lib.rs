//! `mofusion-export`: PyTorch checkpoints → model files. A safe checkpoint reader
//! ([`checkpoint`], [`pickle`]), conversion with name mapping and quantisation ([`convert`]),
//! and numerics verification against the PyTorch reference ([`verify`]).

pub mod checkpoint;
pub mod convert;
pub mod pickle;
pub mod prompt_bank;
pub mod quantise;
pub mod requantise;
pub mod spec;
pub mod text_encoder;
pub mod tolerance;
pub mod vectors;
pub mod verify;

pub use spec::{spec_report, tensor_specs};
