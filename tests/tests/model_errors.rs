//! A model file that is wrong in any of the ways named by the foundation issue is refused with
//! an error that names the problem, and never panics.

use mofusion_core::Error;
use mofusion_runtime::{LoadError, Model};
use mofusion_tests::{reference_dir, RawFile};
use safetensors::tensor::Dtype;
use serde_json::json;

fn tiny_audio() -> RawFile {
    RawFile::read(&reference_dir().join("tiny-audio.safetensors"))
}

fn load(raw: &RawFile) -> Result<Model, LoadError> {
    Model::from_bytes(&raw.to_bytes())
}

fn message(r: Result<Model, LoadError>) -> (LoadError, String) {
    let e = r.expect_err("the file must be refused");
    let m = e.to_string();
    (e, m)
}

#[test]
fn the_untouched_file_loads() {
    let m = load(&tiny_audio()).unwrap();
    assert_eq!(m.parameters(), 448_855);
}

#[test]
fn missing_tensor_is_named() {
    let mut raw = tiny_audio();
    raw.tensors.remove("downs.1.3.attn.to_k.weight").unwrap();
    let (e, m) = message(load(&raw));
    assert!(matches!(e, LoadError::Model(Error::MissingTensor { .. })), "{m}");
    assert_eq!(m, "missing tensor `downs.1.3.attn.to_k.weight`");
}

#[test]
fn wrong_shape_is_named_with_both_shapes() {
    let mut raw = tiny_audio();
    let t = raw.tensors.get_mut("mid_block1.blocks.0.block.0.weight").unwrap();
    assert_eq!(t.1, vec![64, 64, 5]);
    t.1 = vec![64, 64, 3];
    t.2.truncate(64 * 64 * 3 * 4);
    let (e, m) = message(load(&raw));
    assert!(matches!(e, LoadError::Model(Error::TensorShape { .. })), "{m}");
    assert_eq!(m, "tensor `mid_block1.blocks.0.block.0.weight` has shape [64, 64, 3], the config implies [64, 64, 5]");
}

#[test]
fn truncated_files_are_refused() {
    let bytes = std::fs::read(reference_dir().join("tiny-audio.safetensors")).unwrap();
    for cut in [0, 5, 60, bytes.len() / 2, bytes.len() - 1] {
        let (e, m) = message(Model::from_bytes(&bytes[..cut]));
        assert!(matches!(e, LoadError::Format { .. }), "cut at {cut}: {m}");
        assert!(m.contains("truncated"), "cut at {cut}: {m}");
    }
}

#[test]
fn config_fields_out_of_range_are_named() {
    let cases: [(&str, serde_json::Value, &str); 8] = [
        ("groups", json!(3), "config field `groups` = 3: must divide every level width dim × mults[l]"),
        ("heads", json!(0), "config field `heads` = 0: must be at least 1"),
        ("kernel", json!(4), "config field `kernel` = 4: must be odd and at most 31"),
        ("dim", json!(-8), "config field `dim`: invalid value: integer `-8`, expected usize"),
        ("mults", json!([1, 2, 4, 8, 8, 8, 8]), "config field `mults`: 7 levels, at most 6 are supported"),
        ("fps", json!(0.0), "config field `fps` = 0: must be in [1, 1000]"),
        ("format_version", json!(9), "config field `format_version`: 9 is not supported (this runtime reads 1)"),
        (
            "conditioning",
            json!({"kind": "video", "input_dim": 80, "context_dim": 16, "tokens_per_second": 31.25}),
            "config field `conditioning.kind`: unknown variant `video`, expected one of `none`, `audio`, `text`",
        ),
    ];
    for (key, value, want) in cases {
        let mut raw = tiny_audio();
        let mut cfg = raw.config();
        cfg[key] = value;
        raw.set_config(&cfg);
        let (_, m) = message(load(&raw));
        assert_eq!(m, want, "{key}");
    }
}

