//! Checkpoint + config → model file: rename rules, every shape checked against the config
//! (all problems listed at once), the data statistics, quantisation, an atomic write.

use crate::checkpoint::Checkpoint;
use crate::quantise::{quantise_int8, Quantisation};
use crate::spec::{tensor_specs, Spec};
use mofusion_core::Role;
use mofusion_runtime::model::{SCALE_SUFFIX, STATS_MEAN, STATS_STD};
use mofusion_runtime::{LoadError, Model, ModelConfig};
use safetensors::tensor::{Dtype, TensorView};
use std::collections::{BTreeMap, HashMap};
use std::fmt;
use std::path::{Path, PathBuf};

pub use crate::quantise::WeightType;

#[derive(Debug)]
pub enum ConvertError {
    Config(LoadError),
    /// The checkpoint and the config disagree; every problem is listed.
    Mismatch {
        missing: Vec<(String, Vec<usize>)>,
        unexpected: Vec<(String, Vec<usize>)>,
        misshaped: Vec<(String, Vec<usize>, Vec<usize>)>,
        not_float: Vec<(String, String)>,
    },
    Stats(String),
    Rules(String),
    /// A tensor the converter needs is not in the checkpoint.
    MissingTensor(String),
    /// A tensor has a shape the converter cannot map (name, shape, what was expected).
    Shape {
        name: String,
        shape: Vec<usize>,
        expected: String,
    },
    /// The tokenizer file is unreadable or does not fit the encoder.
    Tokenizer(String),
    /// A text encoder's layer keys: an index beyond the deepest encoder built.
    Layers(String),
    /// Reading or writing a file failed.
    Io {
        path: PathBuf,
        reason: String,
    },
    /// The model file could not be serialised.
    Serialize(String),
}

impl fmt::Display for ConvertError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ConvertError::Config(e) => write!(f, "config: {e}"),
            ConvertError::Mismatch { missing, unexpected, misshaped, not_float } => {
                writeln!(
                    f,
                    "the checkpoint does not fit the config: {} missing, {} unexpected, {} mis-shaped, {} not float",
                    missing.len(),
                    unexpected.len(),
                    misshaped.len(),
                    not_float.len()
                )?;
                for (n, s) in missing {
                    writeln!(f, "  missing     {n} {s:?}")?;
                }
                for (n, s) in unexpected {
                    writeln!(f, "  unexpected  {n} {s:?}")?;
                }
                for (n, want, got) in misshaped {
                    writeln!(f, "  mis-shaped  {n}: checkpoint {got:?}, config {want:?}")?;
                }
                for (n, d) in not_float {
                    writeln!(f, "  not float   {n} ({d})")?;
                }
                write!(f, "(a mapping file of rename rules fixes names that differ: --map RULES)")
            }
            ConvertError::Stats(e) => write!(f, "data statistics: {e}"),
            ConvertError::Rules(e) => write!(f, "mapping rules: {e}"),
            ConvertError::Layers(e) => write!(f, "{e}"),
            ConvertError::MissingTensor(n) => write!(f, "the checkpoint has no `{n}`"),
            ConvertError::Shape { name, shape, expected } => write!(f, "{name}: shape {shape:?}, expected {expected}"),
            ConvertError::Tokenizer(e) => write!(f, "tokenizer: {e}"),
            ConvertError::Io { path, reason } => write!(f, "{}: {reason}", path.display()),
            ConvertError::Serialize(e) => write!(f, "cannot build the model file: {e}"),
        }
    }
}

impl std::error::Error for ConvertError {}

/// The most rename rules a file may hold.
pub const MAX_RULES: usize = 10_000;
/// The longest tensor name a renaming may make (and the longest FROM or TO), in bytes: rules
/// that grow a name (`a -> aa`, again and again) would double it at every rule.
pub const MAX_NAME: usize = 1024;
/// The largest rules file read (bytes).
pub const MAX_RULES_FILE: u64 = 1 << 20;

