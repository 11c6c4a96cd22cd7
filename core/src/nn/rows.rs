//! Row-parallel passes: how an element-wise pass over `[rows, width]` is cut into tasks for
//! a [`Compute`] backend, and the layers that run that way (LayerNorm).

use crate::compute::Compute;
use crate::ops::activation::Activation;
use crate::ops::norm::LayerNorm;

/// Elements per task of a row-parallel pass (norms, activations): enough work to outweigh
/// handing it to another thread, small enough that a level-0 activation of 120 frames × 32
/// channels splits in two rather than keeping the second thread idle.
const PARALLEL_CHUNK: usize = 2048;

/// Whole rows of `width` per task of a row-parallel pass over `rows` rows: [`PARALLEL_CHUNK`]
/// elements' worth, but at most half the rows when the pass is more than half a chunk (a deep
/// level's 15 × 128 was one task, a second thread idle while it ran).
pub fn rows_per_chunk(rows: usize, width: usize) -> usize {
    let per = (PARALLEL_CHUNK / width.max(1)).max(1);
    if rows * width > PARALLEL_CHUNK / 2 {
        per.min(rows.div_ceil(2))
    } else {
        per
    }
}

/// `f` on `x` (`[rows, width]`) in chunks of whole rows, in parallel on `cx`: for element-wise
/// passes, whose result does not depend on the partition.
pub fn for_rows(cx: &dyn Compute, x: &mut [f32], width: usize, f: &(dyn Fn(&mut [f32]) + Sync)) {
    cx.for_each_chunk(x, rows_per_chunk(x.len() / width.max(1), width) * width, &|_, c| f(c));
}

impl LayerNorm<'_> {
    /// `x` `[rows, width]` → `y` `[rows, width]`, rows in parallel on `cx` (each chunk copied,
    /// then normalised in place by [`Activation::LayerNorm`], which a backend may compile for
    /// wider vectors).
    pub fn forward(&self, cx: &dyn Compute, x: &[f32], rows: usize, y: &mut [f32]) {
        let w = self.weight.len();
        let per = rows_per_chunk(rows, w);
        cx.for_each_chunk(&mut y[..rows * w], per * w, &|i, yc| {
            yc.copy_from_slice(&x[i * per * w..i * per * w + yc.len()]);
            cx.activation(Activation::LayerNorm(*self), yc);
        });
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_pass_of_more_than_half_a_chunk_splits_in_two_at_least() {
        use super::rows_per_chunk;
        // 15 × 128 (1920 values) in two tasks of 8 + 7 rows, not one of 15
        assert_eq!(rows_per_chunk(15, 128), 8);
        assert_eq!(rows_per_chunk(15, 256), 8);
        assert_eq!(rows_per_chunk(120, 32), 60);
        assert_eq!(rows_per_chunk(120, 128), 16);
        // half a chunk or less stays one task; a row wider than a chunk is a task alone
        assert_eq!(rows_per_chunk(8, 128), 16);
        assert_eq!(rows_per_chunk(3, 4096), 1);
    }
}