#[test]
fn a_missing_config_field_is_named() {
    let mut raw = tiny_audio();
    let mut cfg = raw.config();
    cfg["diffusion"].as_object_mut().unwrap().remove("steps");
    raw.set_config(&cfg);
    let (_, m) = message(load(&raw));
    assert_eq!(m, "config field `diffusion`: missing field `steps`");
}

#[test]
fn inconsistent_skeleton_is_refused() {
    let mut raw = tiny_audio();
    let mut cfg = raw.config();
    cfg["skeleton"]["parents"][4] = json!(7);
    raw.set_config(&cfg);
    let (e, m) = message(load(&raw));
    assert!(matches!(e, LoadError::Skeleton { .. }), "{m}");
    assert!(m.contains("joint 4 (`Head`) has parent 7"), "{m}");
}

#[test]
fn unexpected_tensor_is_named() {
    let mut raw = tiny_audio();
    raw.tensors.insert("downs.0.5.weight".into(), (Dtype::F32, vec![2], vec![0; 8]));
    let (_, m) = message(load(&raw));
    assert_eq!(m, "tensor `downs.0.5.weight` is not part of the model its config describes");
}

#[test]
fn no_config_no_model() {
    let mut raw = tiny_audio();
    raw.metadata.remove("config");
    let (e, _) = message(load(&raw));
    assert!(matches!(e, LoadError::NoConfig));
}

#[test]
fn other_dtypes_are_refused_by_name() {
    let mut raw = tiny_audio();
    let t = raw.tensors.get_mut("time_mlp.1.bias").unwrap();
    t.0 = Dtype::F16;
    t.2.truncate(t.2.len() / 2);
    let (_, m) = message(load(&raw));
    assert_eq!(m, "tensor `time_mlp.1.bias` has data type F16; biases, norms and embeddings must be F32");
    let mut raw = tiny_audio();
    let t = raw.tensors.get_mut("time_mlp.1.weight").unwrap();
    t.0 = Dtype::BF16;
    t.2.truncate(t.2.len() / 2);
    let (_, m) = message(load(&raw));
    assert_eq!(m, "tensor `time_mlp.1.weight` has data type BF16; model files hold F32, F16 and I8 (with scales)");
}

#[test]
fn int8_weights_need_their_scales() {
    let mut raw = tiny_audio();
    let t = raw.tensors.get_mut("time_mlp.1.weight").unwrap();
    t.0 = Dtype::I8;
    t.2.truncate(t.2.len() / 4);
    let (_, m) = message(load(&raw));
    assert_eq!(m, "missing tensor `time_mlp.1.weight.scale`");
    raw.tensors.insert("time_mlp.1.weight.scale".into(), (Dtype::F32, vec![31], vec![0; 31 * 4]));
    let (_, m) = message(load(&raw));
    assert_eq!(m, "tensor `time_mlp.1.weight.scale` has shape [31], the config implies [32]");
}

#[test]
fn zero_std_is_refused() {
    let mut raw = tiny_audio();
    raw.tensors.get_mut("stats.std").unwrap().2[8..12].copy_from_slice(&0f32.to_le_bytes());
    let (_, m) = message(load(&raw));
    assert!(m.contains("stats.std") && m.contains("index 2"), "{m}");
}

#[test]
fn unreadable_path_is_named() {
    let e = Model::load("no/such/model.safetensors").unwrap_err();
    assert!(e.to_string().starts_with("cannot read no/such/model.safetensors:"), "{e}");
}

