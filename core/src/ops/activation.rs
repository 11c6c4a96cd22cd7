//! Element-wise activations, in place.
//!
//! Each is `#[inline(always)]` so that a backend can compile the same per-element arithmetic
//! for wider vectors (`#[target_feature]` wrappers, [`crate::Compute::activation`]): IEEE
//! operations element by element, never contracted into fused multiply-adds, give the same
//! bits at any width.

/// An activation a backend applies ([`crate::Compute::activation`]): element-wise, or a
/// per-row operation (the attention's softmax, LayerNorm).
#[derive(Clone, Copy, Debug)]
pub enum Activation<'a> {
    Mish,
    Gelu,
    QuickGelu,
    /// [`super::softmax::softmax_rows`] over `keys`-long rows (row i is query i).
    Softmax {
        keys: usize,
        scale: f32,
        key_bias: Option<&'a [f32]>,
        causal: bool,
    },
    /// [`super::norm::LayerNorm::rows_in_place`] over rows of its width.
    LayerNorm(super::norm::LayerNorm<'a>),
    /// A convolution block's output pass over rows of the norm's channels: each row
    /// normalised by [`super::norm::GroupNorm::apply`] with `stats`, then Mish, then `add` (one
    /// value per channel) added when given.
    GroupNormMish {
        norm: super::norm::GroupNorm<'a>,
        stats: &'a super::norm::GroupStats,
        add: Option<&'a [f32]>,
    },
}

impl Activation<'_> {
    /// `xs ← f(xs)` in place.
    #[inline(always)]
    pub fn apply(self, xs: &mut [f32]) {
        self.apply_by(xs, libm::sqrt)
    }

    /// [`Activation::apply`] with `sqrt` for LayerNorm's √ (a correctly rounded one: the same
    /// bits; see [`super::norm::GroupNorm::stats_by`]).
    #[inline(always)]
    pub fn apply_by(self, xs: &mut [f32], sqrt: impl Fn(f64) -> f64) {
        match self {
            Activation::Mish => mish(xs),
            Activation::Gelu => gelu(xs),
            Activation::QuickGelu => quick_gelu(xs),
            Activation::Softmax { keys, scale, key_bias, causal } => {
                super::softmax::softmax_rows(xs, keys, scale, key_bias, causal)
            }
            Activation::LayerNorm(norm) => norm.rows_in_place_by(xs, sqrt),
            Activation::GroupNormMish { norm, stats, add } => {
                for row in xs.chunks_exact_mut(norm.weight.len()) {
                    norm.apply(row, stats);
                    mish(row);
                    if let Some(add) = add {
                        row.iter_mut().zip(add).for_each(|(v, t)| *v += t);
                    }
                }
            }
        }
    }
}

/// Above this, tanh(softplus(x)) is 1 in f32 (and e^{2x} would overflow).
const MISH_LINEAR: f32 = 20.0;

/// Mish(x) = x · tanh(softplus(x)), as `torch.nn.Mish`, with one exponential: for
/// e = eˣ, tanh(ln(1 + e)) = ((1 + e)² − 1)/((1 + e)² + 1) = n/(n + 2), n = e(e + 2)
/// (three libm calls cost an eighth of a denoiser step); the exponential is
/// [`super::fastmath::exp`].
#[inline(always)]
pub fn mish(xs: &mut [f32]) {
    map16(xs, 0.0, |x| {
        let e = super::fastmath::exp(x);
        let n = e * (e + 2.0);
        let m = x * (n / (n + 2.0));
        if x < MISH_LINEAR {
            m
        } else {
            x
        }
    });
}

/// The exact GELU, x · ½(1 + erf(x/√2)), as `torch.nn.GELU()` (not the tanh approximation).
#[inline(always)]
pub fn gelu(xs: &mut [f32]) {
    map16(xs, 0.0, |x| 0.5 * x * (1.0 + super::fastmath::erf(x * core::f32::consts::FRAC_1_SQRT_2)));
}

/// QuickGELU, x · σ(1.702 x), as CLIP's text tower.
#[inline(always)]
pub fn quick_gelu(xs: &mut [f32]) {
    map16(xs, 0.0, |x| x / (1.0 + super::fastmath::exp(-1.702 * x)));
}

/// `x ← f(x)` for every element, 16 at a time: the last (short) piece through a 16-long copy
/// filled with `pad`, so that it too runs as one vector instead of a scalar loop (which, for
/// the exponential's dozens of operations, cost as much as the vector part of a 319-long
/// softmax row). Element by element, so the bits do not depend on the split.
#[inline(always)]
pub fn map16(xs: &mut [f32], pad: f32, f: impl Fn(f32) -> f32) {
    let mut chunks = xs.chunks_exact_mut(16);
    for c in &mut chunks {
        for x in c.iter_mut() {
            *x = f(*x);
        }
    }
    let rest = chunks.into_remainder();
    if !rest.is_empty() {
        let mut t = [pad; 16];
        t[..rest.len()].copy_from_slice(rest);
        for x in t.iter_mut() {
            *x = f(*x);
        }
        rest.copy_from_slice(&t[..rest.len()]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    // x = torch.tensor([-3., -0.5, 0., 1., 25.], dtype=torch.float64)
    // torch.nn.Mish()(x) -> [-0.14564746, -0.22074377, 0., 0.86509839, 25.]
    // torch.nn.GELU()(x) -> [-4.04969409e-03, -1.54268769e-01, 0., 8.41344746e-01, 25.]
    #[test]
    fn match_torch() {
        let mut m = [-3.0f32, -0.5, 0.0, 1.0, 25.0];
        let mut g = m;
        mish(&mut m);
        gelu(&mut g);
        let em = [-0.14564746f32, -0.22074377, 0.0, 0.865_098_4, 25.0];
        let eg = [-4.049_694e-3_f32, -0.154_268_77, 0.0, 0.841_344_8, 25.0];
        for i in 0..5 {
            assert!((m[i] - em[i]).abs() < 1e-6, "mish {i}: {} vs {}", m[i], em[i]);
            assert!((g[i] - eg[i]).abs() < 1e-6, "gelu {i}: {} vs {}", g[i], eg[i]);
        }
    }

    #[test]
    fn mish_with_one_exponential_matches_its_definition() {
        let xs: [f32; 12] = [-90.0, -30.0, -8.0, -1.5, -0.1, 0.0, 0.1, 1.0, 3.0, 19.9, 20.0, 60.0];
        let mut got = xs;
        mish(&mut got);
        for (&x, &g) in xs.iter().zip(&got) {
            let want = x as f64 * libm::tanh(libm::log1p(libm::exp(x as f64)));
            let err = (g as f64 - want).abs();
            assert!(err <= 4e-7 * want.abs() + 1e-37, "mish({x}) = {g}, want {want}");
        }
        assert_eq!(got[5], 0.0);
    }
}
