//! `mofusion-runtime`: MoFusion models on CPU threads. Loads and validates model files,
//! supplies the threaded [`Threaded`] backend, and prints what a model is (`mofusion info`).

pub mod audio;
pub mod compute;
pub mod config;
pub mod error;
pub mod generate;
pub mod info;
pub mod model;
pub mod npy;
pub mod store;
pub mod text;

pub use compute::Threaded;
pub use config::ModelConfig;
pub use error::LoadError;
pub use generate::{Condition, GenerateError, Generator, GeneratorOptions, KnownMotion, Motion, Request};
pub use model::Model;
