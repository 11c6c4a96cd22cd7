//! What the network output means ([`Prediction`]): the noise ε, the clean motion x₀ or
//! v = √ᾱ·ε − √(1−ᾱ)·x₀, for x_t = √ᾱ·x₀ + √(1−ᾱ)·ε (`export/python/mofusion_ref/prediction.py`
//! is the same in PyTorch).

use crate::config::Prediction;

/// The network output `out` at `x_t` → (x̂₀, ε̂), in f64; `a` = √ᾱ_t, `s` = √(1 − ᾱ_t).
#[inline]
pub fn x0_and_eps(prediction: Prediction, out: f32, x_t: f32, a: f64, s: f64) -> (f64, f64) {
    let (out, x) = (out as f64, x_t as f64);
    match prediction {
        Prediction::Epsilon => ((x - s * out) / a, out),
        Prediction::Sample => (out, (x - a * out) / s),
        Prediction::V => (a * x - s * out, s * x + a * out),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_prediction_recovers_the_same_x0_and_eps() {
        let (x0, eps, ab) = (0.7f64, -1.3f64, 0.36f64); // √ᾱ = 0.6, √(1−ᾱ) = 0.8
        let x_t = (0.6 * x0 + 0.8 * eps) as f32;
        let v = 0.6 * eps - 0.8 * x0;
        for (p, out) in [(Prediction::Epsilon, eps), (Prediction::Sample, x0), (Prediction::V, v)] {
            let (x0_hat, eps_hat) = x0_and_eps(p, out as f32, x_t, libm::sqrt(ab), libm::sqrt(1.0 - ab));
            assert!((x0_hat - x0).abs() < 1e-6 && (eps_hat - eps).abs() < 1e-6, "{p:?}: {x0_hat} {eps_hat}");
        }
    }
}
