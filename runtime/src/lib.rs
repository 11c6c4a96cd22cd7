//! `mofusion-runtime`: MoFusion models on CPU threads. Loads and validates model files,
//! supplies the threaded [`Threaded`] backend and the [`Generator`]. The `mofusion` command
//! line lives beside it in `src/cli/` and `src/main.rs`.

pub mod audio;
pub mod bvh;
pub mod capi;
pub mod compute;
pub mod config;
pub mod error;
pub mod eval;
pub mod flops;
pub mod fsutil;
pub mod gemm;
pub mod generate;
pub mod model;
pub mod motion_io;
pub mod npy;
pub mod pool;
pub mod prepack;
pub mod render;
pub mod resample;
pub mod store;
pub mod text;
pub mod video;
pub mod viewer;

pub use compute::Threaded;
pub use config::ModelConfig;
pub use error::LoadError;
pub use generate::{Condition, GenerateError, Generator, GeneratorOptions, KnownMotion, Motion, Progress, Request};
pub use model::Model;
pub use prepack::Backend;
