//! Reading PyTorch checkpoints: the zip format of `torch.save` (`.pt`, `.pth`, `.ckpt`) through
//! the safe pickle reader, or `.safetensors`; finding the state_dict inside (`state_dict`,
//! `model`, `ema`, `model_state_dict`, a `module.` prefix); tensors to f32.

use crate::pickle::{self, StorageType, TensorRef, Value};
use safetensors::tensor::Dtype;
use safetensors::SafeTensors;
use std::collections::BTreeMap;
use std::fmt;
use std::io::Read;
use std::path::Path;

/// One tensor of a checkpoint, as f32 (`values` is `None` for integer and bool tensors).
#[derive(Clone, Debug, PartialEq)]
pub struct CkptTensor {
    /// As PyTorch names it: `float32`, `float16`, `bfloat16`, `int64`, …
    pub dtype: String,
    pub shape: Vec<usize>,
    pub values: Option<Vec<f32>>,
}

#[derive(Debug, Default)]
pub struct Checkpoint {
    /// `zip (torch.save)` or `safetensors`.
    pub format: &'static str,
    /// The keys descended to reach the state_dict (`["ema"]`), empty at the top level.
    pub nesting: Vec<String>,
    /// Whether a `module.` prefix was stripped from every name.
    pub stripped_module_prefix: bool,
    /// Entries of the state_dict level that are not tensors (`_metadata`, counters, …).
    pub skipped: Vec<String>,
    pub tensors: BTreeMap<String, CkptTensor>,
}

#[derive(Debug)]
pub enum CkptError {
    Io(String),
    /// The pre-1.6 format of `torch.save`.
    Legacy,
    Zip(String),
    Pickle(pickle::PickleError),
    /// The archive or pickle is readable but not a state_dict this reader understands.
    Layout(String),
    /// A tensor's shape and strides reach past its storage.
    Storage {
        tensor: String,
        needs: usize,
        has: usize,
    },
    /// A view with more elements than its storage (stride 0 or overlapping strides: a
    /// broadcast), which the reader refuses rather than materialise.
    Broadcast {
        tensor: String,
        elements: usize,
        storage: usize,
    },
    Safetensors(String),
}

impl fmt::Display for CkptError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CkptError::Io(e) => write!(f, "{e}"),
            CkptError::Legacy => write!(
                f,
                "this is the legacy (pre-1.6, non-zip) torch.save format: re-save it with torch ≥ 1.6, \
                 e.g. torch.save(torch.load(path), new_path)"
            ),
            CkptError::Zip(e) => write!(f, "not a readable torch.save zip archive (truncated or corrupt?): {e}"),
            CkptError::Pickle(e) => write!(f, "{e}"),
            CkptError::Layout(e) => write!(f, "{e}"),
            CkptError::Storage { tensor, needs, has } => {
                write!(f, "tensor `{tensor}` reaches element {needs} of its storage, which holds {has} elements")
            }
            CkptError::Broadcast { tensor, elements, storage } => write!(
                f,
                "tensor `{tensor}` is a view of {elements} elements over a storage of {storage} (a broadcast or \
                 overlapping view, e.g. from expand()); weights are stored whole: save it with .contiguous()"
            ),
            CkptError::Safetensors(e) => write!(f, "not a valid safetensors file: {e}"),
        }
    }
}

impl std::error::Error for CkptError {}

/// Keys under which training scripts nest their state_dict, in the order they are tried
/// (EMA weights first: they are the ones to deploy).
pub const NESTING_KEYS: [&str; 4] = ["ema", "model_state_dict", "state_dict", "model"];

/// Read a checkpoint file; `key` forces the nesting key to descend into.
pub fn read(path: &Path, key: Option<&str>) -> Result<Checkpoint, CkptError> {
    let bytes = mofusion_runtime::read::read_capped(path, mofusion_runtime::read::MAX_MODEL_BYTES)
        .map_err(|e| CkptError::Io(format!("cannot read {}: {e}", path.display())))?;
    let safetensors_ext = path.extension().is_some_and(|e| e == "safetensors");
    parse(&bytes, safetensors_ext, key).map_err(|e| match e {
        CkptError::Layout(m) if m.starts_with("neither") => CkptError::Layout(format!("{}: {m}", path.display())),
        e => e,
    })
}

/// A checkpoint from its bytes (`safetensors_ext`: the file's name says safetensors); `key` as
/// for [`read`].
pub fn parse(bytes: &[u8], safetensors_ext: bool, key: Option<&str>) -> Result<Checkpoint, CkptError> {
    // the extension, then the header's shape, before the legacy-pickle sniff: a safetensors
    // header length whose low byte is 0x80 (1 file in 32) once read as a legacy torch file
    if bytes.starts_with(b"PK") {
        read_zip(bytes, key)
    } else if safetensors_ext || looks_like_safetensors(bytes) {
        read_safetensors(bytes)
    } else if bytes.first() == Some(&0x80) {
        Err(CkptError::Legacy)
    } else if bytes.len() >= 8 {
        read_safetensors(bytes)
    } else {
        Err(CkptError::Layout("neither a torch.save zip nor safetensors".into()))
    }
}

