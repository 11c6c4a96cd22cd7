//! `quantise`: an f32 model file re-stored with other weight types (int8 scale rules, tensors
//! kept in f16), its statistics, prompt bank and config kept; for choosing a quantisation on
//! a trained model without its checkpoint.

use crate::convert::{encode, serialize, Out};
use crate::quantise::Quantisation;
use crate::spec::tensor_specs;
use mofusion_runtime::model::{STATS_MEAN, STATS_STD};
use mofusion_runtime::{Model, ModelConfig};
use safetensors::tensor::Dtype;
use safetensors::SafeTensors;
use std::collections::BTreeMap;

fn f32s(bytes: &[u8]) -> Vec<f32> {
    bytes.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect()
}

/// The bytes of `model` (an f32 model file) with its matrices stored as `q` says.
pub fn requantise(model: &[u8], q: &Quantisation) -> Result<Vec<u8>, String> {
    let st = SafeTensors::deserialize(model).map_err(|e| e.to_string())?;
    let (_, meta) = SafeTensors::read_metadata(model).map_err(|e| e.to_string())?;
    let json = meta.metadata().as_ref().and_then(|m| m.get("config")).ok_or("the model file has no config")?;
    let config = ModelConfig::from_json(json).map_err(|e| e.to_string())?;
    let specs = tensor_specs(&config).map_err(|e| e.to_string())?;
    let mut tensors = BTreeMap::new();
    for s in &specs {
        let view = st.tensor(&s.name).map_err(|_| format!("tensor {} is missing", s.name))?;
        if view.dtype() != Dtype::F32 {
            return Err(format!("tensor {} is {:?}: quantise starts from an f32 model file", s.name, view.dtype()));
        }
        tensors.insert(s.name.clone(), (view.shape().to_vec(), f32s(view.data())));
    }
    let is_stat = |n: &str| n == STATS_MEAN || n == STATS_STD;
    let model_specs: Vec<_> = specs.iter().filter(|s| !is_stat(&s.name)).cloned().collect();
    let mut out = encode(&model_specs, &tensors, q);
    for (name, view) in st.tensors() {
        if is_stat(&name) || name.starts_with("prompt_bank.") {
            out.push((name.clone(), view.shape().to_vec(), Out::F32(f32s(view.data()))));
        }
    }
    let bytes = serialize(&out, config.to_json(), &[]).map_err(|e| e.to_string())?;
    Model::from_bytes(&bytes).map_err(|e| format!("the written model does not load: {e}"))?;
    Ok(bytes)
}