/// Rename rules, one `FROM -> TO` a line (`#` starts a comment): every occurrence of FROM in a
/// checkpoint name becomes TO, rules applied in order. At most [`MAX_RULES`] rules, each side
/// at most [`MAX_NAME`] bytes.
pub fn parse_rules(text: &str) -> Result<Vec<(String, String)>, ConvertError> {
    let mut rules = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let Some((from, to)) = line.split_once("->") else {
            return Err(ConvertError::Rules(format!("line {}: `{line}` is not `FROM -> TO`", i + 1)));
        };
        let (from, to) = (from.trim(), to.trim());
        if from.is_empty() {
            return Err(ConvertError::Rules(format!("line {}: empty FROM", i + 1)));
        }
        if from.len() > MAX_NAME || to.len() > MAX_NAME {
            return Err(ConvertError::Rules(format!("line {}: a side longer than {MAX_NAME} bytes", i + 1)));
        }
        if rules.len() == MAX_RULES {
            return Err(ConvertError::Rules(format!("more than {MAX_RULES} rules")));
        }
        rules.push((from.to_string(), to.to_string()));
    }
    Ok(rules)
}

/// `name` after every rule in order; an error once it grows past [`MAX_NAME`] bytes.
pub fn rename(name: &str, rules: &[(String, String)]) -> Result<String, ConvertError> {
    let mut n = name.to_string();
    for (i, (from, to)) in rules.iter().enumerate() {
        // checked before replacing: the count of matches bounds the new length
        let grown = n.len() + n.matches(from.as_str()).count() * to.len().saturating_sub(from.len());
        if grown > MAX_NAME {
            return Err(ConvertError::Rules(format!(
                "rule {} (`{from} -> {to}`) makes `{name}` longer than {MAX_NAME} bytes",
                i + 1
            )));
        }
        n = n.replace(from.as_str(), to);
    }
    Ok(n)
}

/// The statistics from the checkpoint (`stats.mean`, `stats.std`) or the config's `stats`
/// object (`{"mean": [...], "std": [...]}`).
fn statistics(
    tensors: &BTreeMap<String, (Vec<usize>, Vec<f32>)>,
    config_stats: Option<&serde_json::Value>,
    channels: usize,
) -> Result<(Vec<f32>, Vec<f32>), ConvertError> {
    let from_ckpt = |n: &str| tensors.get(n).map(|(_, v)| v.clone());
    let from_config = |k: &str| -> Option<Vec<f32>> {
        config_stats?.get(k)?.as_array()?.iter().map(|v| v.as_f64().map(|x| x as f32)).collect()
    };
    let mean = from_ckpt(STATS_MEAN).or_else(|| from_config("mean"));
    let std = from_ckpt(STATS_STD).or_else(|| from_config("std"));
    let (Some(mean), Some(std)) = (mean, std) else {
        return Err(ConvertError::Stats(
            "none found: put tensors stats.mean and stats.std in the checkpoint, or \
             \"stats\": {\"mean\": [...], \"std\": [...]} (one value per channel) in the config"
                .into(),
        ));
    };
    if mean.len() != channels || std.len() != channels {
        return Err(ConvertError::Stats(format!(
            "{} means and {} stds for {channels} channels",
            mean.len(),
            std.len()
        )));
    }
    if let Some(i) = std.iter().position(|s| !(*s > 0.0 && s.is_finite())) {
        return Err(ConvertError::Stats(format!("std[{i}] = {} is not positive", std[i])));
    }
    if let Some(i) = mean.iter().position(|m| !m.is_finite()) {
        return Err(ConvertError::Stats(format!("mean[{i}] is not finite")));
    }
    Ok((mean, std))
}

pub enum Out {
    F32(Vec<f32>),
    F16(Vec<half::f16>),
    I8(Vec<i8>),
}

impl Out {
    fn bytes(&self) -> (Dtype, Vec<u8>) {
        match self {
            Out::F32(v) => (Dtype::F32, v.iter().flat_map(|x| x.to_le_bytes()).collect()),
            Out::F16(v) => (Dtype::F16, v.iter().flat_map(|x| x.to_bits().to_le_bytes()).collect()),
            Out::I8(v) => (Dtype::I8, v.iter().map(|&x| x as u8).collect()),
        }
    }
}

/// What a conversion produced.
pub struct Converted {
    pub bytes: Vec<u8>,
    pub tensors: usize,
    pub weight_type: WeightType,
}

