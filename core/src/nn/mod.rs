//! The layers of `docs/MODEL.md`, each over `[rows, width]` row-major activations.

pub mod activation;
pub mod attention;
pub mod conv;
pub mod embedding;
pub mod fastmath;
pub mod linear;
pub mod norm;

pub use activation::{gelu, mish, quick_gelu, Activation};
pub use attention::{attend, attention_scratch};
pub use conv::{Conv1d, ConvTranspose1d};
pub use embedding::{add_sinusoidal, add_sinusoidal_rows, sinusoidal};
pub use linear::Linear;
pub use norm::{GroupNorm, GroupStats, LayerNorm, MAX_GROUPS};

/// Elements per task of a row-parallel pass (norms, activations): enough work to outweigh
/// handing it to another thread (2048: a level-0 activation of 120 frames × 32 channels
/// splits in two; 8192 kept it on one thread, measured 7 % slower on 2 threads).
const PARALLEL_CHUNK: usize = 2048;

/// Whole rows of `width` per task of a row-parallel pass.
pub fn rows_per_chunk(width: usize) -> usize {
    (PARALLEL_CHUNK / width.max(1)).max(1)
}

/// `f` on `x` (`[rows, width]`) in chunks of whole rows, in parallel on `cx`: for element-wise
/// passes, whose result does not depend on the partition.
pub fn for_rows(cx: &dyn crate::compute::Compute, x: &mut [f32], width: usize, f: &(dyn Fn(&mut [f32]) + Sync)) {
    cx.for_each_chunk(x, rows_per_chunk(width) * width, &|_, c| f(c));
}
