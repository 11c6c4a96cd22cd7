//! `torch.nn.Conv1d` and `ConvTranspose1d` over `[frames, channels]` rows.
//!
//! Each kernel tap is one strided matrix product over the frames it reaches, so zero padding
//! costs nothing and no im2col buffer is needed.

use crate::compute::{set_bias_rows, Compute, MatMut, MatRef, Product, Taps, Term, WeightMat, MAX_TERMS};
use crate::error::join;
use crate::error::Error;
use crate::tensor::{f32_tensor, weight_tensor, Weight, WeightSource};

/// Conv1d with `weight` `[output, input, kernel]`, `bias` `[output]`, zero padding `pad`.
#[derive(Clone, Copy, Debug)]
pub struct Conv1d<'w> {
    pub weight: Weight<'w>,
    pub bias: &'w [f32],
    pub input: usize,
    pub output: usize,
    pub kernel: usize,
    pub stride: usize,
    pub pad: usize,
    /// The slot of its first tap's matrix, the others after it ([`WeightMat::slot`]).
    pub slot: Option<u32>,
}

impl<'w> Conv1d<'w> {
    pub fn load(
        src: &mut impl WeightSource<'w>,
        prefix: &str,
        input: usize,
        output: usize,
        kernel: usize,
        stride: usize,
        pad: usize,
    ) -> Result<Self, Error> {
        let weight = weight_tensor(src, &join(prefix, "weight"), &[output, input, kernel], 0)?;
        let bias = f32_tensor(src, &join(prefix, "bias"), &[output])?;
        Ok(Conv1d { weight, bias, input, output, kernel, stride, pad, slot: src.slots(kernel) })
    }

    /// The `input × output` matrix of kernel tap `tap`.
    pub fn matrix(&self, tap: usize) -> WeightMat<'w> {
        let (i, k) = (self.input, self.kernel);
        WeightMat { weight: self.weight, offset: tap, rs: k, cs: i * k, slot: self.slot.map(|s| s + tap as u32) }
    }

    /// Call `f(b, k, n)` for every tap's matrix.
    pub fn matrices(&self, f: &mut dyn FnMut(WeightMat<'w>, usize, usize)) {
        (0..self.kernel).for_each(|tap| f(self.matrix(tap), self.input, self.output))
    }

    /// Output frames for `frames` input frames.
    pub fn output_frames(&self, frames: usize) -> usize {
        (frames + 2 * self.pad - self.kernel) / self.stride + 1
    }

    /// `x` `[frames, input]` → `y` `[output_frames, output]`; adds to `y` when `accumulate`
    /// (the bias is then added on top).
    pub fn forward(&self, cx: &dyn Compute, x: &[f32], frames: usize, y: &mut [f32], accumulate: bool) {
        let (i, o, k, s, p) = (self.input, self.output, self.kernel, self.stride, self.pad);
        let out_frames = self.output_frames(frames);
        let y = &mut y[..out_frames * o];
        // one term per tap (output frame t reads input frame t·s + tap − p), all taps in one
        // call (in calls of MAX_TERMS for a kernel longer than any config allows), the first
        // call setting (or adding) the bias first
        let none = Term {
            m: 0,
            a: MatRef { data: x, offset: 0, rs: 0, cs: 0 },
            b: WeightMat::new(self.weight, 0, 0, 0),
            c_row0: 0,
        };
        let mut terms = [none; MAX_TERMS];
        let mut count = 0;
        let mut biased = false;
        let sum = |cx: &dyn Compute, terms: &[Term], biased: &mut bool, c: &mut [f32]| {
            let (accumulate, bias) = if *biased { (true, None) } else { (accumulate, Some(self.bias)) };
            cx.gemm_taps(Taps { k: i, n: o, terms, c, accumulate, bias });
            *biased = true;
        };
        for tap in 0..k {
            let lo = if tap >= p { 0 } else { (p - tap).div_ceil(s) };
            if frames + p < tap + 1 {
                continue;
            }
            let hi_in = frames + p - tap - 1; // largest t·s with a valid input frame
            let hi = (hi_in / s).min(out_frames - 1);
            if lo > hi {
                continue;
            }
            if count == MAX_TERMS {
                sum(cx, &terms, &mut biased, y);
                count = 0;
            }
            let a = MatRef { data: x, offset: (lo * s + tap - p) * i, rs: s * i, cs: 1 };
            terms[count] = Term { m: hi - lo + 1, a, b: self.matrix(tap), c_row0: lo };
            count += 1;
        }
        sum(cx, &terms[..count], &mut biased, y);
    }
}

/// ConvTranspose1d with `weight` `[input, output, kernel]`, `bias` `[output]`.
#[derive(Clone, Copy, Debug)]
pub struct ConvTranspose1d<'w> {
    pub weight: Weight<'w>,
    pub bias: &'w [f32],
    pub input: usize,
    pub output: usize,
    pub kernel: usize,
    pub stride: usize,
    pub pad: usize,
    /// The slot of its first tap's matrix, the others after it ([`WeightMat::slot`]).
    pub slot: Option<u32>,
}

