//! PyTorch checkpoints made by `export/python/make_fixtures.py` with torch.save: each readable
//! one converts to every weight type and verifies within that type's tolerance; each broken
//! one is refused with a clear error.

use mofusion_export::checkpoint::{self, CkptError};
use mofusion_export::convert::{convert, parse_rules, ConvertError, WeightType};
use mofusion_export::quantise::Quantisation;
use mofusion_export::tolerance::for_weight_type;
use mofusion_export::verify::verify;
use mofusion_runtime::Model;
use std::path::{Path, PathBuf};

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("data/checkpoints")
}

fn config() -> String {
    std::fs::read_to_string(fixtures().join("tiny-audio.config.json")).unwrap()
}

fn temp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("mofusion-export-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

#[test]
fn four_checkpoints_convert_to_every_weight_type_and_verify() {
    let cases = [
        ("plain.pt", "verify-f32", vec![]),
        ("nested.pt", "verify-f32", vec!["ema".to_string()]),
        ("f16.pt", "verify-f16", vec![]),
        ("bf16.pt", "verify-bf16", vec![]),
    ];
    for (ckpt, vectors, nesting) in cases {
        let ck = checkpoint::read(&fixtures().join(ckpt), None).unwrap();
        assert_eq!(ck.nesting, nesting, "{ckpt}");
        assert_eq!(ck.stripped_module_prefix, ckpt == "nested.pt");
        let mut sizes = Vec::new();
        for wt in [WeightType::F32, WeightType::F16, WeightType::Int8] {
            let done = convert(&ck, &config(), &Quantisation::plain(wt), &[]).unwrap();
            sizes.push(done.bytes.len());
            // aligned in the file: the core reads every weight in place from an aligned copy
            let mut words = vec![0u64; done.bytes.len().div_ceil(8)];
            bytemuck::cast_slice_mut::<u64, u8>(&mut words)[..done.bytes.len()].copy_from_slice(&done.bytes);
            let image = &bytemuck::cast_slice::<u64, u8>(&words)[..done.bytes.len()];
            let file = mofusion_core::file::SafeTensors::parse(image).unwrap();
            let in_place = Model::from_bytes(image).unwrap();
            let mut src = mofusion_core::file::FileWeights { file };
            mofusion_core::UNet::load(in_place.core_config(), &mut src).unwrap();
            let path = temp(&format!("{ckpt}-{}.safetensors", wt.as_str()));
            std::fs::write(&path, &done.bytes).unwrap();
            let model = Model::load(&path).unwrap();
            let report = verify(&model, &fixtures().join(format!("{vectors}.safetensors"))).unwrap();
            println!(
                "{ckpt:10} {:5} ε̂ NMSE {:.3e} (bound {:.0e}), worst layer NMSE {:.3e}, DDIM-20 MPJPE {:.3} mm ({:.2e} of the spread), {} bytes",
                wt.as_str(),
                report.eps.nmse,
                for_weight_type(wt).layers.nmse,
                report.layers.iter().map(|r| r.nmse).fold(0.0, f64::max),
                report.motion.unwrap().mpjpe_mm,
                report.motion.unwrap().relative(),
                done.bytes.len()
            );
            assert!(report.pass(), "{ckpt} as {}: {}", wt.as_str(), report.table());
            assert_eq!(report.layers.len(), 41);
            std::fs::remove_file(&path).unwrap();
        }
        assert!(sizes[1] * 100 <= sizes[0] * 52 && sizes[2] * 100 <= sizes[0] * 30, "{ckpt}: sizes {sizes:?}");
    }
}

#[test]
fn the_malicious_pickle_is_refused_and_runs_nothing() {
    // make_fixtures.py pickled an object whose reduce is os.system("touch /tmp/mofusion-export-pwned")
    let pwned = Path::new("/tmp/mofusion-export-pwned");
    let _ = std::fs::remove_file(pwned);
    let e = checkpoint::read(&fixtures().join("malicious.pt"), None).unwrap_err();
    assert!(e.to_string().contains("`posix.system`, which is refused"), "{e}");
    assert!(!pwned.exists(), "the payload ran");
}

#[test]
fn broken_checkpoints_say_what_is_wrong() {
    let read = |name: &str| checkpoint::read(&fixtures().join(name), None).unwrap_err();
    assert!(matches!(read("legacy.pt"), CkptError::Legacy));
    assert!(read("legacy.pt").to_string().contains("re-save it with torch ≥ 1.6"));
    assert_eq!(read("cut-pickle.pt").to_string(), "the pickle is cut short at byte 81");
    assert_eq!(read("bad-opcode.pt").to_string(), "unknown pickle opcode 0xff at byte 2");
    assert_eq!(
        read("small-storage.pt").to_string(),
        "tensor `w` reaches element 6 of its storage, which holds 2 elements"
    );
    // a truncated zip
    let bytes = std::fs::read(fixtures().join("plain.pt")).unwrap();
    let cut = temp("cut.pt");
    std::fs::write(&cut, &bytes[..bytes.len() - 300]).unwrap();
    let e = checkpoint::read(&cut, None).unwrap_err();
    assert!(matches!(e, CkptError::Zip(_)), "{e}");
    assert!(e.to_string().starts_with("not a readable torch.save zip archive (truncated or corrupt?)"), "{e}");
    std::fs::remove_file(&cut).unwrap();
}

#[test]
fn every_mismatch_is_listed_at_once() {
    let ck = checkpoint::read(&fixtures().join("plain.pt"), None).unwrap();
    // kernel 3 instead of 5: every ResBlock and final convolution is mis-shaped; a rename
    // makes one tensor missing and one unexpected
    let mut cfg: serde_json::Value = serde_json::from_str(&config()).unwrap();
    cfg["kernel"] = 3.into();
    let rules = parse_rules("mid_attn.ff.2 -> mid_attn.ffn.2\n").unwrap();
    let Err(ConvertError::Mismatch { missing, unexpected, misshaped, not_float }) =
        convert(&ck, &cfg.to_string(), &Quantisation::plain(WeightType::F32), &rules)
    else {
        panic!("expected a mismatch")
    };
    assert_eq!(
        missing.iter().map(|m| m.0.as_str()).collect::<Vec<_>>(),
        ["mid_attn.ff.2.weight", "mid_attn.ff.2.bias"]
    );
    assert_eq!(unexpected.len(), 2);
    assert!(unexpected.iter().all(|u| u.0.starts_with("mid_attn.ffn.2.")));
    // 2 convolutions per ResBlock × 16 ResBlocks (8 down, 2 middle, 6 up) + the final block
    assert_eq!(misshaped.len(), 33);
    assert!(misshaped.contains(&("final_conv.0.block.0.weight".into(), vec![8, 8, 3], vec![8, 8, 5])));
    assert!(not_float.is_empty());
}

#[test]
fn statistics_are_required() {
    let ck = checkpoint::read(&fixtures().join("plain.pt"), None).unwrap();
    let mut cfg: serde_json::Value = serde_json::from_str(&config()).unwrap();
    cfg.as_object_mut().unwrap().remove("stats");
    let e = convert(&ck, &cfg.to_string(), &Quantisation::plain(WeightType::F32), &[]).err().unwrap();
    assert!(e.to_string().starts_with("data statistics: none found"), "{e}");
    cfg["stats"] = serde_json::json!({"mean": vec![0.0; 63], "std": vec![0.0; 63]});
    let e = convert(&ck, &cfg.to_string(), &Quantisation::plain(WeightType::F32), &[]).err().unwrap();
    assert_eq!(e.to_string(), "data statistics: std[0] = 0 is not positive");
}

/// With `MOFUSION_SMALL_CHECKPOINTS` (e.g. `target/checkpoints-small`, written by
/// `python export/python/make_fixtures.py --size small --out target/checkpoints-small`): the
/// `small` checkpoint verifies in every weight type and its int8 file is ≤ 0.27× the f32 one.
/// Reported as ignored (skipped) in a plain `cargo test`: run it with `-- --ignored`.
#[test]
#[ignore = "needs MOFUSION_SMALL_CHECKPOINTS (make_fixtures.py --size small), run with --ignored"]
fn small_checkpoint_verifies_and_int8_is_small() {
    let dir = std::env::var("MOFUSION_SMALL_CHECKPOINTS").expect("MOFUSION_SMALL_CHECKPOINTS must name the fixtures");
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(dir);
    let ck = checkpoint::read(&dir.join("plain.pt"), None).unwrap();
    let config = std::fs::read_to_string(dir.join("small-audio.config.json")).unwrap();
    let mut sizes = Vec::new();
    for wt in [WeightType::F32, WeightType::F16, WeightType::Int8] {
        let done = convert(&ck, &config, &Quantisation::plain(wt), &[]).unwrap();
        let path = temp(&format!("small-{}.safetensors", wt.as_str()));
        std::fs::write(&path, &done.bytes).unwrap();
        let report = verify(&Model::load(&path).unwrap(), &dir.join("verify-f32.safetensors")).unwrap();
        println!("small {}:\n{}", wt.as_str(), report.table());
        assert!(report.pass());
        sizes.push(done.bytes.len());
        std::fs::remove_file(&path).unwrap();
    }
    let ratio = sizes[2] as f64 / sizes[0] as f64;
    println!("int8 / f32 size: {ratio:.4}");
    assert!(ratio <= 0.27, "int8 is {ratio:.4} of f32");
}

#[test]
fn verify_fails_swapped_statistics_and_a_reference_without_them() {
    let ck = checkpoint::read(&fixtures().join("plain.pt"), None).unwrap();
    let mut cfg: serde_json::Value = serde_json::from_str(&config()).unwrap();
    let stats = cfg["stats"].clone();
    cfg["stats"] = serde_json::json!({"mean": stats["std"], "std": stats["mean"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap().abs() + 0.1).collect::<Vec<_>>()});
    let done = convert(&ck, &cfg.to_string(), &Quantisation::plain(WeightType::F32), &[]).unwrap();
    let path = temp("swapped-stats.safetensors");
    std::fs::write(&path, &done.bytes).unwrap();
    let report = verify(&Model::load(&path).unwrap(), &fixtures().join("verify-f32.safetensors")).unwrap();
    // the denoiser itself is exact: every layer and ε̂ pass, the statistics and motion do not
    assert!(report.eps.nmse <= 1e-9 && report.layers.iter().all(|r| r.nmse <= 1e-9));
    assert!(report.stats.unwrap().0 > 0.1, "{}", report.table());
    assert!(!report.pass(), "{}", report.table());
    assert!(report.table().contains("FAIL"));
    std::fs::remove_file(&path).unwrap();
    // a reference without stats and motion cannot prove them: it fails too
    let mut raw = mofusion_tests::RawFile::read(&fixtures().join("verify-f32.safetensors"));
    for k in ["stats.mean", "stats.std", "ddim20.motion"] {
        raw.tensors.remove(k);
    }
    let bare = temp("bare-reference.safetensors");
    std::fs::write(&bare, raw.to_bytes()).unwrap();
    let done = convert(&ck, &config(), &Quantisation::plain(WeightType::F32), &[]).unwrap();
    let path = temp("plain-f32.safetensors");
    std::fs::write(&path, &done.bytes).unwrap();
    let report = verify(&Model::load(&path).unwrap(), &bare).unwrap();
    assert!(report.stats.is_none() && report.motion.is_none() && !report.pass(), "{}", report.table());
    for p in [bare, path] {
        std::fs::remove_file(p).unwrap();
    }
}

/// `mofusion-export quantise` of an f32 model file gives the tensors `convert --dtype int8`
/// gives from the checkpoint, and keeps f16 where asked; MSE scales pass verify too.
#[test]
fn quantising_a_converted_model_matches_converting_to_int8() {
    use mofusion_export::quantise::ScaleRule;
    use mofusion_export::requantise::requantise;
    let ck = checkpoint::read(&fixtures().join("plain.pt"), None).unwrap();
    let f32_file = convert(&ck, &config(), &Quantisation::plain(WeightType::F32), &[]).unwrap().bytes;
    let int8 = convert(&ck, &config(), &Quantisation::plain(WeightType::Int8), &[]).unwrap().bytes;
    let again = requantise(&f32_file, &Quantisation::plain(WeightType::Int8)).unwrap();
    let (a, b) =
        (safetensors::SafeTensors::deserialize(&int8).unwrap(), safetensors::SafeTensors::deserialize(&again).unwrap());
    let mut names: Vec<String> = a.names().into_iter().map(str::to_string).collect();
    names.sort();
    let mut other: Vec<String> = b.names().into_iter().map(str::to_string).collect();
    other.sort();
    assert_eq!(names, other);
    for n in &names {
        let (x, y) = (a.tensor(n).unwrap(), b.tensor(n).unwrap());
        assert_eq!((x.dtype(), x.shape(), x.data()), (y.dtype(), y.shape(), y.data()), "{n}");
    }
    let q = Quantisation { weight_type: WeightType::Int8, scale: ScaleRule::Mse, keep_f16: vec!["final_conv.".into()] };
    let mixed = requantise(&f32_file, &q).unwrap();
    let st = safetensors::SafeTensors::deserialize(&mixed).unwrap();
    assert_eq!(st.tensor("final_conv.1.weight").unwrap().dtype(), safetensors::Dtype::F16);
    assert_eq!(st.tensor("downs.0.0.blocks.0.block.0.weight").unwrap().dtype(), safetensors::Dtype::I8);
    let path = temp("mixed.safetensors");
    std::fs::write(&path, &mixed).unwrap();
    let report = verify(&Model::load(&path).unwrap(), &fixtures().join("verify-f32.safetensors")).unwrap();
    assert!(report.pass(), "{}", report.table());
    std::fs::remove_file(&path).unwrap();
    // an int8 file is not a starting point
    assert!(requantise(&int8, &Quantisation::plain(WeightType::Int8))
        .unwrap_err()
        .contains("quantise starts from an f32 model file"));
}
