//! The `mofusion` binary as a user runs it.

use std::path::PathBuf;
use std::process::Command;

fn reference(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../tests/data/reference").join(name)
}

fn mofusion(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_mofusion")).args(args).output().unwrap();
    (out.status.success(), String::from_utf8(out.stdout).unwrap(), String::from_utf8(out.stderr).unwrap())
}

#[test]
fn info_prints_config_parameters_types_and_size() {
    let path = reference("tiny-audio.safetensors");
    let (ok, out, err) = mofusion(&["info", path.to_str().unwrap()]);
    assert!(ok, "{err}");
    assert!(out.contains("(1.83 MB, 1832836 bytes)"), "{out}");
    assert!(out.contains("21 joints (63 channels), 30 fps, root `Hips`"), "{out}");
    assert!(out.contains("dim 8, mults [1, 2, 4, 8], kernel 5, groups 4, heads 2"), "{out}");
    assert!(out.contains("conditioning audio: 80 mel bands at 31.25 tokens/s → context 16"), "{out}");
    assert!(out.contains("parameters   448,855 (denoiser)"), "{out}");
    assert!(out.contains("weight types F32: 395 tensors, 448,981 values"), "{out}");
    assert!(out.contains("for 304 frames and 317 context tokens"), "{out}");
}

#[test]
fn info_on_a_truncated_file_fails_with_the_reason() {
    let bytes = std::fs::read(reference("tiny-none.safetensors")).unwrap();
    let dir = std::env::temp_dir().join(format!("mofusion-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let cut = dir.join("cut.safetensors");
    std::fs::write(&cut, &bytes[..bytes.len() - 1000]).unwrap();
    let (ok, out, err) = mofusion(&["info", cut.to_str().unwrap()]);
    std::fs::remove_dir_all(&dir).unwrap();
    assert!(!ok);
    assert!(out.is_empty());
    assert!(err.starts_with("error: ") && err.contains("truncated"), "{err}");
}

#[test]
fn info_refuses_a_plan_below_one_window() {
    let path = reference("tiny-none.safetensors");
    let (ok, _, err) = mofusion(&["info", path.to_str().unwrap(), "--frames", "4"]);
    assert!(!ok);
    assert!(err.contains("4 frames: the denoiser takes a positive multiple of 8"), "{err}");
}
