//! Shared helpers of the end-to-end tests: reading reference vectors, named tolerances, and
//! the comparison metrics (NMSE = Σ(a−b)²/Σb², max-abs).

use safetensors::tensor::Dtype;
use safetensors::SafeTensors;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The committed reference vectors (`export/python/dump_reference.py --sizes tiny`).
pub fn reference_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("data/reference")
}

/// A named tolerance: the largest NMSE a comparison may show.
#[derive(Clone, Copy, Debug)]
pub struct Tolerance {
    pub name: &'static str,
    pub nmse: f64,
}

/// A whole sampler trajectory (every intermediate x_t and the final motion) against the
/// float64 PyTorch sampler fed the same noise.
pub const SAMPLER_VS_REFERENCE: Tolerance = Tolerance { name: "sampler vs PyTorch float64", nmse: 1e-8 };

/// The committed sampler vectors (`export/python/dump_sampler.py`).
pub fn sampler_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("data/sampler")
}

/// f32 weights against the float64 PyTorch reference, for every layer and ε̂.
pub const F32_VS_REFERENCE: Tolerance = Tolerance { name: "f32 vs PyTorch float64", nmse: 1e-9 };

/// Σ(a−b)² / Σb² (0 when both are all zero).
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

pub fn max_abs(a: &[f32], b: &[f32]) -> f64 {
    a.iter().zip(b).map(|(&x, &y)| (x as f64 - y as f64).abs()).fold(0.0, f64::max)
}

pub use mofusion_export::vectors::Vectors;

/// A safetensors file taken apart, to be changed and written again (for bad-input tests).
pub struct RawFile {
    pub tensors: BTreeMap<String, (Dtype, Vec<usize>, Vec<u8>)>,
    pub metadata: std::collections::HashMap<String, String>,
}

impl RawFile {
    pub fn read(path: &Path) -> RawFile {
        let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let (_, meta) = SafeTensors::read_metadata(&bytes).unwrap();
        let st = SafeTensors::deserialize(&bytes).unwrap();
        let tensors =
            st.tensors().into_iter().map(|(n, v)| (n, (v.dtype(), v.shape().to_vec(), v.data().to_vec()))).collect();
        RawFile { tensors, metadata: meta.metadata().clone().unwrap_or_default() }
    }

    /// The config JSON, to edit.
    pub fn config(&self) -> serde_json::Value {
        serde_json::from_str(&self.metadata["config"]).unwrap()
    }

    pub fn set_config(&mut self, config: &serde_json::Value) {
        self.metadata.insert("config".into(), config.to_string());
    }

    pub fn to_bytes(&self) -> Vec<u8> {
        let views: Vec<(String, safetensors::tensor::TensorView)> = self
            .tensors
            .iter()
            .map(|(n, (d, s, b))| (n.clone(), safetensors::tensor::TensorView::new(*d, s.clone(), b).unwrap()))
            .collect();
        safetensors::serialize(views, Some(self.metadata.clone())).unwrap()
    }
}
