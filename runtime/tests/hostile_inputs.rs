//! The hardening issues' cases through the `mofusion` binary, each judged as SECURITY.md's
//! rules have it: a clean refusal (exit 1 or 2, one line naming the problem), at most 1 GB
//! resident and 5 s, no output file; and a request on a long-window model that plans only
//! what it asks for.

#[path = "../../tests/support/measured.rs"]
mod measured;

use measured::{assert_refused, run, Outcome};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

fn mofusion(args: &[&str]) -> Outcome {
    run(Command::new(env!("CARGO_BIN_EXE_mofusion")).args(args), Duration::from_secs(20))
}

fn shipped() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/bandai-text-int8.safetensors")
}

fn tiny(kind: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../tests/data/reference/tiny-{kind}.safetensors"))
}

fn temp_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("mofusion-hostile-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A model file with its config changed by `edit` and its float32 tensor `tensor`'s element
/// `at` set to `value` (when given): the header rewritten, the data as it was.
fn crafted(src: &Path, edit: impl Fn(&mut serde_json::Value), tensor: Option<(&str, usize, f32)>) -> Vec<u8> {
    let bytes = std::fs::read(src).unwrap();
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let mut header: serde_json::Value = serde_json::from_slice(&bytes[8..8 + n]).unwrap();
    let mut data = bytes[8 + n..].to_vec();
    let meta = header["__metadata__"].as_object_mut().unwrap();
    let mut cfg: serde_json::Value = serde_json::from_str(meta["config"].as_str().unwrap()).unwrap();
    edit(&mut cfg);
    meta.insert("config".into(), cfg.to_string().into());
    if let Some((name, at, value)) = tensor {
        let start = header[name]["data_offsets"][0].as_u64().unwrap() as usize + 4 * at;
        data[start..start + 4].copy_from_slice(&value.to_le_bytes());
    }
    let mut text = header.to_string().into_bytes();
    while !(8 + text.len()).is_multiple_of(8) {
        text.push(b' ');
    }
    let mut out = (text.len() as u64).to_le_bytes().to_vec();
    out.extend(text);
    out.extend(data);
    out
}

/// Model files are read by their length: a device, a pipe or a folder is refused before a
/// byte is read, never read until memory runs out (`/dev/zero` took 4.1 GB) or forever
/// (`/dev/urandom` hung).
#[test]
fn devices_pipes_and_folders_are_refused_as_model_files() {
    let dir = temp_dir("dev");
    let fifo = dir.join("fifo");
    let made = Command::new("mkfifo").arg(&fifo).status().unwrap();
    assert!(made.success());
    let folder = dir.join("folder.safetensors");
    std::fs::create_dir_all(&folder).unwrap();
    let out = dir.join("m.npy");
    for src in ["/dev/zero", "/dev/urandom", "/dev/null", fifo.to_str().unwrap(), folder.to_str().unwrap()] {
        for cmd in ["info", "bench"] {
            let o = mofusion(&[cmd, src]);
            assert_refused(&format!("{cmd} {src}"), &o, "not a regular file", None);
        }
        let o = mofusion(&["generate", src, "--seconds", "1", "-o", out.to_str().unwrap()]);
        assert_refused(&format!("generate {src}"), &o, "not a regular file", Some(&out));
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Sampler settings that once gave NaN motions (guidance or η of 3e38) or values near 1e32 m
/// (η 1e30) with exit code 0, and a statistic of 1e38 in the file: refused by name.
#[test]
fn non_finite_requests_are_refused_and_write_nothing() {
    let dir = temp_dir("finite");
    let out = dir.join("m.npy");
    let model = shipped();
    let m = model.to_str().unwrap();
    let o = out.to_str().unwrap();
    let base = ["generate", m, "--prompt", "a person walks normally", "--seconds", "1", "--steps", "2"];
    for (flag, value, says) in [
        ("--guidance", "3e38", "guidance"),
        ("--guidance", "NaN", "guidance"),
        ("--guidance", "inf", "guidance"),
        ("--guidance", "101", "guidance"),
        ("--eta", "3e38", "request `eta`"),
        ("--eta", "1e30", "request `eta`"),
        ("--eta", "-1", "request `eta`"),
    ] {
        let mut args = base.to_vec();
        args.extend([flag, value, "-o", o]);
        assert_refused(&format!("{flag} {value}"), &mofusion(&args), says, Some(&out));
    }
    // a model whose statistics would scale the motion past any coordinate
    let bad = dir.join("std.safetensors");
    std::fs::write(&bad, crafted(&tiny("none"), |_| {}, Some(("stats.std", 2, 1e38)))).unwrap();
    let o2 = mofusion(&["generate", bad.to_str().unwrap(), "--frames", "16", "--steps", "2", "-o", o]);
    assert_refused("stats.std 1e38", &o2, "stats.std holds 1e38", Some(&out));
    // condition features of 3e38 and NaN
    for (tag, value) in [("3e38", 3e38f32), ("NaN", f32::NAN)] {
        let feats = dir.join("f.npy");
        let mut npy = b"\x93NUMPY\x01\x00".to_vec();
        let mut h = "{'descr': '<f4', 'fortran_order': False, 'shape': (4, 384), }".to_string();
        while !(10 + h.len() + 1).is_multiple_of(64) {
            h.push(' ');
        }
        h.push('\n');
        npy.extend((h.len() as u16).to_le_bytes());
        npy.extend(h.as_bytes());
        npy.extend((0..4 * 384).flat_map(|_| value.to_le_bytes()));
        std::fs::write(&feats, npy).unwrap();
        let args = ["generate", m, "--condition", feats.to_str().unwrap(), "--seconds", "1", "--steps", "2", "-o", o];
        assert_refused(&format!("features {tag}"), &mofusion(&args), tag, Some(&out));
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Indices outside the motion are refused by name, not dropped.
#[test]
fn out_of_range_indices_are_refused_by_name() {
    let dir = temp_dir("indices");
    let none = tiny("none");
    let known = dir.join("known.npy");
    let k = known.to_str().unwrap();
    let n = none.to_str().unwrap();
    let made = mofusion(&["generate", n, "--frames", "60", "--steps", "2", "-o", k]);
    assert_eq!(made.code, Some(0), "{}", made.stderr);
    let out = dir.join("m.npy");
    for (flag, value, says) in
        [("--keyframes", "0,59,60,99999999999", "--keyframes 60"), ("--joints", "0,21,999", "--joints 21")]
    {
        let args = ["generate", n, "--frames", "60", "--known", k, flag, value, "-o", out.to_str().unwrap()];
        assert_refused(&format!("{flag} {value}"), &mofusion(&args), says, Some(&out));
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A one-sample WAV is music too short for any motion: the message says what it covers.
#[test]
fn a_one_sample_wav_is_too_short_and_says_what_it_covers() {
    let dir = temp_dir("wav");
    let wav = dir.join("one.wav");
    let mut b = b"RIFF".to_vec();
    b.extend(38u32.to_le_bytes());
    b.extend(b"WAVEfmt ");
    b.extend(16u32.to_le_bytes());
    b.extend(1u16.to_le_bytes()); // PCM
    b.extend(1u16.to_le_bytes()); // mono
    b.extend(16000u32.to_le_bytes());
    b.extend(32000u32.to_le_bytes());
    b.extend(2u16.to_le_bytes());
    b.extend(16u16.to_le_bytes());
    b.extend(b"data");
    b.extend(2u32.to_le_bytes());
    b.extend(1000i16.to_le_bytes());
    std::fs::write(&wav, b).unwrap();
    let out = dir.join("m.npy");
    let audio = tiny("audio");
    let args = ["generate", audio.to_str().unwrap(), "--music", wav.to_str().unwrap(), "--seconds", "1", "-o"];
    let o = mofusion(&[&args[..], &[out.to_str().unwrap()]].concat());
    assert_refused("one-sample WAV", &o, "mel frames of music cover", Some(&out));
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The memory of a request follows the request: the shipped model with a 20,000-frame window
/// (inside the memory budget) generates 2 s in the memory and time of a 2 s window (once it
/// planned and dry-ran the whole window: 87 MB and 0.9 s; now about 20 MB and 0.05 s).
#[test]
fn a_long_window_model_plans_only_the_requested_frames() {
    let dir = temp_dir("window");
    let long = dir.join("long.safetensors");
    std::fs::write(&long, crafted(&shipped(), |c| c["window_frames"] = 20_000.into(), None)).unwrap();
    let out = dir.join("m.npy");
    let args = ["generate", long.to_str().unwrap(), "--prompt", "a person walks normally", "--seconds", "2"];
    let o = mofusion(&[&args[..], &["--steps", "2", "-o", out.to_str().unwrap()]].concat());
    assert_eq!(o.code, Some(0), "{}", o.stderr);
    eprintln!("2 s on a 20,000-frame window: {:.0} MB resident, {:.2} s", o.peak_mb, o.seconds);
    assert!(o.peak_mb < 64.0, "{:.0} MB resident for a 2 s request", o.peak_mb);
    assert!(o.seconds < 5.0, "{:.1} s", o.seconds);
    assert!(out.exists());
    std::fs::remove_dir_all(&dir).unwrap();
}
