//! The layers of `docs/MODEL.md`, each over `[rows, width]` row-major activations.

pub mod activation;
pub mod attention;
pub mod conv;
pub mod embedding;
pub mod fastmath;
pub mod linear;
pub mod norm;
pub mod rows;
pub mod softmax;

pub use activation::{gelu, mish, quick_gelu, Activation};
pub use attention::{attend, attention_scratch};
pub use conv::{Conv1d, ConvTranspose1d};
pub use embedding::{add_sinusoidal, add_sinusoidal_rows, sinusoidal};
pub use linear::Linear;
pub use norm::{GroupNorm, GroupStats, LayerNorm, MAX_GROUPS};
pub use rows::{for_rows, rows_per_chunk};
