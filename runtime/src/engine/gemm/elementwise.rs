//! The core's element-wise activations compiled for the wider vectors of each instruction
//! set: the same per-element IEEE arithmetic (Rust never contracts it into fused multiply-adds),
//! so the same bits as the core's baseline build, 16 or 8 lanes at a time instead of 4. The
//! norms' √ is std's (the instruction, VEX-encoded in these functions): libm's, which the
//! no_std core calls, is inline assembly of legacy-SSE `sqrtsd`, which inside AVX code stalls
//! on the switch between SSE and AVX state (`--example norm_bench` shows it). Both are IEEE's
//! correctly rounded √: the same bits.

use super::Isa;
use mofusion_core::nn::{Activation, GroupNorm, GroupStats};

/// `xs ← f(xs)` with `isa`'s vectors.
pub fn activation(isa: Isa, f: Activation, xs: &mut [f32]) {
    match isa {
        // SAFETY: `Isa::Avx512` and `Isa::Avx2` are only constructed for CPUs that have them
        #[cfg(target_arch = "x86_64")]
        Isa::Avx512 => unsafe { avx512(f, xs) },
        #[cfg(target_arch = "x86_64")]
        Isa::Avx2 => unsafe { avx2(f, xs) },
        _ => f.apply_by(xs, f64::sqrt),
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn avx512(f: Activation, xs: &mut [f32]) {
    f.apply_by(xs, f64::sqrt)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn avx2(f: Activation, xs: &mut [f32]) {
    f.apply_by(xs, f64::sqrt)
}

/// [`GroupNorm::stats`] with `isa`'s vectors (its f64 partial sums in 8 fixed lanes: the same
/// bits at any width).
pub fn group_stats(isa: Isa, norm: &GroupNorm, x: &[f32], frames: usize) -> GroupStats {
    match isa {
        // SAFETY: as in `activation`
        #[cfg(target_arch = "x86_64")]
        Isa::Avx512 => unsafe { stats_avx512(norm, x, frames) },
        #[cfg(target_arch = "x86_64")]
        Isa::Avx2 => unsafe { stats_avx2(norm, x, frames) },
        _ => norm.stats_by(x, frames, f64::sqrt),
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn stats_avx512(norm: &GroupNorm, x: &[f32], frames: usize) -> GroupStats {
    norm.stats_by(x, frames, f64::sqrt)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn stats_avx2(norm: &GroupNorm, x: &[f32], frames: usize) -> GroupStats {
    norm.stats_by(x, frames, f64::sqrt)
}

#[cfg(test)]
mod tests {
    use super::*;
    use mofusion_core::nn::LayerNorm;

    /// The norms on every instruction set here (std's √) against the core's (libm's): the
    /// same bits, rows of 128 and 384 channels (LayerNorm), 8 groups of 16 and of 48 (GroupNorm).
    #[test]
    fn the_norms_have_the_core_s_bits_on_every_instruction_set() {
        for c in [128usize, 384] {
            let x: Vec<f32> = (0..15 * c).map(|i| ((i * 7919 % 1009) as f32 - 500.0) * 1e-3 + (i % 7) as f32).collect();
            let w: Vec<f32> = (0..c).map(|i| 0.5 + i as f32 * 1e-3).collect();
            let b: Vec<f32> = (0..c).map(|i| i as f32 * -1e-3).collect();
            let ln = LayerNorm { weight: &w, bias: &b, eps: 1e-5 };
            let gn = GroupNorm { weight: &w, bias: &b, groups: 8, eps: 1e-5 };
            let mut want = x.clone();
            Activation::LayerNorm(ln).apply(&mut want);
            let stats = gn.stats(&x, 15);
            for isa in Isa::available() {
                let mut got = x.clone();
                activation(isa, Activation::LayerNorm(ln), &mut got);
                assert!(got.iter().zip(&want).all(|(a, b)| a.to_bits() == b.to_bits()), "{isa:?}: LayerNorm of {c}");
                let s = group_stats(isa, &gn, &x, 15);
                assert_eq!((s.mean, s.inv), (stats.mean, stats.inv), "{isa:?}: GroupNorm statistics of {c}");
            }
        }
    }
}
