//! `mofusion-runtime`: MoFusion models on CPU threads. Loads and validates model files
//! (`model`), runs them on the threaded SIMD engine (`engine`), generates motion of any length
//! and streams it (`generate`), reads and writes audio, motion and BVH (`io`), measures
//! (`eval`) and draws (`render`) it, and offers all of it to C (`capi`). The `mofusion`
//! command line lives beside it in `src/cli/` and `src/main.rs`.

pub mod capi;
pub mod engine;
pub mod error;
pub mod eval;
pub mod generate;
pub mod io;
pub mod model;
pub mod read;
pub mod render;
pub mod robot;

pub use engine::Threaded;
pub use error::LoadError;
pub use generate::{
    Backend, Condition, GenerateError, Generator, GeneratorOptions, KnownMotion, Motion, Progress, Request,
};
pub use model::config::ModelConfig;
pub use model::Model;
