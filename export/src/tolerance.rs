//! The named tolerances of the project, in one table: what `verify` judges a model file by and
//! what the end-to-end tests hold the runtime to (NMSE = Σ(a−b)²/Σb², see [`nmse`]).

use crate::convert::WeightType;

/// A named bound on the NMSE of a comparison.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tolerance {
    pub name: &'static str,
    pub nmse: f64,
}

/// f32 weights against the float64 PyTorch reference: every layer and ε̂.
pub const F32_VS_REFERENCE: Tolerance = Tolerance { name: "f32 vs PyTorch float64", nmse: 1e-9 };
/// f16 weights (rounded once at conversion) against the f32 checkpoint's reference.
pub const F16_VS_REFERENCE: Tolerance = Tolerance { name: "f16 weights vs PyTorch", nmse: 1e-5 };
/// Symmetric per-output-channel int8 weights against the f32 checkpoint's reference.
pub const INT8_VS_REFERENCE: Tolerance = Tolerance { name: "int8 weights vs PyTorch", nmse: 5e-4 };
/// A whole sampler trajectory (every intermediate x_t and the final motion) against the
/// float64 PyTorch sampler fed the same noise.
pub const SAMPLER_VS_REFERENCE: Tolerance = Tolerance { name: "sampler vs PyTorch float64", nmse: 1e-8 };
/// Motion channels ↔ positions (`mofusion_core::motion`) against the numpy/PyTorch float64
/// reference of `mofusion_ref/representation.py`: f32 rounding only.
pub const MOTION_CHANNELS_VS_REFERENCE: Tolerance = Tolerance { name: "motion channels vs float64", nmse: 1e-10 };
/// all-MiniLM-L6-v2's token features with int8 weights: its outlier channels put per-channel
/// int8 at 5e-3 NMSE (`tests/tests/text_encoder.rs`), far from the denoiser's 5e-4.
pub const MINILM_INT8: Tolerance = Tolerance { name: "MiniLM int8 vs transformers", nmse: 1e-2 };

/// What `verify` requires of a model file stored as `w`: every probed layer and ε̂ within
/// `layers` NMSE, and a DDIM-20 motion made with the reference's noise within `motion` of the
/// reference's, as mean per-joint position error over the motion's own spread (the RMS
/// distance of its joints from their mean position): a random-weight model's motion spans
/// hundreds of metres, a trained one's about one.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WeightTolerance {
    pub layers: Tolerance,
    pub motion: f64,
}

pub fn for_weight_type(w: WeightType) -> WeightTolerance {
    match w {
        WeightType::F32 => WeightTolerance { layers: F32_VS_REFERENCE, motion: 1e-5 },
        WeightType::F16 => WeightTolerance { layers: F16_VS_REFERENCE, motion: 2e-3 },
        WeightType::Int8 => WeightTolerance { layers: INT8_VS_REFERENCE, motion: 2e-2 },
    }
}

/// Σ(a−b)² / Σb² in f64 (Σ(a−b)² when `b` is all zero).
pub fn nmse(a: &[f32], b: &[f32]) -> f64 {
    assert_eq!(a.len(), b.len(), "nmse of different lengths");
    let num: f64 = a.iter().zip(b).map(|(&x, &y)| (x as f64 - y as f64).powi(2)).sum();
    let den: f64 = b.iter().map(|&y| (y as f64).powi(2)).sum();
    if den == 0.0 {
        num
    } else {
        num / den
    }
}

/// The largest |a − b|.
pub fn max_abs(a: &[f32], b: &[f32]) -> f64 {
    a.iter().zip(b).map(|(&x, &y)| (x as f64 - y as f64).abs()).fold(0.0, f64::max)
}
