//! `torch.nn.Linear` over token rows.

use crate::compute::{Compute, MatMut, MatRef, Product, WeightMat};
use crate::error::join;
use crate::error::Error;
use crate::tensor::{f32_tensor, weight_tensor, Weight, WeightSource};

/// y = x·Wᵀ + b, with `weight` `[output, input]` and `bias` `[output]`.
#[derive(Clone, Copy, Debug)]
pub struct Linear<'w> {
    pub weight: Weight<'w>,
    pub bias: Option<&'w [f32]>,
    pub input: usize,
    pub output: usize,
    /// Its matrix's slot ([`WeightMat::slot`]).
    pub slot: Option<u32>,
}

impl<'w> Linear<'w> {
    /// Load `{prefix}.weight` (and `{prefix}.bias` when `bias`).
    pub fn load(
        src: &mut impl WeightSource<'w>,
        prefix: &str,
        input: usize,
        output: usize,
        bias: bool,
    ) -> Result<Self, Error> {
        let weight = weight_tensor(src, &join(prefix, "weight"), &[output, input], 0)?;
        let bias = if bias { Some(f32_tensor(src, &join(prefix, "bias"), &[output])?) } else { None };
        Ok(Linear { weight, bias, input, output, slot: src.slots(1) })
    }

    /// The `input × output` matrix its products multiply by (Wᵀ).
    pub fn matrix(&self) -> WeightMat<'w> {
        WeightMat { weight: self.weight, offset: 0, rs: 1, cs: self.input, slot: self.slot }
    }

    /// Call `f(b, k, n)` for its matrix.
    pub fn matrices(&self, f: &mut dyn FnMut(WeightMat<'w>, usize, usize)) {
        f(self.matrix(), self.input, self.output)
    }

    /// `x` `[rows, input]` → `y` `[rows, output]`; adds to `y` when `accumulate`.
    pub fn forward(&self, cx: &dyn Compute, x: &[f32], rows: usize, y: &mut [f32], accumulate: bool) {
        let (i, o) = (self.input, self.output);
        let y = &mut y[..rows * o];
        let w = self.matrix();
        let (a, c) = (MatRef::rows(&x[..rows * i], i), MatMut::rows(y, o));
        cx.gemm_weight(Product::new(rows, i, o, a, w, c).accumulate(accumulate).bias(self.bias));
    }
}