#[test]
fn front_end_settings_that_are_not_implemented_are_refused_by_name() {
    let cases: [(&str, &str, serde_json::Value, &str); 5] = [
        ("audio", "window", json!("hamming"), "config field `audio.window`: unknown variant `hamming`, expected `hann`"),
        ("audio", "center", json!(false), "config field `audio.center` = 0: only centred frames (true) are implemented"),
        ("audio", "power", json!(1.0), "config field `audio.power` = 1: only the power spectrum (2) is implemented"),
        (
            "audio",
            "log",
            json!("log10(x)"),
            "config field `audio.log`: invalid value: string \"log10(x)\", expected `ln(max(x, FLOOR))` with a positive number FLOOR",
        ),
        ("diffusion", "prediction", json!("score"), "config field `diffusion.prediction`: unknown variant `score`, expected one of `epsilon`, `sample`, `v`"),
    ];
    for (section, key, value, want) in cases {
        let mut raw = tiny_audio();
        let mut cfg = raw.config();
        cfg[section][key] = value;
        raw.set_config(&cfg);
        let (_, m) = message(load(&raw));
        assert_eq!(m, want, "{section}.{key}");
    }
}

#[test]
fn unknown_config_fields_are_named() {
    let mut raw = tiny_audio();
    let mut cfg = raw.config();
    cfg["dropout"] = json!(0.5);
    cfg["audio"]["preemphasis"] = json!(0.97);
    raw.set_config(&cfg);
    let (_, m) = message(load(&raw));
    assert!(
        m.starts_with("config field `audio.preemphasis`: unknown field `preemphasis`")
            || m.starts_with("config field `dropout`"),
        "{m}"
    );
    cfg["audio"].as_object_mut().unwrap().remove("preemphasis");
    raw.set_config(&cfg);
    let (_, m) = message(load(&raw));
    assert!(m.starts_with("config field `dropout`: unknown field `dropout`"), "{m}");
}

/// NaN or infinity anywhere (a statistic, a bias, an f16 weight, an int8 scale) is refused at
/// load, naming the tensor: once, `stats.mean` NaN or a NaN weight loaded and every output
/// was NaN.
#[test]
fn non_finite_tensors_are_refused_by_name() {
    for (tensor, at, value) in [
        ("stats.mean", 4, f32::NAN),
        ("time_mlp.1.bias", 8, f32::INFINITY),
        ("downs.0.0.blocks.0.block.0.weight", 0, f32::NEG_INFINITY),
    ] {
        let mut raw = tiny_audio();
        raw.tensors.get_mut(tensor).unwrap().2[at..at + 4].copy_from_slice(&value.to_le_bytes());
        let (e, m) = message(load(&raw));
        assert!(matches!(e, LoadError::NonFinite { .. }), "{tensor}: {m}");
        assert!(m.starts_with(&format!("tensor `{tensor}` ")), "{m}");
        assert!(m.ends_with(&format!("holds a NaN or infinite value at flat index {}", at / 4)), "{m}");
    }
    // an f16 weight and an int8 scale, in converted files
    use mofusion_export::quantise::Quantisation;
    let bytes = tiny_audio().to_bytes();
    for wt in [mofusion_export::convert::WeightType::F16, mofusion_export::convert::WeightType::Int8] {
        let q = mofusion_export::requantise::requantise(&bytes, &Quantisation::plain(wt)).unwrap();
        let mut raw = mofusion_tests::RawFile::from_bytes(&q);
        let (name, len) = match wt {
            mofusion_export::convert::WeightType::F16 => ("time_mlp.1.weight", 2),
            _ => ("time_mlp.1.weight.scale", 4),
        };
        let nan: Vec<u8> =
            if len == 2 { half::f16::NAN.to_le_bytes().to_vec() } else { f32::NAN.to_le_bytes().to_vec() };
        raw.tensors.get_mut(name).unwrap().2[..len].copy_from_slice(&nan);
        let (_, m) = message(load(&raw));
        assert!(m.starts_with(&format!("tensor `{name}` ")) && m.contains("NaN"), "{wt:?}: {m}");
    }
}

