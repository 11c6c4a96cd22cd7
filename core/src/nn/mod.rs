//! The layers of `docs/MODEL.md`, each over `[rows, width]` row-major activations.

pub mod attention;
pub mod conv;
pub mod embedding;
pub mod linear;
pub mod rows;

pub use crate::ops::activation::{gelu, mish, quick_gelu, Activation};
pub use crate::ops::norm::{GroupNorm, GroupStats, LayerNorm, MAX_GROUPS};
pub use attention::{attend, attention_scratch};
pub use conv::{Conv1d, ConvTranspose1d};
pub use embedding::{add_sinusoidal, add_sinusoidal_rows, sinusoidal};
pub use linear::Linear;
pub use rows::{for_rows, rows_per_chunk};
