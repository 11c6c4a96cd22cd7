//! `mofusion-export`: checkpoint reading, conversion and verification (growing); for now the
//! tensor specification a config implies.

use mofusion_core::UNet;
use mofusion_runtime::model::{STATS_MEAN, STATS_STD};
use mofusion_runtime::{LoadError, ModelConfig};
use std::fmt::Write;

/// Every `(name, shape)` of a model file with this config, in load order, the statistics last.
pub fn tensor_specs(config: &ModelConfig) -> Result<Vec<(String, Vec<usize>)>, LoadError> {
    let core = config.to_core()?;
    let mut specs = Vec::new();
    UNet::tensor_specs(&core, |name, shape, _| specs.push((name.to_string(), shape.to_vec())))?;
    for stat in [STATS_MEAN, STATS_STD] {
        specs.push((stat.to_string(), vec![core.channels]));
    }
    Ok(specs)
}

/// The text of `mofusion-export spec`: one `name shape` line per tensor and a total.
pub fn spec_report(json: &str) -> Result<String, LoadError> {
    let config = ModelConfig::from_json(json)?;
    let specs = tensor_specs(&config)?;
    let mut s = String::new();
    let mut total = 0usize;
    for (name, shape) in &specs {
        total += shape.iter().product::<usize>();
        let _ = writeln!(s, "{name} {shape:?}");
    }
    let _ = writeln!(s, "{} tensors, {total} values", specs.len());
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use mofusion_runtime::Model;
    use std::path::Path;

    #[test]
    fn spec_lists_exactly_the_tensors_of_the_reference_model() {
        // tiny-text.safetensors was written by export/python/dump_reference.py from the
        // PyTorch module tree: the spec derived from its config must name the same tensors.
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/data/reference/tiny-text.safetensors");
        let model = Model::load(&path).unwrap();
        let specs = tensor_specs(&model.config).unwrap();
        assert_eq!(specs.len(), model.tensors().len());
        for (name, shape) in &specs {
            assert_eq!(&model.tensors()[name].shape, shape, "{name}");
        }
        assert_eq!(specs.iter().map(|(_, s)| s.iter().product::<usize>()).sum::<usize>(), 453_991 + 2 * 63);
    }
}