impl<'w> ConvTranspose1d<'w> {
    pub fn load(
        src: &mut impl WeightSource<'w>,
        prefix: &str,
        input: usize,
        output: usize,
        kernel: usize,
        stride: usize,
        pad: usize,
    ) -> Result<Self, Error> {
        // int8 scales follow the output channels, dimension 1 of a transposed kernel
        let weight = weight_tensor(src, &join(prefix, "weight"), &[input, output, kernel], 1)?;
        let bias = f32_tensor(src, &join(prefix, "bias"), &[output])?;
        Ok(ConvTranspose1d { weight, bias, input, output, kernel, stride, pad, slot: src.slots(kernel) })
    }

    /// The `input × output` matrix of kernel tap `tap`.
    pub fn matrix(&self, tap: usize) -> WeightMat<'w> {
        let (o, k) = (self.output, self.kernel);
        WeightMat { weight: self.weight, offset: tap, rs: o * k, cs: k, slot: self.slot.map(|s| s + tap as u32) }
    }

    /// Call `f(b, k, n)` for every tap's matrix.
    pub fn matrices(&self, f: &mut dyn FnMut(WeightMat<'w>, usize, usize)) {
        (0..self.kernel).for_each(|tap| f(self.matrix(tap), self.input, self.output))
    }

    /// Output frames for `frames` input frames: (frames − 1)·stride − 2·pad + kernel.
    pub fn output_frames(&self, frames: usize) -> usize {
        (frames - 1) * self.stride + self.kernel - 2 * self.pad
    }

    /// `x` `[frames, input]` → `y` `[output_frames, output]`.
    pub fn forward(&self, cx: &dyn Compute, x: &[f32], frames: usize, y: &mut [f32]) {
        let (i, o, k, s, p) = (self.input, self.output, self.kernel, self.stride, self.pad);
        let out_frames = self.output_frames(frames);
        let y = &mut y[..out_frames * o];
        set_bias_rows(self.bias, false, y);
        for tap in 0..k {
            // input frame n writes output frame n·s + tap − p
            let lo = if tap >= p { 0 } else { (p - tap).div_ceil(s) };
            if out_frames + p < tap + 1 {
                continue;
            }
            let hi = ((out_frames + p - tap - 1) / s).min(frames - 1);
            if lo > hi {
                continue;
            }
            let a = MatRef { data: x, offset: lo * i, rs: i, cs: 1 };
            let b = self.matrix(tap);
            let c = MatMut { data: &mut *y, offset: (lo * s + tap - p) * o, rs: s * o, cs: 1 };
            cx.gemm_weight(Product::new(hi - lo + 1, i, o, a, b, c).accumulate(true));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::compute::Scalar;

    // x = torch.arange(10.).reshape(1, 2, 5)          # [batch, in=2, frames=5]
    // w = torch.arange(12.).reshape(2, 2, 3) / 10      # Conv1d [out=2, in=2, k=3]
    // F.conv1d(x, w, torch.tensor([1., -1.]), stride=2, padding=1)
    //   -> [[[ 6.2, 10.4, 7.4], [11.4, 24.6, 19.8]]]
    // F.conv_transpose1d(x, w, torch.tensor([1., -1.]), stride=2, padding=1)  # w as [in, out, k]
    //   -> [[[4.5, 8.6, 5.3, 10.2, 6.1, 11.8, 6.9, 13.4, 7.7],
    //        [4.0, 10.2, 5.4, 13.0, 6.8, 15.8, 8.2, 18.6, 9.6]]]
    fn x_rows() -> [f32; 10] {
        // [frames=5, in=2] rows of the torch x above
        [0.0, 5.0, 1.0, 6.0, 2.0, 7.0, 3.0, 8.0, 4.0, 9.0]
    }

    #[test]
    fn strided_padded_conv_matches_torch() {
        let w: [f32; 12] = core::array::from_fn(|i| i as f32 / 10.0);
        let conv = Conv1d {
            weight: Weight::F32(&w),
            bias: &[1.0, -1.0],
            input: 2,
            output: 2,
            kernel: 3,
            stride: 2,
            pad: 1,
            slot: None,
        };
        let mut y = [0.0f32; 6];
        conv.forward(&Scalar, &x_rows(), 5, &mut y, false);
        let want = [6.2, 11.4, 10.4, 24.6, 7.4, 19.8];
        for (a, b) in y.iter().zip(want) {
            assert!((a - b).abs() < 1e-5, "{y:?}");
        }
    }

    #[test]
    fn transposed_conv_matches_torch() {
        let w: [f32; 12] = core::array::from_fn(|i| i as f32 / 10.0);
        let conv = ConvTranspose1d {
            weight: Weight::F32(&w),
            bias: &[1.0, -1.0],
            input: 2,
            output: 2,
            kernel: 3,
            stride: 2,
            pad: 1,
            slot: None,
        };
        assert_eq!(conv.output_frames(5), 9);
        let mut y = [0.0f32; 18];
        conv.forward(&Scalar, &x_rows(), 5, &mut y);
        let ch0 = [4.5, 8.6, 5.3, 10.2, 6.1, 11.8, 6.9, 13.4, 7.7];
        let ch1 = [4.0, 10.2, 5.4, 13.0, 6.8, 15.8, 8.2, 18.6, 9.6];
        for t in 0..9 {
            assert!((y[2 * t] - ch0[t]).abs() < 1e-5 && (y[2 * t + 1] - ch1[t]).abs() < 1e-5, "{y:?}");
        }
    }
}
