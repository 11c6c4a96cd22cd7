//! Reference-vector files written by `export/python/dump_reference.py` (and the sampler
//! dumps): safetensors of F32 and U8 tensors, metadata in one JSON entry.

use safetensors::tensor::Dtype;
use safetensors::SafeTensors;
use std::collections::{BTreeMap, HashMap};
use std::path::Path;

/// A vector file's tensors as f32 (U8 tensors widened) with their shapes, and its metadata.
pub struct Vectors {
    pub tensors: BTreeMap<String, (Vec<usize>, Vec<f32>)>,
    pub metadata: HashMap<String, String>,
}

impl Vectors {
    pub fn read(path: &Path) -> Result<Vectors, String> {
        let bytes = mofusion_runtime::read::read_capped(path, mofusion_runtime::read::MAX_MODEL_BYTES)
            .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
        let st = SafeTensors::deserialize(&bytes).map_err(|e| format!("{}: {e}", path.display()))?;
        let (_, meta) = SafeTensors::read_metadata(&bytes).map_err(|e| format!("{}: {e}", path.display()))?;
        let mut metadata = meta.metadata().clone().unwrap_or_default();
        // a single entry holding a JSON object (the writers' `case` or `request`) is flattened
        if metadata.len() == 1 {
            let value = metadata.values().next().cloned().unwrap_or_default();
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
                other => {
                    return Err(format!("{}: tensor {name} has dtype {other:?}, expected F32 or U8", path.display()))
                }
            };
            tensors.insert(name, (view.shape().to_vec(), values));
        }
        Ok(Vectors { tensors, metadata })
    }

    /// The values of `name`; panics if absent (for tests; see [`Vectors::try_get`]).
    pub fn get(&self, name: &str) -> &[f32] {
        self.try_get(name).unwrap_or_else(|| panic!("no tensor {name} in the vectors"))
    }

    pub fn try_get(&self, name: &str) -> Option<&[f32]> {
        self.tensors.get(name).map(|t| t.1.as_slice())
    }

    pub fn shape(&self, name: &str) -> &[usize] {
        self.tensors.get(name).map(|t| t.0.as_slice()).unwrap_or(&[])
    }

    /// A metadata entry, parsed.
    pub fn meta<T: std::str::FromStr>(&self, key: &str) -> Option<T> {
        self.metadata.get(key)?.parse().ok()
    }

    /// Raw bytes of a U8 tensor.
    pub fn bytes(&self, name: &str) -> Vec<u8> {
        self.get(name).iter().map(|&v| v as u8).collect()
    }

    /// The `layer.*` entries, names without the prefix.
    pub fn layers(&self) -> impl Iterator<Item = (&str, &[f32])> {
        self.tensors.iter().filter_map(|(k, (_, v))| k.strip_prefix("layer.").map(|n| (n, v.as_slice())))
    }
}