/// An 8-byte little-endian length that fits the file, then `{`: a safetensors header.
fn looks_like_safetensors(bytes: &[u8]) -> bool {
    bytes.len() > 8 && bytes[8] == b'{' && {
        let mut n = [0u8; 8];
        n.copy_from_slice(&bytes[..8]);
        u64::from_le_bytes(n) <= (bytes.len() - 8) as u64
    }
}

fn read_zip(bytes: &[u8], key: Option<&str>) -> Result<Checkpoint, CkptError> {
    let mut zip = zip::ZipArchive::new(std::io::Cursor::new(bytes)).map_err(|e| CkptError::Zip(e.to_string()))?;
    let pkl = (0..zip.len())
        .filter_map(|i| zip.name_for_index(i).and_then(|n| n.ok()).map(|n| n.to_string()))
        .find(|n| n == "data.pkl" || n.ends_with("/data.pkl"))
        .ok_or_else(|| CkptError::Zip("no data.pkl record in the archive".into()))?;
    let prefix = pkl.trim_end_matches("data.pkl").to_string();
    let mut read_entry = |name: &str| -> Result<Vec<u8>, CkptError> {
        let mut f = zip.by_name(name).map_err(|e| CkptError::Zip(format!("record {name}: {e}")))?;
        // the declared size is only a hint: a hostile archive may claim anything
        let mut out = Vec::with_capacity((f.size() as usize).min(1 << 26));
        f.read_to_end(&mut out).map_err(|e| CkptError::Zip(format!("record {name}: {e}")))?;
        Ok(out)
    };
    let root = pickle::load(&read_entry(&pkl)?).map_err(CkptError::Pickle)?;
    let mut ck = Checkpoint { format: "zip (torch.save)", ..Default::default() };
    let entries = descend(root, key, &mut ck)?;
    let mut storages: BTreeMap<String, Vec<u8>> = BTreeMap::new();
    for (name, value) in entries {
        match value {
            Value::Tensor(t) => {
                if !storages.contains_key(&t.key) {
                    let data = read_entry(&format!("{prefix}data/{}", t.key))?;
                    storages.insert(t.key.clone(), data);
                }
                let tensor = materialise(&name, &t, &storages[&t.key])?;
                ck.tensors.insert(name, tensor);
            }
            _ => ck.skipped.push(name),
        }
    }
    strip_module(&mut ck);
    Ok(ck)
}

/// Find the state_dict level and return its `(name, value)` entries.
fn descend(root: Value, key: Option<&str>, ck: &mut Checkpoint) -> Result<Vec<(String, Value)>, CkptError> {
    let mut level = root;
    loop {
        let Value::Dict(entries) = level else {
            return Err(CkptError::Layout("the checkpoint is not a dict (a state_dict or a dict holding one)".into()));
        };
        let has_tensors = entries.iter().any(|(_, v)| matches!(v, Value::Tensor(_)));
        let wanted: Vec<&str> = match key {
            Some(k) if ck.nesting.is_empty() => vec![k],
            _ if has_tensors => vec![],
            _ => NESTING_KEYS.to_vec(),
        };
        let next = wanted.iter().find_map(|want| {
            entries.iter().position(|(k, v)| matches!(k, Value::Str(s) if s == want) && matches!(v, Value::Dict(_)))
        });
        match next {
            Some(i) => {
                let (k, v) = entries.into_iter().nth(i).expect("index from position");
                if let Value::Str(s) = k {
                    ck.nesting.push(s);
                }
                level = v;
            }
            None if key.is_some() && ck.nesting.is_empty() => {
                return Err(CkptError::Layout(format!("the checkpoint has no dict under `{}`", key.unwrap_or(""))));
            }
            None => {
                let mut out = Vec::new();
                for (k, v) in entries {
                    match k {
                        Value::Str(s) => out.push((s, v)),
                        other => out.push((format!("{other:?}"), v)),
                    }
                }
                if !out.iter().any(|(_, v)| matches!(v, Value::Tensor(_))) {
                    let keys: Vec<&str> = out.iter().map(|(k, _)| k.as_str()).collect();
                    return Err(CkptError::Layout(format!(
                        "no tensors found; the top-level keys are {keys:?} (pass --key to name the state_dict)"
                    )));
                }
                return Ok(out);
            }
        }
    }
}

