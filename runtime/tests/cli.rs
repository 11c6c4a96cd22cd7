//! The `mofusion` binary as a user runs it.

use mofusion::Model;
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
    assert!(out.contains("for 304 frames and 319 context tokens"), "{out}");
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

#[test]
fn info_plan_prints_the_sampling_workspace_a_firmware_declares() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../models/bandai-text-int8.safetensors");
    let model = mofusion::Model::load(path).unwrap();
    let c = model.core_config();
    for (frames, guidance, planned) in [("120", false, 120), ("101", true, 104)] {
        let mut args = vec!["info", path, "--plan", "--frames", frames];
        if guidance {
            args.push("--guidance");
        }
        let (ok, out, err) = mofusion(&args);
        assert!(ok, "{err}");
        let plan = mofusion_core::Plan::sampling(c, planned, c.tokens_for(planned), guidance).unwrap();
        assert!(out.contains(&format!("workspace floats {}\n", plan.floats)), "{out}");
        assert!(out.contains(&format!("workspace bytes  {}\n", plan.bytes())), "{out}");
        assert!(out.contains(&format!("pub const WORKSPACE_FLOATS: usize = {};", plan.floats)), "{out}");
        assert!(out.starts_with(&format!("frames           {planned}\n")), "{out}");
    }
}

