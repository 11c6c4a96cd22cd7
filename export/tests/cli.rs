//! `mofusion-export` as a user runs it: inspect, convert, verify, and failures that leave
//! nothing behind.

use std::path::PathBuf;
use std::process::Command;

fn fixture(name: &str) -> String {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../tests/data/checkpoints").join(name).to_str().unwrap().to_string()
}

fn export(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_mofusion-export")).args(args).output().unwrap();
    (out.status.success(), String::from_utf8(out.stdout).unwrap(), String::from_utf8(out.stderr).unwrap())
}

fn temp_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("mofusion-export-cli-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn inspect_shows_nesting_and_tensors() {
    let (ok, out, err) = export(&["inspect", &fixture("nested.pt")]);
    assert!(ok, "{err}");
    assert!(out.contains("state_dict ema, `module.` prefix stripped"), "{out}");
    assert!(out.contains("mid_attn.attn.to_q.weight float32 [64, 64]"), "{out}");
    // the state_dict has no statistics: the denoiser's 393 tensors
    assert!(out.contains("393 tensors, 448855 values"), "{out}");
}

#[test]
fn convert_then_verify_passes_and_a_wrong_reference_fails() {
    let dir = temp_dir("ok");
    let model = dir.join("m.safetensors");
    let m = model.to_str().unwrap();
    let (ok, out, err) = export(&[
        "convert",
        &fixture("bf16.pt"),
        "--config",
        &fixture("tiny-audio.config.json"),
        "-o",
        m,
        "--dtype",
        "int8",
    ]);
    assert!(ok, "{err}");
    assert!(out.contains("int8 weights"), "{out}");
    let (ok, out, _) = export(&["verify", m, "--reference", &fixture("verify-bf16.safetensors")]);
    assert!(ok, "{out}");
    assert!(out.contains("layer") && out.contains("cosine") && out.contains("PASS: worst NMSE"), "{out}");
    assert!(out.contains("DDIM-20 motion vs PyTorch, same noise: MPJPE"), "{out}");
    // f32 weights of the bf16 checkpoint against the f32 checkpoint's vectors: far above 1e-9
    let (ok, _, err) =
        export(&["convert", &fixture("bf16.pt"), "--config", &fixture("tiny-audio.config.json"), "-o", m]);
    assert!(ok, "{err}");
    let (ok, out, _) = export(&["verify", m, "--reference", &fixture("verify-f32.safetensors")]);
    assert!(!ok, "{out}");
    assert!(out.contains("FAIL: worst NMSE") && out.contains("f32 bound 1e-9"), "{out}");
    assert!(out.contains("over the bound"), "{out}");
    // several cases at once (a file and a folder of them): one fails, so the run fails and
    // the summary names the worst
    let refs = dir.join("refs");
    std::fs::create_dir_all(&refs).unwrap();
    std::fs::copy(fixture("verify-bf16.safetensors"), refs.join("a.safetensors")).unwrap();
    let (ok, out, _) =
        export(&["verify", m, "--reference", &fixture("verify-f32.safetensors"), refs.to_str().unwrap()]);
    assert!(!ok, "{out}");
    assert!(out.contains("== FAIL over 2 cases: worst NMSE"), "{out}");
    assert!(out.contains("verify-f32.safetensors), worst DDIM-20 motion"), "{out}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn failed_conversions_leave_nothing() {
    let dir = temp_dir("fail");
    let out = dir.join("m.safetensors");
    let o = out.to_str().unwrap();
    let cfg = fixture("tiny-audio.config.json");
    for (ckpt, extra, want) in [
        ("malicious.pt", vec![], "`posix.system`, which is refused"),
        ("legacy.pt", vec![], "legacy (pre-1.6, non-zip)"),
        ("plain.pt", vec!["--dtype", "int4"], "--dtype int4: expected f32, f16 or int8"),
        ("small-storage.pt", vec![], "reaches element 6 of its storage"),
    ] {
        let f = fixture(ckpt);
        let mut args = vec!["convert", f.as_str(), "--config", cfg.as_str(), "-o", o];
        args.extend(extra.iter());
        let (ok, _, err) = export(&args);
        assert!(!ok && err.contains(want), "{ckpt}: {err}");
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 0, "{ckpt} left a file");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn oversized_or_binary_text_inputs_and_rule_bombs_are_refused_by_name() {
    let dir = temp_dir("limits");
    let out = dir.join("m.safetensors");
    let o = out.to_str().unwrap();
    let config = fixture("tiny-audio.config.json");
    // a config of 17 MB (sparse: nothing is written), a config that is not UTF-8
    let huge = dir.join("huge.json");
    std::fs::File::create(&huge).unwrap().set_len(17 << 20).unwrap();
    let (ok, _, err) = export(&["convert", &fixture("plain.pt"), "--config", huge.to_str().unwrap(), "-o", o]);
    assert!(!ok && err.contains("huge.json: larger than 16777216 bytes"), "{err}");
    let binary = dir.join("binary.json");
    std::fs::write(&binary, [b'{', 0xff, b'}']).unwrap();
    let (ok, _, err) = export(&["convert", &fixture("plain.pt"), "--config", binary.to_str().unwrap(), "-o", o]);
    assert!(!ok && err.contains("binary.json: not UTF-8 text"), "{err}");
    // rules that double every `.` 64 times: refused at the rule that passes 1024 bytes
    let rules = dir.join("bomb.rules");
    std::fs::write(&rules, ". -> ..\n".repeat(64)).unwrap();
    let (ok, _, err) =
        export(&["convert", &fixture("plain.pt"), "--config", &config, "--map", rules.to_str().unwrap(), "-o", o]);
    assert!(!ok && err.contains("longer than 1024 bytes"), "{err}");
    assert!(!out.exists());
    let _ = std::fs::remove_dir_all(&dir);
}