fn materialise(name: &str, t: &TensorRef, storage: &[u8]) -> Result<CkptTensor, CkptError> {
    let has = storage.len() / t.storage.size();
    if t.storage_numel > has {
        return Err(CkptError::Storage { tensor: name.into(), needs: t.storage_numel, has });
    }
    let too_big = || CkptError::Storage { tensor: name.into(), needs: usize::MAX, has: t.storage_numel };
    let count = t.shape.iter().try_fold(1usize, |a, &d| a.checked_mul(d)).ok_or_else(too_big)?;
    // the last element the view reaches, without overflow on hostile strides
    let last = if count == 0 {
        0
    } else {
        let mut reach = t.offset;
        for (&d, &s) in t.shape.iter().zip(&t.stride) {
            reach = (d - 1).checked_mul(s).and_then(|x| reach.checked_add(x)).ok_or_else(too_big)?;
        }
        reach + 1
    };
    if last > t.storage_numel {
        return Err(CkptError::Storage { tensor: name.into(), needs: last, has: t.storage_numel });
    }
    // a view's elements are bounded by its storage's, which the file's bytes bound: stride 0
    // would let a 2 KB file ask for gigabytes
    if count > t.storage_numel {
        return Err(CkptError::Broadcast { tensor: name.into(), elements: count, storage: t.storage_numel });
    }
    let dtype = t.storage.dtype().to_string();
    let float =
        matches!(t.storage, StorageType::Float | StorageType::Half | StorageType::BFloat16 | StorageType::Double);
    if !float {
        return Ok(CkptTensor { dtype, shape: t.shape.clone(), values: None });
    }
    let element = |i: usize| -> f32 { to_f32(t.storage, &storage[i * t.storage.size()..]) };
    // walk the view in row-major order of its shape
    let mut values = Vec::with_capacity(count);
    let mut index = vec![0usize; t.shape.len()];
    for _ in 0..count {
        let at = t.offset + index.iter().zip(&t.stride).map(|(i, s)| i * s).sum::<usize>();
        values.push(element(at));
        for d in (0..index.len()).rev() {
            index[d] += 1;
            if index[d] < t.shape[d] {
                break;
            }
            index[d] = 0;
        }
    }
    Ok(CkptTensor { dtype, shape: t.shape.clone(), values: Some(values) })
}

/// The little-endian float element at the start of `b`, as f32 (f16 and bf16 exactly).
fn to_f32(ty: StorageType, b: &[u8]) -> f32 {
    match ty {
        StorageType::Half => half::f16::from_bits(u16::from_le_bytes([b[0], b[1]])).to_f32(),
        StorageType::BFloat16 => f32::from_bits((u16::from_le_bytes([b[0], b[1]]) as u32) << 16),
        StorageType::Double => f64::from_le_bytes(b[..8].try_into().expect("8 bytes")) as f32,
        _ => f32::from_le_bytes([b[0], b[1], b[2], b[3]]),
    }
}

fn strip_module(ck: &mut Checkpoint) {
    if !ck.tensors.is_empty() && ck.tensors.keys().all(|k| k.starts_with("module.")) {
        let tensors = std::mem::take(&mut ck.tensors);
        ck.tensors = tensors.into_iter().map(|(k, v)| (k["module.".len()..].to_string(), v)).collect();
        ck.stripped_module_prefix = true;
    }
}

fn read_safetensors(bytes: &[u8]) -> Result<Checkpoint, CkptError> {
    let st = SafeTensors::deserialize(bytes).map_err(|e| CkptError::Safetensors(e.to_string()))?;
    let mut ck = Checkpoint { format: "safetensors", ..Default::default() };
    for (name, view) in st.tensors() {
        let d = view.data();
        let floats = |ty: StorageType| Some(d.chunks_exact(ty.size()).map(|b| to_f32(ty, b)).collect());
        let (dtype, values) = match view.dtype() {
            Dtype::F32 => ("float32", floats(StorageType::Float)),
            Dtype::F16 => ("float16", floats(StorageType::Half)),
            Dtype::BF16 => ("bfloat16", floats(StorageType::BFloat16)),
            Dtype::I8 => ("int8", None),
            Dtype::I64 => ("int64", None),
            Dtype::I32 => ("int32", None),
            _ => ("other", None),
        };
        ck.tensors.insert(name, CkptTensor { dtype: dtype.to_string(), shape: view.shape().to_vec(), values });
    }
    strip_module(&mut ck);
    Ok(ck)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn strided_views_are_gathered_in_row_major_order() {
        // torch.arange(12.).reshape(3, 4).t(): shape (4, 3), stride (1, 4)
        let storage: Vec<u8> = (0..12).flat_map(|i| (i as f32).to_le_bytes()).collect();
        let t = TensorRef {
            storage: StorageType::Float,
            key: "0".into(),
            storage_numel: 12,
            offset: 0,
            shape: vec![4, 3],
            stride: vec![1, 4],
        };
        let v = materialise("d", &t, &storage).unwrap().values.unwrap();
        assert_eq!(v, vec![0.0, 4.0, 8.0, 1.0, 5.0, 9.0, 2.0, 6.0, 10.0, 3.0, 7.0, 11.0]);
    }

    #[test]
    fn a_storage_too_small_for_the_view_is_an_error() {
        let storage: Vec<u8> = (0..6).flat_map(|i| (i as f32).to_le_bytes()).collect();
        let t = TensorRef {
            storage: StorageType::Float,
            key: "0".into(),
            storage_numel: 6,
            offset: 2,
            shape: vec![2, 3],
            stride: vec![3, 1],
        };
        let e = materialise("w", &t, &storage).unwrap_err();
        assert_eq!(e.to_string(), "tensor `w` reaches element 8 of its storage, which holds 6 elements");
        let t = TensorRef { storage_numel: 10, offset: 0, ..t };
        let e = materialise("w", &t, &storage).unwrap_err();
        assert_eq!(e.to_string(), "tensor `w` reaches element 10 of its storage, which holds 6 elements");
    }
}