fn temp_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("mofusion-cli-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn generate_writes_a_motion_npy_and_is_reproducible() {
    let dir = temp_dir("gen");
    let model = reference("tiny-none.safetensors");
    let (a, b) = (dir.join("a.npy"), dir.join("b.npy"));
    for out in [&a, &b] {
        let (ok, stdout, err) = mofusion(&[
            "generate",
            model.to_str().unwrap(),
            "--frames",
            "50",
            "--steps",
            "5",
            "--seed",
            "11",
            "-o",
            out.to_str().unwrap(),
        ]);
        assert!(ok, "{err}");
        assert!(stdout.contains("50 frames (1.67 s at 30 fps), 21 joints"), "{stdout}");
    }
    let bytes = std::fs::read(&a).unwrap();
    let (shape, values) = mofusion::io::npy::decode(&bytes).unwrap();
    assert_eq!(shape, vec![50, 21, 3]);
    assert!(values.iter().all(|v| v.is_finite()));
    assert_eq!(bytes, std::fs::read(&b).unwrap());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn generate_refuses_bad_requests_and_writes_nothing() {
    let dir = temp_dir("bad");
    let (none, audio) = (reference("tiny-none.safetensors"), reference("tiny-audio.safetensors"));
    let out = dir.join("m.npy");
    let o = out.to_str().unwrap();
    for (model, args, want) in [
        (&none, vec!["--frames", "16", "--steps", "0"], "request `steps`: must be in 1..=T"),
        (&none, vec!["--frames", "16", "--eta", "-1"], "request `eta`: must be in 0..=1 (0 deterministic, 1 DDPM-like; above 1 the step's variance exceeds its budget)"),
        (&none, vec!["--seconds", "-2"], "--seconds -2: must be a positive number"),
        (&audio, vec!["--frames", "16"], "request `condition`: this model takes a condition of kind `audio`"),
    ] {
        let mut full = vec!["generate", model.to_str().unwrap(), "-o", o];
        full.extend(args.iter());
        let (ok, _, err) = mofusion(&full);
        assert!(!ok);
        assert!(err.contains(want), "{args:?}: {err}");
        assert!(!out.exists(), "{args:?} left a file");
    }
    assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 0, "no temporary file is left either");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn generate_dances_to_a_music_file() {
    let dir = temp_dir("music");
    let out = dir.join("dance.npy");
    let music = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../tests/data/audio-files/tone-48k-pcm24-stereo.wav");
    let model = reference("tiny-audio.safetensors");
    let (ok, stdout, err) = mofusion(&[
        "generate",
        model.to_str().unwrap(),
        "--music",
        music.to_str().unwrap(),
        "--steps",
        "4",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    // 0.5 s of music → 15 frames at 30 fps
    assert!(stdout.contains("15 frames (0.50 s at 30 fps)"), "{stdout}");
    let (shape, _) = mofusion::io::npy::decode(&std::fs::read(&out).unwrap()).unwrap();
    assert_eq!(shape, vec![15, 21, 3]);
    let none = reference("tiny-none.safetensors");
    let (ok, _, err) = mofusion(&[
        "generate",
        none.to_str().unwrap(),
        "--music",
        music.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(!ok && err.contains("--music: this model is not conditioned on audio"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn music_too_short_for_the_motion_says_what_it_covers_at_the_models_rate() {
    let dir = temp_dir("short-music");
    // a WAV of one sample: one mel frame (centred), which covers 1/31.25 s
    let wav = dir.join("one.wav");
    let mut b = Vec::new();
    b.extend_from_slice(b"RIFF");
    b.extend_from_slice(&38u32.to_le_bytes());
    b.extend_from_slice(b"WAVEfmt ");
    b.extend_from_slice(&16u32.to_le_bytes());
    b.extend_from_slice(&[1, 0, 1, 0]);
    b.extend_from_slice(&44100u32.to_le_bytes());
    b.extend_from_slice(&88200u32.to_le_bytes());
    b.extend_from_slice(&[2, 0, 16, 0]);
    b.extend_from_slice(b"data");
    b.extend_from_slice(&2u32.to_le_bytes());
    b.extend_from_slice(&1000i16.to_le_bytes());
    std::fs::write(&wav, b).unwrap();
    let audio = reference("tiny-audio.safetensors");
    let out = dir.join("m.npy");
    let (ok, _, err) =
        mofusion(&["generate", audio.to_str().unwrap(), "--music", wav.to_str().unwrap(), "-o", out.to_str().unwrap()]);
    assert!(!ok && !out.exists());
    assert!(
        err.contains(
            "1 mel frames of music cover 0.03 s at the model's 31.25 frames a second; 1 frames of motion (0.03 s) need 2"
        ),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn mel_writes_the_frames_of_a_music_file() {
    let dir = temp_dir("mel");
    let out = dir.join("mel.npy");
    let music = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../tests/data/audio-files/tone-44k.flac");
    let (ok, stdout, err) = mofusion(&["mel", music.to_str().unwrap(), "-o", out.to_str().unwrap()]);
    assert!(ok, "{err}");
    // 0.5 s at 44.1 kHz → 8000 samples at 16 kHz → 1 + 8000/512 = 16 frames
    assert!(stdout.contains("16 frames × 80 bands from 0.50 s at 44100 Hz (1 channels)"), "{stdout}");
    let (shape, _) = mofusion::io::npy::decode(&std::fs::read(&out).unwrap()).unwrap();
    assert_eq!(shape, vec![16, 80]);
    let bad = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../tests/data/audio-files/nan-float.wav");
    let (ok, _, err) = mofusion(&["mel", bad.to_str().unwrap(), "-o", out.to_str().unwrap()]);
    assert!(!ok && err.contains("NaN or infinite sample at 100"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A standing figure (the Bandai rig's joints at fixed offsets) that walks 2 m along +x.
fn walking_figure(frames: usize) -> Vec<f32> {
    // joint heights (m) of the 21-joint rig, roughly; left joints at +z, right at −z
    let pose: [[f32; 3]; 21] = [
        [0.0, 0.9, 0.0],
        [0.0, 1.05, 0.0],
        [0.0, 1.2, 0.0],
        [0.0, 1.45, 0.0],
        [0.0, 1.6, 0.0],
        [0.0, 1.4, 0.1],
        [0.0, 1.4, 0.2],
        [0.0, 1.15, 0.25],
        [0.0, 0.9, 0.25],
        [0.0, 1.4, -0.1],
        [0.0, 1.4, -0.2],
        [0.0, 1.15, -0.25],
        [0.0, 0.9, -0.25],
        [0.0, 0.88, 0.1],
        [0.0, 0.48, 0.1],
        [0.0, 0.08, 0.1],
        [0.1, 0.0, 0.1],
        [0.0, 0.88, -0.1],
        [0.0, 0.48, -0.1],
        [0.0, 0.08, -0.1],
        [0.1, 0.0, -0.1],
    ];
    let mut out = Vec::new();
    for f in 0..frames {
        let dx = 2.0 * f as f32 / (frames - 1) as f32;
        for p in pose {
            out.extend_from_slice(&[p[0] + dx, p[1], p[2]]);
        }
    }
    out
}

/// The frames of a GIF as palette indices, with the palette.
fn decode_gif(path: &std::path::Path) -> (Vec<Vec<u8>>, Vec<u8>, usize) {
    let mut opts = gif::DecodeOptions::new();
    opts.set_color_output(gif::ColorOutput::Indexed);
    let mut d = opts.read_info(std::fs::File::open(path).unwrap()).unwrap();
    let palette = d.global_palette().unwrap().to_vec();
    let width = d.width() as usize;
    let mut frames = Vec::new();
    while let Some(f) = d.read_next_frame().unwrap() {
        frames.push(f.buffer.to_vec());
    }
    (frames, palette, width)
}

#[test]
fn render_draws_a_figure_that_moves_over_the_floor() {
    let dir = std::env::temp_dir().join(format!("mofusion-cli-render-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let motion = dir.join("walk.npy");
    mofusion::io::npy::write(&motion, &[30, 21, 3], &walking_figure(30)).unwrap();
    let gif_path = dir.join("walk.gif");
    let model = reference("tiny-none.safetensors");
    // `mofusion render MOTION --model tiny-none -o OUT EXTRA…`
    let render = |motion: &std::path::Path, out: &str, extra: &[&str]| {
        let mut args = vec!["render", motion.to_str().unwrap(), "--model", model.to_str().unwrap(), "-o", out];
        args.extend_from_slice(extra);
        mofusion(&args)
    };
    let (ok, out, err) = render(&motion, gif_path.to_str().unwrap(), &["--azimuth", "0", "--elevation", "10"]);
    assert!(ok, "{err}");
    assert!(out.contains("30 frames of 21 joints"), "{out}");
    let (frames, palette, w) = decode_gif(&gif_path);
    assert_eq!(frames.len(), 15, "30 frames at 30 fps are drawn at 15 fps");
    // palette 2..=4 are the bones (centre, left, right), 1 the floor grid
    let centroid = |img: &[u8]| {
        let (mut sx, mut n) = (0usize, 0usize);
        for (i, &p) in img.iter().enumerate() {
            if (2..=4).contains(&p) {
                sx += i % w;
                n += 1;
            }
        }
        assert!(n > 50, "a figure is drawn ({n} pixels)");
        sx as f64 / n as f64
    };
    let (first, last) = (centroid(&frames[0]), centroid(&frames[14]));
    // seen from the front (azimuth 0), +x is to the right: the figure walks 2 m rightwards
    assert!(last - first > 40.0, "the figure moved from x {first:.0} to {last:.0}");
    // the floor grid is drawn, below the figure's hips (in the lower half of the image)
    let h = frames[0].len() / w;
    let grid_rows: Vec<usize> = frames[0].iter().enumerate().filter(|(_, &p)| p == 1).map(|(i, _)| i / w).collect();
    assert!(grid_rows.len() > 100, "the floor grid is drawn");
    let mean_row = grid_rows.iter().sum::<usize>() as f64 / grid_rows.len() as f64;
    assert!(mean_row > h as f64 / 2.0, "the floor is in the lower half (mean row {mean_row:.0} of {h})");
    assert_eq!(&palette[..3], &[255, 255, 255]);
    // a strip is one still frame, `strip` frames wide
    let strip = dir.join("strip.gif");
    let (ok, _, err) = render(&motion, strip.to_str().unwrap(), &["--strip", "4", "--size", "64"]);
    assert!(ok, "{err}");
    let (frames, _, w) = decode_gif(&strip);
    assert_eq!((frames.len(), w), (1, 256));
    // bad input: wrong extension, a motion of another skeleton; nothing written
    let (ok, _, err) = render(&motion, "x.png", &[]);
    assert!(!ok && err.contains("must be a .gif"), "{err}");
    let wrong = dir.join("wrong.npy");
    mofusion::io::npy::write(&wrong, &[2, 5, 3], &[0.0; 30]).unwrap();
    let bad = dir.join("bad.gif");
    let (ok, _, err) = render(&wrong, bad.to_str().unwrap(), &[]);
    assert!(!ok && err.contains("expected [frames, 21, 3]"), "{err}");
    assert!(!bad.exists());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn generate_without_a_model_uses_the_shipped_one_and_without_a_prompt_the_null_condition() {
    let dir = std::env::temp_dir().join(format!("mofusion-cli-default-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let models = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../models");
    let run = |args: &[&str]| {
        let out =
            Command::new(env!("CARGO_BIN_EXE_mofusion")).args(args).env("MOFUSION_MODELS", &models).output().unwrap();
        (out.status.success(), String::from_utf8(out.stdout).unwrap(), String::from_utf8(out.stderr).unwrap())
    };
    let a = dir.join("a.npy");
    let bow =
        ["generate", "--prompt", "a person bows sadly", "--frames", "16", "--steps", "2", "-o", a.to_str().unwrap()];
    let (ok, out, err) = run(&bow);
    assert!(ok, "{err}");
    assert!(out.contains("16 frames") && out.contains("× real time"), "{out}");
    let (shape, values) = mofusion::io::npy::decode(&std::fs::read(&a).unwrap()).unwrap();
    assert_eq!(shape, vec![16, 21, 3]);
    assert!(values.iter().all(|v| v.is_finite()));
    // --json: the summary as one JSON object
    let (ok, out, err) = run(&[&bow[..], &["--json"]].concat());
    assert!(ok, "{err}");
    let summary: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    assert_eq!((summary["frames"].as_u64(), summary["joints"].as_u64()), (Some(16), Some(21)));
    assert!((summary["seconds_of_motion"].as_f64().unwrap() - 16.0 / 30.0).abs() < 1e-9);
    assert!(summary["real_time_factor"].as_f64().unwrap() > 0.0);
    // no prompt: the null condition, said on stderr
    let b = dir.join("b.npy");
    let (ok, _, err) = run(&["generate", "--frames", "16", "--steps", "2", "-o", b.to_str().unwrap()]);
    assert!(ok && err.contains("the null condition"), "{err}");
    // an unknown prompt names the bank
    let (ok, _, err) = run(&["generate", "--prompt", "a person flies", "--frames", "16", "-o", b.to_str().unwrap()]);
    assert!(!ok && err.contains("unknown prompt `a person flies`; the prompt bank holds: "), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn motions_are_written_as_npy_json_or_csv_and_bad_outputs_are_refused_first() {
    let dir = std::env::temp_dir().join(format!("mofusion-cli-formats-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let model = reference("tiny-none.safetensors");
    let m = model.to_str().unwrap();
    let gen = |out: &std::path::Path| {
        mofusion(&["generate", m, "--frames", "8", "--steps", "2", "--seed", "4", "-o", out.to_str().unwrap()])
    };
    let (npy, json, csv) = (dir.join("m.npy"), dir.join("m.json"), dir.join("m.csv"));
    for p in [&npy, &json, &csv] {
        let (ok, _, err) = gen(p);
        assert!(ok, "{}: {err}", p.display());
    }
    let (_, values) = mofusion::io::npy::decode(&std::fs::read(&npy).unwrap()).unwrap();
    let j: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!((j["frames"].as_u64(), j["joints"].as_u64(), j["fps"].as_f64()), (Some(8), Some(21), Some(30.0)));
    assert_eq!(j["names"][0], "Hips");
    // the same seed: every format holds the same numbers
    assert_eq!(j["positions"][3][5][1].as_f64().unwrap() as f32, values[(3 * 21 + 5) * 3 + 1]);
    let text = std::fs::read_to_string(&csv).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 1 + 8 * 21);
    assert_eq!(lines[0], "frame,joint,x,y,z");
    let row: Vec<&str> = lines[1 + 3 * 21 + 5].split(',').collect();
    assert_eq!((row[0], row[1]), ("3", "Shoulder_L"));
    assert_eq!(row[3].parse::<f32>().unwrap(), values[(3 * 21 + 5) * 3 + 1]);
    // --samples 3: one [3, 8, 21, 3] .npy whose first sample is seed 4's motion and whose
    // others differ; NAME-i.csv for csv; 0 samples refused
    let many = dir.join("many.npy");
    let (ok, out, err) = mofusion(&[
        "generate",
        m,
        "--frames",
        "8",
        "--steps",
        "2",
        "--seed",
        "4",
        "--samples",
        "3",
        "-o",
        many.to_str().unwrap(),
    ]);
    assert!(ok && out.contains("3 samples × 8 frames"), "{out}{err}");
    let (shape, all) = mofusion::io::npy::decode(&std::fs::read(&many).unwrap()).unwrap();
    assert_eq!(shape, vec![3, 8, 21, 3]);
    let n = 8 * 21 * 3;
    assert_eq!(&all[..n], &values[..]);
    assert_ne!(&all[n..2 * n], &all[..n]);
    // on 2 threads the samples run side by side (one per thread): the same bytes as on 1
    for threads in ["1", "2"] {
        let one = dir.join(format!("many-{threads}.npy"));
        let args = ["--frames", "8", "--steps", "2", "--seed", "4", "--samples", "3", "--threads", threads, "-o"];
        let (ok, out, err) = mofusion(&[&["generate", m][..], &args[..], &[one.to_str().unwrap()]].concat());
        assert!(ok, "{out}{err}");
        assert_eq!(std::fs::read(&one).unwrap(), std::fs::read(&many).unwrap(), "--threads {threads}");
    }
    let (ok, _, _) =
        mofusion(&["generate", m, "--frames", "8", "--steps", "2", "--samples", "2", "-o", csv.to_str().unwrap()]);
    assert!(ok && dir.join("m-0.csv").exists() && dir.join("m-1.csv").exists());
    let (ok, _, err) = mofusion(&["generate", m, "--frames", "8", "--samples", "0", "-o", many.to_str().unwrap()]);
    assert!(!ok && err.contains("0 is not in 1..=10000"), "{err}");
    // an unknown extension or a missing folder: refused before any work, nothing written
    for (bad, why) in [(dir.join("m.txt"), "must end in .npy, .json, .csv"), (dir.join("nope/m.npy"), "does not exist")]
    {
        let (ok, _, err) = gen(&bad);
        assert!(!ok && err.contains(why), "{err}");
        assert!(!bad.exists());
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `mofusion ARGS` with the shipped models: (exit code, stdout, stderr).
fn shipped(args: &[&str]) -> (i32, String, String) {
    let models = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../models");
    let out = Command::new(env!("CARGO_BIN_EXE_mofusion")).args(args).env("MOFUSION_MODELS", &models).output().unwrap();
    (out.status.code().unwrap_or(-1), String::from_utf8(out.stdout).unwrap(), String::from_utf8(out.stderr).unwrap())
}

#[test]
fn a_generated_bvh_renders_evaluates_and_reads_back_as_the_motion() {
    let dir = temp_dir("bvh");
    let model = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../models/bandai-text-int8.safetensors");
    let m = model.to_str().unwrap();
    let (bvh, npy, gif) = (dir.join("a.bvh"), dir.join("a.npy"), dir.join("a.gif"));
    for out in [&bvh, &npy] {
        // a BVH's feet are locked by default; the .npy asks for it
        let args = [
            "generate",
            m,
            "--seconds",
            "1",
            "--steps",
            "2",
            "--prompt",
            "a person walks happily",
            "--foot-lock",
            "-o",
        ];
        let (code, _, err) = shipped(&[&args[..], &[out.to_str().unwrap()]].concat());
        assert_eq!(code, 0, "{err}");
    }
    // the BVH read back through forward kinematics is the generated motion, within 1 mm
    let loaded = Model::load(&model).unwrap();
    let sk = &loaded.config.file.skeleton;
    let back = mofusion::io::motion::read(&bvh, sk, 30.0, mofusion::io::bvh::Units::Auto).unwrap();
    let (_, generated) = mofusion::io::npy::decode(&std::fs::read(&npy).unwrap()).unwrap();
    assert_eq!(back.len(), generated.len());
    let worst = back
        .chunks_exact(3)
        .zip(generated.chunks_exact(3))
        .map(|(a, b)| ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt())
        .fold(0.0, f32::max);
    assert!(worst < 1e-3, "round trip {worst} m");
    let text = std::fs::read_to_string(&bvh).unwrap();
    let root = sk.offsets[0];
    let head = format!("HIERARCHY\nROOT Hips\n{{\n  OFFSET {:.6} {:.6} {:.6}\n", root[0], root[1], root[2]);
    assert!(text.starts_with(&head), "the shipped rest pose: {}", &text[..60]);
    assert!(text.contains("MOTION\nFrames: 30\nFrame Time: 0.03333333\n"));
    let (code, out, err) = shipped(&["render", bvh.to_str().unwrap(), "-o", gif.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("30 frames of 21 joints"), "{out}");
    // eval of the .bvh and of the .npy of the same seed: the same numbers (the BVH holds the
    // positions to a micrometre)
    let (code, a, err) = shipped(&["eval", bvh.to_str().unwrap(), "--json"]);
    assert_eq!(code, 0, "{err}");
    let (_, b, _) = shipped(&["eval", npy.to_str().unwrap(), "--json"]);
    let (a, b): (serde_json::Value, serde_json::Value) =
        (serde_json::from_str(&a).unwrap(), serde_json::from_str(&b).unwrap());
    let (x, y) = (a["mean"]["bone_std_mm"].as_f64().unwrap(), b["mean"]["bone_std_mm"].as_f64().unwrap());
    assert!((x - y).abs() < 0.01, "bone std {x} mm from the BVH, {y} mm from the npy");
    // --bvh-rigid: rotations only, and a warning saying how far that moves the joints
    let rigid = dir.join("rigid.bvh");
    let args = ["generate", m, "--seconds", "1", "--steps", "2", "--bvh-rigid", "-o", rigid.to_str().unwrap()];
    let (code, _, err) = shipped(&args);
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("rest bone lengths kept; joints are up to"), "{err}");
    let spine = sk.offsets[1];
    let joint = format!(
        "JOINT Spine\n  {{\n    OFFSET {:.6} {:.6} {:.6}\n    CHANNELS 3 Zrotation",
        spine[0], spine[1], spine[2]
    );
    assert!(std::fs::read_to_string(&rigid).unwrap().contains(&joint));
    // --known takes the BVH: forecasting from its first 10 frames keeps them
    let cont = dir.join("cont.npy");
    let args =
        ["generate", m, "--frames", "30", "--steps", "2", "--known", bvh.to_str().unwrap(), "--forecast", "10", "-o"];
    let (code, _, err) = shipped(&[&args[..], &[cont.to_str().unwrap()]].concat());
    assert_eq!(code, 0, "{err}");
    let (_, seed) = mofusion::io::npy::decode(&std::fs::read(&npy).unwrap()).unwrap();
    let (_, got) = mofusion::io::npy::decode(&std::fs::read(&cont).unwrap()).unwrap();
    let worst = seed[..10 * 63].iter().zip(&got[..10 * 63]).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
    assert!(worst < 0.02, "held frames moved by {worst} m");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_input_exits_2_and_a_failed_run_1_and_neither_leaves_a_file() {
    let dir = temp_dir("codes");
    let out = dir.join("m.npy");
    let o = out.to_str().unwrap();
    let wrong = dir.join("wrong.bvh");
    std::fs::write(&wrong, "HIERARCHY\nROOT Pelvis\n{\n OFFSET 0 0 0\n CHANNELS 3 Xposition Yposition Zposition\n End Site\n {\n OFFSET 0 1 0\n }\n}\nMOTION\nFrames: 1\nFrame Time: 0.033\n0 0 0\n").unwrap();
    let order = dir.join("order.bvh");
    std::fs::write(&order, std::fs::read_to_string(&wrong).unwrap().replace("Zposition", "Zspin")).unwrap();
    let (w, r) = (wrong.to_str().unwrap(), order.to_str().unwrap());
    let missing = dir.join("nope.npy");
    let gif = dir.join("x.gif");
    for (args, want) in [
        (vec!["generate", "--frames", "8", "--bogus", "-o", o], "unexpected argument '--bogus'"),
        (vec!["generate", "missing.safetensors", "--frames", "8", "-o", o], "missing.safetensors: "),
        (vec!["generate", "--seconds", "0", "-o", o], "--seconds 0: must be a positive number"),
        (
            vec!["generate", "--seconds", "700", "--steps", "1", "-o", o],
            "21000 frames requested, the generator allows at most 18000",
        ),
        (vec!["generate", "--frames", "8", "--samples", "0", "-o", o], "0 is not in 1..=10000"),
        (vec!["generate", "--frames", "8", "-o", "/nonexistent-dir/m.npy"], "does not exist"),
        (vec!["generate", "--frames", "8", "-o", "m.mp3"], "must end in .npy, .json, .csv, .bvh"),
        (vec!["generate", "--frames", "8", "--known", w, "--forecast", "1", "-o", o], "missing Hips, Spine, Chest"),
        (vec!["render", w, "-o", gif.to_str().unwrap()], "do not match the model's skeleton: missing Hips"),
        (vec!["eval", r], "joint Pelvis: channel order not readable: unknown channel \"Zspin\""),
        (vec!["eval", missing.to_str().unwrap()], "nope.npy"),
    ] {
        let (code, _, err) = shipped(&args);
        assert_eq!(code, 2, "{args:?}: {err}");
        assert!(err.contains(want), "{args:?}: {err}");
        assert_eq!(err.lines().filter(|l| l.starts_with("error")).count(), 1, "one error line: {err}");
    }
    assert!(!out.exists() && !gif.exists());
    // good input, but the output cannot be written (a folder where files cannot be made): 1
    let (code, _, err) = shipped(&["generate", "--frames", "8", "--steps", "1", "-o", "/proc/m.npy"]);
    assert_eq!(code, 1, "{err}");
    // the shipped model's contacts are written first, beside the motion: either names its file
    assert!(err.contains("cannot write /proc/m.npy") || err.contains("cannot write /proc/m.contacts.npy"), "{err}");
    assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 2, "only the two BVH inputs are there");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A 16 kHz mono 16-bit WAV of clicks every `period` s for `seconds` s.
fn click_wav(path: &std::path::Path, period: f64, seconds: f64) {
    let n = (seconds * 16000.0) as usize;
    let mut pcm = vec![0i16; n];
    let mut t = 0.0;
    while t < seconds {
        let i = (t * 16000.0) as usize;
        for k in 0..400.min(n - i) {
            pcm[i + k] = ((k as f64 * 0.9).sin() * 20000.0 * (-(k as f64) / 80.0).exp()) as i16;
        }
        t += period;
    }
    let data: Vec<u8> = pcm.iter().flat_map(|s| s.to_le_bytes()).collect();
    let mut b = Vec::new();
    b.extend_from_slice(b"RIFF");
    b.extend_from_slice(&(36 + data.len() as u32).to_le_bytes());
    b.extend_from_slice(b"WAVEfmt ");
    b.extend_from_slice(&16u32.to_le_bytes());
    b.extend_from_slice(&[1, 0, 1, 0]);
    b.extend_from_slice(&16000u32.to_le_bytes());
    b.extend_from_slice(&32000u32.to_le_bytes());
    b.extend_from_slice(&[2, 0, 16, 0]);
    b.extend_from_slice(b"data");
    b.extend_from_slice(&(data.len() as u32).to_le_bytes());
    b.extend_from_slice(&data);
    std::fs::write(path, b).unwrap();
}

#[test]
fn eval_scores_motion_against_music_and_a_reference_set() {
    let dir = temp_dir("eval-sets");
    let set = dir.join("set");
    std::fs::create_dir_all(&set).unwrap();
    for seed in ["1", "2", "3"] {
        let out = set.join(format!("m{seed}.npy"));
        let args = ["generate", "--frames", "60", "--steps", "2", "--seed", seed, "-q", "-o", out.to_str().unwrap()];
        assert_eq!(shipped(&args).0, 0);
    }
    let s = set.to_str().unwrap();
    // a set against itself: FID 0, and its Diversity is the reference's
    let (code, out, err) = shipped(&["eval", s, "--reference", s, "--json"]);
    assert_eq!(code, 0, "{err}");
    let j: serde_json::Value = serde_json::from_str(&out).unwrap();
    let set_metrics = &j["set"];
    assert_eq!((set_metrics["motions"].as_u64(), set_metrics["reference_motions"].as_u64()), (Some(3), Some(3)));
    for k in ["fid_k", "fid_g"] {
        // round-off of 3 samples in 63 or 32 dimensions (the features' traces are ~60)
        assert!(set_metrics[k].as_f64().unwrap().abs() < 1e-3, "{k}: {}", set_metrics[k]);
    }
    assert_eq!(set_metrics["diversity_k"], set_metrics["reference_diversity_k"]);
    assert!(set_metrics["diversity_k"].as_f64().unwrap() > 0.1);
    // 120 BPM clicks: the tracker finds that tempo; both BAS variants are in (0, 1]
    let wav = dir.join("clicks.wav");
    click_wav(&wav, 0.5, 6.0);
    let (code, out, err) = shipped(&["eval", &format!("{s}/m1.npy"), "--music", wav.to_str().unwrap(), "--json"]);
    assert_eq!(code, 0, "{err}");
    let j: serde_json::Value = serde_json::from_str(&out).unwrap();
    let bpm = j["music"]["bpm"].as_f64().unwrap();
    assert!((bpm - 120.0).abs() < 3.0, "{bpm} BPM");
    let beats = j["music"]["beats_s"].as_array().unwrap();
    assert!((10..=12).contains(&beats.len()), "{} beats in 6 s at 120 BPM", beats.len());
    for k in ["bas_aistpp", "bas_bailando"] {
        let v = j["motions"][0][k].as_f64().unwrap();
        assert!(v > 0.0 && v <= 1.0, "{k} {v}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The HTML viewer in real headless Chromium (opt-in: `MOFUSION_CHROMIUM`, the browser, which
/// `.ci/run` installs and sets): it loads with no error, plays, and a screenshot after playing
/// differs from the first frame's.
#[test]
fn the_html_viewer_plays_in_headless_chromium() {
    let Ok(browser) = std::env::var("MOFUSION_CHROMIUM") else {
        println!("MOFUSION_CHROMIUM not set: the browser test is skipped");
        return;
    };
    let dir = temp_dir("html");
    let (npy, html) = (dir.join("w.npy"), dir.join("w.html"));
    let args = ["generate", "--prompt", "a person walks happily", "--frames", "90", "--steps", "2", "-q", "-o"];
    assert_eq!(shipped(&[&args[..], &[npy.to_str().unwrap()]].concat()).0, 0);
    let (code, _, err) = shipped(&["render", npy.to_str().unwrap(), "-o", html.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    let page = std::fs::read_to_string(&html).unwrap();
    assert!(!page.contains("http://") && !page.contains("https://"), "the page fetches nothing");
    let url = format!("file://{}", html.display());
    let chrome = |extra: &[&str], hash: &str| {
        let out = Command::new(&browser)
            .args(["--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars", "--window-size=400,360"])
            .args(["--enable-logging=stderr", "--v=0"])
            .args(extra)
            .arg(format!("{url}{hash}"))
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        (String::from_utf8_lossy(&out.stdout).to_string(), String::from_utf8_lossy(&out.stderr).to_string())
    };
    // after 1.5 s of (virtual) time: playing, at frame ≈ 45, with no uncaught error or console message
    let (dom, log) = chrome(&["--virtual-time-budget=1500", "--dump-dom"], "");
    let body = dom.lines().find(|l| l.contains("<body")).unwrap();
    let frame: usize = body.split("data-frame=\"").nth(1).unwrap().split('"').next().unwrap().parse().unwrap();
    assert!((30..=60).contains(&frame), "{body}");
    assert!(body.contains("data-errors=\"0\""), "{body}");
    assert!(!log.contains("CONSOLE"), "console output: {log}");
    // screenshots: paused at the first frame, and after playing
    let (first, played) = (dir.join("first.png"), dir.join("played.png"));
    chrome(&["--virtual-time-budget=500", &format!("--screenshot={}", first.display())], "#paused&t=0");
    chrome(&["--virtual-time-budget=1500", &format!("--screenshot={}", played.display())], "");
    let (a, b) = (std::fs::read(&first).unwrap(), std::fs::read(&played).unwrap());
    assert!(a.starts_with(b"\x89PNG") && b.starts_with(b"\x89PNG"));
    assert_ne!(a, b, "the picture after playing is the first frame's");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn mp4_needs_ffmpeg_and_says_so() {
    let dir = temp_dir("mp4");
    let (npy, mp4) = (dir.join("w.npy"), dir.join("w.mp4"));
    let args = ["generate", "--frames", "16", "--steps", "1", "-q", "-o", npy.to_str().unwrap()];
    assert_eq!(shipped(&args).0, 0);
    let models = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../models");
    let out = Command::new(env!("CARGO_BIN_EXE_mofusion"))
        .args(["render", npy.to_str().unwrap(), "-o", mp4.to_str().unwrap()])
        .env("MOFUSION_MODELS", &models)
        .env("PATH", &dir)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("an .mp4 needs ffmpeg on the PATH, and there is none"));
    assert!(!mp4.exists());
    if mofusion::render::video::ffmpeg().is_some() {
        let (code, _, err) = shipped(&["render", npy.to_str().unwrap(), "-o", mp4.to_str().unwrap()]);
        assert_eq!(code, 0, "{err}");
        assert_eq!(&std::fs::read(&mp4).unwrap()[4..8], b"ftyp", "an MP4 file");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bench_reports_steps_generations_and_the_machine() {
    let model = reference("tiny-text.safetensors");
    let (ok, out, err) = mofusion(&[
        "bench",
        model.to_str().unwrap(),
        "--frames",
        "40",
        "--steps",
        "3",
        "--repeat",
        "1",
        "--threads",
        "2",
        "--json",
    ]);
    assert!(ok, "{err}");
    let j: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(
        (j["threads"].as_u64(), j["frames"].as_u64(), j["step_ms"]["calls"].as_u64()),
        (Some(2), Some(40), Some(3))
    );
    let p50 = j["step_ms"]["p50"].as_f64().unwrap();
    assert!(p50 > 0.0 && p50 <= j["step_ms"]["p95"].as_f64().unwrap());
    // S = 10, 20, 50, each without and with guidance (a text model)
    let runs = j["generations"].as_array().unwrap();
    assert_eq!(runs.len(), 6);
    for r in runs {
        let rtf = r["real_time_factor"].as_f64().unwrap();
        let fps = r["frames_per_second"].as_f64().unwrap();
        assert!((rtf * 30.0 - fps).abs() < 1e-6 * fps, "{r}");
    }
    assert_eq!(j["weight_types"], serde_json::json!(["F32"]));
    assert!(j["workspace_bytes"].as_u64().unwrap() > 0);
    assert!(j["cpu_features"].is_array());
    // the step over more frames than a window, as a peer runs it (the generation still in
    // windows); rounded up to the frame multiple
    let (ok, out, err) = mofusion(&[
        "bench",
        model.to_str().unwrap(),
        "--frames",
        "40",
        "--step-frames",
        "301",
        "--steps",
        "2",
        "--repeat",
        "1",
        "--json",
    ]);
    assert!(ok, "{err}");
    let long: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!((j["window_frames"].as_u64(), long["window_frames"].as_u64()), (Some(40), Some(304)));
    assert!(long["step_gflop"].as_f64().unwrap() > 7.0 * j["step_gflop"].as_f64().unwrap());
    // a step whose workspace is over the memory budget is refused before it is allocated
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_mofusion"))
        .args(["bench", model.to_str().unwrap(), "--step-frames", "18000", "--steps", "1", "--repeat", "1"])
        .env("MOFUSION_MEMORY_BUDGET_MB", "1")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("-frame step plans") && err.contains("budget"), "{err}");
}

#[test]
fn a_bvh_for_a_model_without_rest_offsets_takes_the_motions_bones_and_says_so() {
    let dir = temp_dir("bvh-no-offsets");
    let out = dir.join("m.bvh");
    let model = reference("tiny-none.safetensors");
    let (ok, _, err) =
        mofusion(&["generate", model.to_str().unwrap(), "--frames", "8", "--steps", "2", "-o", out.to_str().unwrap()]);
    assert!(ok, "{err}");
    assert!(
        err.contains("the model's skeleton has no rest offsets; the BVH's are the motion's mean bone lengths"),
        "{err}"
    );
    let b = mofusion::io::bvh::parse(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert_eq!((b.names.len(), b.frames), (21, 8));
    std::fs::remove_dir_all(&dir).unwrap();
}

/// On a terminal `generate` draws a progress bar on stderr (windows, steps) and clears it;
/// piped, as in every other test here, it draws none. The terminal is util-linux's `script`.
#[test]
fn the_progress_bar_shows_on_a_terminal_only() {
    let dir = temp_dir("progress");
    let out = dir.join("m.npy");
    let model = reference("tiny-none.safetensors");
    let cmd = format!(
        "{} generate {} --frames 200 --steps 20 -o {}",
        env!("CARGO_BIN_EXE_mofusion"),
        model.display(),
        out.display()
    );
    let Ok(run) = Command::new("script").args(["-qec", &cmd, "/dev/null"]).output() else {
        println!("no `script` here: the terminal half is skipped");
        return;
    };
    let tty = String::from_utf8_lossy(&run.stdout);
    assert!(run.status.success(), "{tty}");
    assert!(tty.contains("] window 1/") && tty.contains(" step "), "no bar on the terminal: {tty:?}");
    assert!(tty.contains("\r\x1b[K"), "the bar is cleared at the end");
    let (ok, _, err) = mofusion(&[
        "generate",
        model.to_str().unwrap(),
        "--frames",
        "200",
        "--steps",
        "20",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(ok && !err.contains("window 1/"), "a bar on a pipe: {err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_music_model_dances_to_a_click_track() {
    let dir = temp_dir("music-model");
    let wav = dir.join("clicks.wav");
    click_wav(&wav, 0.5, 3.0);
    let out = dir.join("dance.npy");
    let model = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../models/bandai-audio-int8.safetensors");
    let (code, summary, err) = shipped(&[
        "generate",
        model.to_str().unwrap(),
        "--music",
        wav.to_str().unwrap(),
        "--steps",
        "2",
        "-q",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    // as long as the music: 3 s at 30 fps
    assert!(summary.contains("90 frames (3.00 s at 30 fps)"), "{summary}");
    let (code, out_json, err) = shipped(&[
        "eval",
        "--model",
        model.to_str().unwrap(),
        out.to_str().unwrap(),
        "--music",
        wav.to_str().unwrap(),
        "--json",
    ]);
    assert_eq!(code, 0, "{err}");
    let j: serde_json::Value = serde_json::from_str(&out_json).unwrap();
    let m = &j["motions"][0];
    assert!(m["bone_std_mm"].as_f64().unwrap() < 50.0, "{m}");
    assert!(m["bas_aistpp"].as_f64().unwrap() >= 0.0);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Killed at any moment, `generate -o` leaves the old file or the complete new one at the
/// output path, never a part of either (the write goes to a temporary file renamed over it).
#[test]
fn a_generate_killed_mid_write_leaves_the_old_file_or_the_new_one() {
    let dir = temp_dir("killed");
    let out = dir.join("motion.npy");
    let old = mofusion::io::npy::encode(&[1, 1, 3], &[1.0, 2.0, 3.0]);
    let (mut old_seen, mut new_seen) = (0, 0);
    // how long a whole run takes, then kills spread over it and past its end (up to 12 runs'
    // time: on a loaded machine a run took over 3× the first one's time, so no kill landed
    // after the write)
    let t0 = std::time::Instant::now();
    let (ok, _, err) =
        mofusion(&["generate", "--seconds", "60", "--steps", "2", "--quiet", "-o", out.to_str().unwrap()]);
    assert!(ok, "{err}");
    let whole = t0.elapsed().as_millis() as u64;
    let delays: Vec<u64> = (1..=12).map(|i| whole * i / 10).chain([2, 3, 6, 12].map(|f| f * whole)).collect();
    for &delay_ms in &delays {
        std::fs::write(&out, &old).unwrap();
        let mut child = Command::new(env!("CARGO_BIN_EXE_mofusion"))
            .args(["generate", "--seconds", "60", "--steps", "2", "--quiet", "-o"])
            .arg(&out)
            .spawn()
            .unwrap();
        std::thread::sleep(std::time::Duration::from_millis(delay_ms));
        let _ = child.kill();
        let _ = child.wait();
        let now = std::fs::read(&out).unwrap();
        if now == old {
            old_seen += 1;
        } else {
            let (shape, values) = mofusion::io::npy::decode(&now).expect("a complete .npy");
            assert_eq!(shape, vec![1800, 21, 3], "killed after {delay_ms} ms");
            assert!(values.iter().all(|v| v.is_finite()));
            new_seen += 1;
        }
    }
    println!(
        "a run takes {whole} ms; killed {} times: the old file {old_seen} times, the complete new one {new_seen}",
        delays.len()
    );
    assert!(old_seen > 0 && new_seen > 0, "the kills missed one side of the write: old {old_seen}, new {new_seen}");
    // a killed write may leave its temporary file; the next write to the same output clears
    // every one whose process is gone
    let stale = dir.join(".motion.npy.tmp-4000000000");
    std::fs::write(&stale, b"partial").unwrap();
    let (ok, _, err) =
        mofusion(&["generate", "--seconds", "1", "--steps", "2", "--quiet", "-o", out.to_str().unwrap()]);
    assert!(ok, "{err}");
    let left: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains(".tmp-"))
        .collect();
    assert!(left.is_empty(), "temporary files left: {left:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A model with contact channels writes them beside the motion: NAME.contacts.npy.
#[test]
fn the_cli_writes_the_contacts_beside_the_motion() {
    let models = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/data/representation");
    let dir = std::env::temp_dir().join(format!("mofusion-contacts-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("walk.npy");
    let status = std::process::Command::new(env!("CARGO_BIN_EXE_mofusion"))
        .arg("generate")
        .arg(models.join("tiny-velocity.safetensors"))
        .args(["--frames", "40", "--steps", "4", "--quiet", "-o"])
        .arg(&out)
        .status()
        .unwrap();
    assert!(status.success());
    let bytes = std::fs::read(dir.join("walk.contacts.npy")).unwrap();
    let (shape, values) = mofusion::io::npy::decode(&bytes).unwrap();
    assert_eq!(shape, [40, 4]);
    assert!(values.iter().all(|v| v.is_finite()));
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Indices outside the motion are refused by name, not dropped (they were, silently).
#[test]
fn keyframes_joints_and_forecasts_outside_the_motion_are_refused() {
    let dir = temp_dir("indices");
    let none = reference("tiny-none.safetensors");
    let known = dir.join("known.npy");
    let (ok, _, err) = mofusion(&[
        "generate",
        none.to_str().unwrap(),
        "--frames",
        "60",
        "--steps",
        "2",
        "-o",
        known.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    let out = dir.join("m.npy");
    for (args, want) in [
        (["--keyframes", "0,59,60,99999999999"], "--keyframes 60: the motion has frames 0..60 (60 frames)"),
        (["--joints", "0,21,999"], "--joints 21: the model has joints 0..21 (21 joints)"),
        (["--forecast", "61"], "--forecast 61: more seed frames than the motion's 60"),
    ] {
        let mut full = vec!["generate", none.to_str().unwrap(), "--frames", "60", "--known", known.to_str().unwrap()];
        full.extend(args);
        full.extend(["-o", out.to_str().unwrap()]);
        let (ok, _, err) = mofusion(&full);
        assert!(!ok && err.contains(want), "{args:?}: {err}");
        assert!(!out.exists());
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