/// A config that validates but cannot run: a window whose workspace would exceed the memory
/// budget (4 GiB by default) is refused at load, naming the field and the sizes, before any
/// memory is committed (`window_frames` 100000 once planned 80 GB).
#[test]
fn a_window_beyond_the_memory_budget_is_refused_at_load() {
    let mut raw = tiny_audio();
    let mut cfg = raw.config();
    cfg["window_frames"] = serde_json::json!(99_984);
    raw.set_config(&cfg);
    let started = std::time::Instant::now();
    let (e, m) = message(load(&raw));
    assert!(matches!(e, LoadError::ConfigJson { .. }), "{m}");
    assert!(m.starts_with("config field `window_frames`: a 99984-frame window plans"), "{m}");
    assert!(m.contains("above the 4.3 GB budget"), "{m}");
    assert!(started.elapsed().as_secs_f64() < 2.0, "{:?}", started.elapsed());
}

#[test]
fn a_tensor_named_twice_is_refused_by_name() {
    // the committed file with a second tensor renamed to the first's name (JSON allows
    // duplicate keys; the later one would silently win)
    let bytes = tiny_audio().to_bytes();
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let header = std::str::from_utf8(&bytes[8..8 + n]).unwrap();
    assert!(header.contains("\"time_mlp.1.bias\":"));
    let doubled = header.replacen("\"time_mlp.1.weight\":", "\"time_mlp.1.bias\":", 1);
    assert_ne!(doubled, header);
    let mut file = (doubled.len() as u64).to_le_bytes().to_vec();
    file.extend_from_slice(doubled.as_bytes());
    file.extend_from_slice(&bytes[8 + n..]);
    let (_, m) = message(Model::from_bytes(&file));
    assert_eq!(m, "not a valid safetensors model file: tensor `time_mlp.1.bias` appears twice in the header");
}

/// A file's recommended sampler is read back as written, defaults to DDIM-20 without one, and
/// a sampler the model cannot run is refused by name.
#[test]
fn the_recommended_sampler_is_read_and_checked() {
    let m = load(&tiny_audio()).unwrap();
    assert_eq!(m.config.sampler(), mofusion_runtime::model::config::Sampler { steps: 20, eta: 0.0, guidance: 1.0 });
    let mut raw = tiny_audio();
    let mut cfg = raw.config();
    cfg["sampler"] = json!({"steps": 4, "guidance": 2.5});
    raw.set_config(&cfg);
    let m = load(&raw).unwrap();
    assert_eq!(m.config.sampler(), mofusion_runtime::model::config::Sampler { steps: 4, eta: 0.0, guidance: 2.5 });
    for (sampler, want) in [
        (json!({"steps": 0}), "config field `sampler.steps`: 0 is not in 1..=1000 (the diffusion steps)"),
        (json!({"steps": 4, "eta": 2.0}), "config field `sampler.eta`: 2 is not in 0..=1"),
        (
            json!({"steps": 4, "guidance": -1.0}),
            "config field `sampler.guidance`: -1 is not a weight in 0..=100 (1 for a model without conditioning)",
        ),
        (
            json!({"steps": 4, "sigma": 1.0}),
            "config field `sampler.sigma`: unknown field `sigma`, expected one of `steps`, `eta`, `guidance`",
        ),
    ] {
        cfg["sampler"] = sampler;
        raw.set_config(&cfg);
        assert_eq!(message(load(&raw)).1, want);
    }
}

/// An audio model's tokens per second must be its front end's mel frames per second: 1000 once
/// loaded, and its music was then blamed as too short for every request.
#[test]
fn audio_tokens_per_second_must_match_the_front_end() {
    let mut raw = tiny_audio();
    let mut cfg = raw.config();
    cfg["conditioning"]["tokens_per_second"] = serde_json::json!(1000.0);
    raw.set_config(&cfg);
    let (e, m) = message(load(&raw));
    assert!(matches!(e, LoadError::ConfigJson { .. }), "{m}");
    assert_eq!(
        m,
        "config field `conditioning.tokens_per_second`: 1000 does not match the audio front end, which makes 31.25 \
         mel frames a second (sample_rate 16000 / hop 512)"
    );
}
