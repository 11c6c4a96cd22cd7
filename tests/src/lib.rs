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

/// A vector file's tensors as f32 (U8 tensors are widened), with their shapes.
pub struct Vectors {
    pub tensors: BTreeMap<String, (Vec<usize>, Vec<f32>)>,
    pub metadata: std::collections::HashMap<String, String>,
}

impl Vectors {
    pub fn read(path: &Path) -> Vectors {
        let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let st = SafeTensors::deserialize(&bytes).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let (_, meta) = SafeTensors::read_metadata(&bytes).unwrap();
        let mut metadata = meta.metadata().clone().unwrap_or_default();
        // a single entry holding a JSON object (the writers' `case` or `request`) is flattened
        if metadata.len() == 1 {
            let value = metadata.values().next().unwrap().clone();
            if let Ok(serde_json::Value::Object(fields)) = serde_json::from_str::<serde_json::Value>(&value) {
                for (k, v) in fields {
                    let text = match v {
                        serde_json::Value::String(s) => s,
                        other => other.to_string(),
                    };
                    metadata.insert(k, text);
                }
            }
        }
        let mut tensors = BTreeMap::new();
        for (name, view) in st.tensors() {
            let values: Vec<f32> = match view.dtype() {
                Dtype::F32 => {
                    view.data().chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect()
                }
                Dtype::U8 => view.data().iter().map(|&b| b as f32).collect(),
                other => panic!("{}: tensor {name} has unexpected dtype {other:?}", path.display()),
            };
            tensors.insert(name, (view.shape().to_vec(), values));
        }
        Vectors { tensors, metadata }
    }

    /// A metadata entry, parsed.
    pub fn meta<T: std::str::FromStr>(&self, key: &str) -> T {
        let v = self.metadata.get(key).unwrap_or_else(|| panic!("no metadata {key}"));
        v.parse().unwrap_or_else(|_| panic!("metadata {key} = {v} does not parse"))
    }

    /// Raw bytes of a U8 tensor.
    pub fn bytes(&self, name: &str) -> Vec<u8> {
        self.get(name).iter().map(|&v| v as u8).collect()
    }

    pub fn get(&self, name: &str) -> &[f32] {
        &self.tensors.get(name).unwrap_or_else(|| panic!("no tensor {name} in the vectors")).1
    }

    pub fn shape(&self, name: &str) -> &[usize] {
        &self.tensors.get(name).unwrap_or_else(|| panic!("no tensor {name} in the vectors")).0
    }

    /// The `layer.*` entries, names without the prefix.
    pub fn layers(&self) -> impl Iterator<Item = (&str, &[f32])> {
        self.tensors.iter().filter_map(|(k, (_, v))| k.strip_prefix("layer.").map(|n| (n, v.as_slice())))
    }
}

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