/// Build the model file's bytes from a checkpoint, a config JSON and the weight type.
pub fn convert(
    ck: &Checkpoint,
    config_json: &str,
    quantisation: &Quantisation,
    rules: &[(String, String)],
) -> Result<Converted, ConvertError> {
    let weight_type = quantisation.weight_type;
    let mut raw: serde_json::Value = serde_json::from_str(config_json).map_err(|e| {
        ConvertError::Config(LoadError::ConfigJson { path: "(top level)".into(), reason: e.to_string() })
    })?;
    // `stats` in the config is convert's input, not part of the model file's config
    let stats = raw.as_object_mut().and_then(|o| o.remove("stats"));
    let config = ModelConfig::from_value(raw).map_err(ConvertError::Config)?;
    let specs = tensor_specs(&config).map_err(ConvertError::Config)?;

    let mut tensors: BTreeMap<String, (Vec<usize>, Vec<f32>)> = BTreeMap::new();
    let mut not_float = Vec::new();
    let mut shapes: BTreeMap<String, Vec<usize>> = BTreeMap::new();
    for (name, t) in &ck.tensors {
        let name = rename(name, rules)?;
        shapes.insert(name.clone(), t.shape.clone());
        match &t.values {
            Some(v) => {
                tensors.insert(name, (t.shape.clone(), v.clone()));
            }
            None => not_float.push((name, t.dtype.clone())),
        }
    }
    let wanted: HashMap<&str, &Spec> = specs.iter().map(|s| (s.name.as_str(), s)).collect();
    let is_stat = |n: &str| n == STATS_MEAN || n == STATS_STD;
    let missing: Vec<_> = specs
        .iter()
        .filter(|s| !is_stat(&s.name) && !shapes.contains_key(&s.name))
        .map(|s| (s.name.clone(), s.shape.clone()))
        .collect();
    let unexpected: Vec<_> =
        shapes.iter().filter(|(n, _)| !wanted.contains_key(n.as_str())).map(|(n, s)| (n.clone(), s.clone())).collect();
    let misshaped: Vec<_> = specs
        .iter()
        .filter_map(|s| {
            shapes.get(&s.name).filter(|got| **got != s.shape).map(|got| (s.name.clone(), s.shape.clone(), got.clone()))
        })
        .collect();
    not_float.retain(|(n, _)| wanted.contains_key(n.as_str()));
    if !(missing.is_empty() && unexpected.is_empty() && misshaped.is_empty() && not_float.is_empty()) {
        return Err(ConvertError::Mismatch { missing, unexpected, misshaped, not_float });
    }
    let (mean, std) = statistics(&tensors, stats.as_ref(), config.core.channels)?;

    let model_specs: Vec<Spec> = specs.iter().filter(|s| !is_stat(&s.name)).cloned().collect();
    let mut out = encode(&model_specs, &tensors, quantisation);
    let channels = config.core.channels;
    out.push((STATS_MEAN.into(), vec![channels], Out::F32(mean)));
    out.push((STATS_STD.into(), vec![channels], Out::F32(std)));
    let bytes = serialize(&out, config.to_json(), &[])?;
    // the runtime must accept what was written
    Model::from_bytes(&bytes).map_err(ConvertError::Config)?;
    Ok(Converted { bytes, tensors: out.len(), weight_type })
}

/// The stored form of every tensor of `specs`: matrices in the weight type (int8 with a
/// `.scale` tensor), the rest f32.
pub(crate) fn encode(
    specs: &[Spec],
    tensors: &BTreeMap<String, (Vec<usize>, Vec<f32>)>,
    quantisation: &Quantisation,
) -> Vec<(String, Vec<usize>, Out)> {
    let mut out = Vec::new();
    for s in specs {
        let values = &tensors[&s.name].1;
        match (s.role, quantisation.type_of(&s.name)) {
            (Role::Vector, _) | (Role::Matrix { .. }, WeightType::F32) => {
                out.push((s.name.clone(), s.shape.clone(), Out::F32(values.clone())))
            }
            (Role::Matrix { .. }, WeightType::F16) => out.push((
                s.name.clone(),
                s.shape.clone(),
                Out::F16(values.iter().map(|&v| half::f16::from_f32(v)).collect()),
            )),
            (Role::Matrix { out_axis }, WeightType::Int8) => {
                let (q, scale) = quantise_int8(values, &s.shape, out_axis, quantisation.scale);
                let outputs = s.shape[out_axis];
                out.push((s.name.clone(), s.shape.clone(), Out::I8(q)));
                out.push((format!("{}{SCALE_SUFFIX}", s.name), vec![outputs], Out::F32(scale)));
            }
        }
    }
    out
}

