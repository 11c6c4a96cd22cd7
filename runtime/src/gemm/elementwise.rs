//! The core's element-wise activations compiled for the wider vectors of each instruction
//! set: the same per-element IEEE arithmetic (Rust never contracts it into fused multiply-adds),
//! so the same bits as the core's baseline build, 16 or 8 lanes at a time instead of 4.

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
        _ => f.apply(xs),
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn avx512(f: Activation, xs: &mut [f32]) {
    f.apply(xs)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn avx2(f: Activation, xs: &mut [f32]) {
    f.apply(xs)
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
        _ => norm.stats(x, frames),
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn stats_avx512(norm: &GroupNorm, x: &[f32], frames: usize) -> GroupStats {
    norm.stats(x, frames)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn stats_avx2(norm: &GroupNorm, x: &[f32], frames: usize) -> GroupStats {
    norm.stats(x, frames)
}