#[cfg(test)]
mod hostile {
    use super::*;

    /// Views with more elements than their storage (the issue's 2 KB file of stride-0 views
    /// asked for 7.7 GB): refused by name, nothing allocated for them.
    #[test]
    fn broadcast_views_are_refused_not_materialised() {
        let storage = vec![0u8; 16];
        let base = TensorRef {
            storage: StorageType::Float,
            key: "0".into(),
            storage_numel: 4,
            offset: 0,
            shape: vec![1 << 27, 4],
            stride: vec![0, 1],
        };
        let cases: [(Vec<usize>, Vec<usize>); 10] = [
            (vec![1 << 27, 4], vec![0, 1]),
            (vec![4, 1 << 27], vec![1, 0]),
            (vec![5], vec![0]),
            (vec![2, 2, 2], vec![0, 0, 1]),
            (vec![8], vec![0]),
            (vec![3, 2], vec![1, 1]),
            (vec![2, 3], vec![1, 1]),
            (vec![1 << 20, 1 << 20], vec![0, 0]),
            (vec![4, 4], vec![0, 1]),
            (vec![2, 4], vec![1, 0]),
        ];
        for (shape, stride) in cases {
            let t = TensorRef { shape: shape.clone(), stride: stride.clone(), ..base.clone() };
            let e = materialise("w", &t, &storage).unwrap_err();
            assert!(matches!(e, CkptError::Broadcast { storage: 4, .. }), "{shape:?} {stride:?}: {e}");
        }
        // a view over part of its storage, or all of it transposed, is read
        let t = TensorRef { shape: vec![2, 2], stride: vec![1, 2], ..base };
        assert_eq!(materialise("w", &t, &storage).unwrap().shape, vec![2, 2]);
    }

    #[test]
    fn overflowing_shapes_and_strides_are_errors_not_panics() {
        let storage = vec![0u8; 16];
        let t = TensorRef {
            storage: StorageType::Float,
            key: "0".into(),
            storage_numel: 4,
            offset: 0,
            shape: vec![usize::MAX, 3],
            stride: vec![usize::MAX / 2, 1],
        };
        assert!(matches!(materialise("w", &t, &storage), Err(CkptError::Storage { .. })));
        let t = TensorRef { shape: vec![2, 2], stride: vec![usize::MAX, 1], ..t };
        assert!(matches!(materialise("w", &t, &storage), Err(CkptError::Storage { .. })));
    }
}

#[cfg(test)]
mod sniff_tests {
    use super::*;

    #[test]
    fn a_safetensors_header_length_starting_with_0x80_is_not_a_legacy_pickle() {
        let mut header = r#"{"w":{"dtype":"F32","shape":[1],"data_offsets":[0,4]}}"#.to_string();
        while header.len() < 0x180 {
            header.push(' ');
        }
        let mut bytes = (header.len() as u64).to_le_bytes().to_vec();
        assert_eq!(bytes[0], 0x80);
        bytes.extend_from_slice(header.as_bytes());
        bytes.extend_from_slice(&1.5f32.to_le_bytes());
        let dir = std::env::temp_dir().join(format!("mofusion-sniff-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        for name in ["w.safetensors", "w.bin"] {
            let path = dir.join(name);
            std::fs::write(&path, &bytes).unwrap();
            let ck = read(&path, None).unwrap_or_else(|e| panic!("{name}: {e}"));
            assert_eq!(ck.format, "safetensors", "{name}");
        }
        // a real legacy pickle still gets the legacy message
        let path = dir.join("old.pt");
        std::fs::write(&path, [0x80, 0x02, 0x8a, 0x0a, 0x6c, 0xfc, 0x9c, 0x46, 0xf9, 0x20]).unwrap();
        assert!(matches!(read(&path, None), Err(CkptError::Legacy)));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