/// A safetensors file of `out` with `config` as its metadata entry, and `extra` entries.
pub(crate) fn serialize(
    out: &[(String, Vec<usize>, Out)],
    config: String,
    extra: &[(&str, String)],
) -> Result<Vec<u8>, ConvertError> {
    let encoded: Vec<(String, Vec<usize>, Dtype, Vec<u8>)> = out
        .iter()
        .map(|(n, s, o)| {
            let (d, b) = o.bytes();
            (n.clone(), s.clone(), d, b)
        })
        .collect();
    let views: Vec<(String, TensorView)> = encoded
        .iter()
        .map(|(n, s, d, b)| (n.clone(), TensorView::new(*d, s.clone(), b).expect("sizes match by construction")))
        .collect();
    let mut metadata = HashMap::from([("config".to_string(), config)]);
    for (k, v) in extra {
        metadata.insert(k.to_string(), v.clone());
    }
    let bytes = safetensors::serialize(views, Some(metadata)).map_err(|e| ConvertError::Serialize(e.to_string()))?;
    check_aligned(&bytes)?;
    Ok(bytes)
}

/// Every tensor of `bytes` starts at a multiple of its element size from the file's start
/// (safetensors pads the header to 8 bytes and orders tensors by alignment), so a file loaded
/// at an 8-byte aligned address (`include_bytes!` in an aligned static, flash, `mmap`) is read
/// in place by `mofusion_core::file`.
fn check_aligned(bytes: &[u8]) -> Result<(), ConvertError> {
    let st = mofusion_core::file::SafeTensors::parse(bytes).map_err(|e| ConvertError::Serialize(e.to_string()))?;
    let mut bad = None;
    st.names(|n| {
        let name: String = n.chars().map(|c| c.unwrap_or('?')).collect();
        if let Ok(Some(t)) = st.tensor(&name) {
            let at = t.bytes.as_ptr() as usize - bytes.as_ptr() as usize;
            if !at.is_multiple_of(t.dtype.size()) && bad.is_none() {
                bad = Some(name);
            }
        }
    })
    .map_err(|e| ConvertError::Serialize(e.to_string()))?;
    match bad {
        Some(name) => Err(ConvertError::Serialize(format!("tensor `{name}` would not be aligned in the file"))),
        None => Ok(()),
    }
}

/// Write `bytes` to `path` through a temporary file in the same folder and a rename, so a
/// failed run leaves nothing behind.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), ConvertError> {
    mofusion_runtime::io::atomic::write_atomic(path, bytes)
        .map_err(|e| ConvertError::Io { path: path.to_path_buf(), reason: format!("cannot write: {e}") })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rules_parse_and_apply_in_order() {
        let rules = parse_rules("# from the training repo\nnet.unet. -> \nmid.attn -> mid_attn  # renamed\n").unwrap();
        assert_eq!(rename("net.unet.mid.attn.to_q.weight", &rules).unwrap(), "mid_attn.to_q.weight");
        assert!(parse_rules("a = b").unwrap_err().to_string().contains("line 1"));
    }

    #[test]
    fn rules_that_would_exhaust_memory_are_refused() {
        // 64 doublings of every `a` would make a name of 2^64 bytes
        let bomb = parse_rules(&"a -> aa\n".repeat(64)).unwrap();
        let e = rename("time_mlp.a", &bomb).unwrap_err().to_string();
        assert_eq!(e, "mapping rules: rule 10 (`a -> aa`) makes `time_mlp.a` longer than 1024 bytes");
        let many = "x -> y\n".repeat(MAX_RULES + 1);
        assert_eq!(parse_rules(&many).unwrap_err().to_string(), "mapping rules: more than 10000 rules");
        let long = format!("{} -> b", "a".repeat(MAX_NAME + 1));
        assert!(parse_rules(&long).unwrap_err().to_string().contains("line 1: a side longer than 1024 bytes"));
    }
}
