//! The tensors a config implies.

use mofusion_core::{Role, UNet};
use mofusion_runtime::model::{STATS_MEAN, STATS_STD};
use mofusion_runtime::{LoadError, ModelConfig};
use std::fmt::Write;

/// One tensor a model file must hold.
#[derive(Clone, Debug, PartialEq)]
pub struct Spec {
    pub name: String,
    pub shape: Vec<usize>,
    pub role: Role,
}

/// Every tensor of a model file with this config, in load order, the statistics last.
pub fn tensor_specs(config: &ModelConfig) -> Result<Vec<Spec>, LoadError> {
    let core = &config.core;
    let mut specs = Vec::new();
    UNet::tensor_specs(core, |name, shape, role| {
        specs.push(Spec { name: name.to_string(), shape: shape.to_vec(), role })
    })?;
    for stat in [STATS_MEAN, STATS_STD] {
        specs.push(Spec { name: stat.to_string(), shape: vec![core.channels], role: Role::Vector });
    }
    Ok(specs)
}

/// The text of `mofusion-export spec`: one `name shape role` line per tensor and a total.
pub fn spec_report(json: &str) -> Result<String, LoadError> {
    let config = ModelConfig::from_json(json)?;
    let specs = tensor_specs(&config)?;
    let mut s = String::new();
    let mut total = 0usize;
    for t in &specs {
        total += t.shape.iter().product::<usize>();
        let role = match t.role {
            Role::Matrix { out_axis } => format!("matrix (outputs on axis {out_axis})"),
            Role::Vector => "f32".to_string(),
        };
        let _ = writeln!(s, "{} {:?} {role}", t.name, t.shape);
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
        for t in &specs {
            assert_eq!(model.tensors()[&t.name].shape, t.shape, "{}", t.name);
        }
        assert_eq!(specs.iter().map(|t| t.shape.iter().product::<usize>()).sum::<usize>(), 453_991 + 2 * 63);
        let up = specs.iter().find(|t| t.name == "ups.0.4.conv.weight").unwrap();
        assert_eq!(up.role, Role::Matrix { out_axis: 1 });
        let conv = specs.iter().find(|t| t.name == "downs.0.4.conv.weight").unwrap();
        assert_eq!(conv.role, Role::Matrix { out_axis: 0 });
        assert_eq!(specs.iter().find(|t| t.name == "downs.0.4.conv.bias").unwrap().role, Role::Vector);
    }
}
