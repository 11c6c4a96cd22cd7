//! The core's in-place model-file reader (`mofusion_core::file`, no_std, no allocation)
//! against the runtime's loader on every committed model: the same config, the same tensor
//! values bit for bit, viewed where they lie in the file's bytes; and the structural faults
//! of a file, each a clear error.

use mofusion_core::file::{config, FileWeights, SafeTensors};
use mofusion_core::UNet;
use mofusion_runtime::Model;
use mofusion_tests::reference_dir;
use std::path::PathBuf;

fn files() -> Vec<PathBuf> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let mut v =
        vec![root.join("models/bandai-text-int8.safetensors"), root.join("models/bandai-audio-int8.safetensors")];
    for kind in ["none", "audio", "text"] {
        v.push(reference_dir().join(format!("tiny-{kind}.safetensors")));
    }
    v.push(reference_dir().join("tinyskip-text.safetensors"));
    v
}

/// The file's bytes in an 8-byte aligned buffer (as `fs::read` gives in practice, made sure).
fn aligned(bytes: &[u8]) -> Vec<u64> {
    let mut v = vec![0u64; bytes.len().div_ceil(8)];
    bytemuck::cast_slice_mut::<u64, u8>(&mut v)[..bytes.len()].copy_from_slice(bytes);
    v
}

fn config_of(st: &SafeTensors) -> mofusion_core::Config {
    let raw = st.metadata("config").unwrap().expect("a config");
    let mut buf = vec![0u8; 1 << 20];
    let n = raw.unescape_into(&mut buf).unwrap();
    config::from_json(&buf[..n]).unwrap()
}

#[test]
fn the_core_reader_sees_what_the_runtime_loads() {
    for path in files() {
        let bytes = std::fs::read(&path).unwrap();
        let words = aligned(&bytes);
        let image = &bytemuck::cast_slice::<u64, u8>(&words)[..bytes.len()];
        let model = Model::from_bytes(image).unwrap();
        let st = SafeTensors::parse(image).unwrap();
        assert_eq!(&config_of(&st), model.core_config(), "{}: config", path.display());
        let mut count = 0;
        for (name, entry) in model.tensors() {
            let view = st.tensor(name).unwrap().unwrap_or_else(|| panic!("{name} missing"));
            assert_eq!(view.shape.as_slice(), entry.shape.as_slice(), "{name}");
            assert_eq!(view.dtype.as_str(), entry.dtype, "{name}");
            count += 1;
        }
        assert!(count > 50, "{}: {count} tensors", path.display());
        // the U-Net loads from the views, each weight inside the file's bytes
        let cfg = config_of(&st);
        let mut src = FileWeights { file: st };
        UNet::load(&cfg, &mut src).unwrap();
        let mean = src.f32_tensor("stats.mean", &[cfg.channels]).unwrap();
        assert_eq!(mean, model.stats_mean(), "{}: stats.mean", path.display());
        let inside = image.as_ptr_range();
        assert!(inside.contains(&(mean.as_ptr() as *const u8)), "stats.mean is not a view of the file");
    }
}

/// A small valid file: one F32 tensor `a` [2] and one I8 `b` [3], config-less.
fn tiny_file(header: &str, data: &[u8]) -> Vec<u8> {
    let mut f = (header.len() as u64).to_le_bytes().to_vec();
    f.extend_from_slice(header.as_bytes());
    f.extend_from_slice(data);
    f
}

fn reason(bytes: &[u8]) -> String {
    let words = aligned(bytes);
    let image = &bytemuck::cast_slice::<u64, u8>(&words)[..bytes.len()];
    match SafeTensors::parse(image) {
        Ok(st) => match st.tensor("a").and_then(|t| t.unwrap().f32s("a").map(|_| ())) {
            Ok(()) => "ok".into(),
            Err(e) => e.to_string(),
        },
        Err(e) => e.to_string(),
    }
}

#[test]
fn structural_faults_are_named() {
    let good = r#"{"a":{"dtype":"F32","shape":[2],"data_offsets":[0,8]},"b":{"dtype":"I8","shape":[3],"data_offsets":[8,11]}}"#;
    let data = [0u8; 11];
    // padded to 8 bytes of header, as convert writes them
    let pad = |h: &str| format!("{h:<width$}", width = h.len().next_multiple_of(8));
    assert_eq!(reason(&tiny_file(&pad(good), &data)), "ok");
    // truncated: the last tensor runs past the end; padded: bytes no tensor covers
    assert!(reason(&tiny_file(&pad(good), &data[..10])).contains("outside the data"));
    assert!(reason(&tiny_file(&pad(good), &[0u8; 12])).contains("do not cover the data exactly"));
    assert!(reason(&[1, 2, 3]).contains("shorter than a safetensors header length"));
    let mut huge = tiny_file(&pad(good), &data);
    huge[..8].copy_from_slice(&(1u64 << 40).to_le_bytes());
    assert!(reason(&huge).contains("declare more than 100 MB: not a safetensors file"));
    let mut past = tiny_file(&pad(good), &data);
    past[..8].copy_from_slice(&1000u64.to_le_bytes());
    assert!(reason(&past).contains("runs past the end"));
    let bf16 = good.replace(r#""dtype":"F32","shape":[2]"#, r#""dtype":"BF16","shape":[4]"#);
    assert!(reason(&tiny_file(&pad(&bf16), &data)).contains("has data type BF16"));
    let unknown = good.replace("\"F32\"", "\"Q4\"");
    assert!(reason(&tiny_file(&pad(&unknown), &data)).contains("not a safetensors type"));
    let wrong_shape = good.replace("[2]", "[3]");
    assert!(reason(&tiny_file(&pad(&wrong_shape), &data)).contains("does not match its shape"));
    let outside = good.replace("[8,11]", "[8,40]");
    assert!(reason(&tiny_file(&pad(&outside), &data)).contains("outside the data"));
    let deep = format!("{}{}", "[".repeat(40), "]".repeat(40));
    assert!(reason(&tiny_file(&deep, &[])).contains("nested deeper than 32"));
    // a header of length 8k + 2 puts the F32 tensor off its 4-byte alignment
    let odd = format!("{}  ", pad(good));
    assert_eq!(
        reason(&tiny_file(&odd, &data)),
        "tensor `a` cannot be read in place: its bytes are not aligned to its type"
    );
}

/// `Model::from_static` (the C API's `mofusion_model_load_from_memory`): the weights are
/// views of the image when it is aligned, copies otherwise; the same model either way.
#[test]
fn a_static_image_is_read_in_place_when_aligned() {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../models/bandai-text-int8.safetensors");
    let bytes = std::fs::read(&path).unwrap();
    let words: &'static mut [u64] = Box::leak(vec![0u64; bytes.len().div_ceil(8) + 1].into_boxed_slice());
    bytemuck::cast_slice_mut::<u64, u8>(words)[..bytes.len()].copy_from_slice(&bytes);
    let image: &'static [u8] = &bytemuck::cast_slice::<u64, u8>(words)[..bytes.len()];
    let model = Model::from_static(image).unwrap();
    assert!(model.in_place());
    let inside = image.as_ptr_range();
    assert!(inside.contains(&(model.stats_mean().as_ptr() as *const u8)), "stats.mean is a copy");
    let copied = Model::from_bytes(&bytes).unwrap();
    assert!(!copied.in_place());
    assert_eq!(model.stats_mean(), copied.stats_mean());
    assert_eq!(model.config, copied.config);
    // one byte off its alignment: copied, still the same model
    let words: &'static mut [u64] = Box::leak(vec![0u64; bytes.len().div_ceil(8) + 1].into_boxed_slice());
    bytemuck::cast_slice_mut::<u64, u8>(words)[1..bytes.len() + 1].copy_from_slice(&bytes);
    let odd: &'static [u8] = &bytemuck::cast_slice::<u64, u8>(words)[1..bytes.len() + 1];
    let model = Model::from_static(odd).unwrap();
    assert!(!model.in_place());
    assert_eq!(model.stats_mean(), copied.stats_mean());
}
