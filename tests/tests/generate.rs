//! The generation API end to end on the committed `tiny` models: determinism, editing masks,
//! any length, long sequences in windows without a seam, and refused requests.

use mofusion_core::{Error, Method, Spacing};
use mofusion_runtime::{
    Condition, GenerateError, Generator, GeneratorOptions, KnownMotion, Model, Motion, Request, Threaded,
};
use mofusion_tests::reference_dir;
use std::path::Path;

fn model(kind: &str) -> Model {
    Model::load(reference_dir().join(format!("tiny-{kind}.safetensors"))).unwrap()
}

const DDIM10: Method = Method::Ddim { steps: 10, eta: 0.5, spacing: Spacing::Trailing };

fn mel(tokens: usize) -> Vec<f32> {
    (0..tokens * 80).map(|i| -4.0 + ((i * 7919) % 101) as f32 / 25.0).collect()
}

#[test]
fn same_seed_same_bits_other_seed_other_motion() {
    let m = model("audio");
    let mut g = Generator::new(&m, Threaded::global(), GeneratorOptions::default()).unwrap();
    let music = mel(70);
    let mut req = Request::new(64);
    req.method = DDIM10;
    req.guidance = 2.5;
    req.condition = Condition::Audio { mel: &music, tokens: 70 };
    req.seed = 7;
    let a = g.generate(&req).unwrap();
    let b = g.generate(&req).unwrap();
    assert_eq!(a.positions.len(), 64 * 21 * 3);
    assert!(a.positions.iter().zip(&b.positions).all(|(x, y)| x.to_bits() == y.to_bits()));
    req.seed = 8;
    let c = g.generate(&req).unwrap();
    let differing = a.positions.iter().zip(&c.positions).filter(|(x, y)| x != y).count();
    assert!(differing > a.positions.len() * 9 / 10, "only {differing} values differ between seeds 7 and 8");
    // a fresh generator gives the same bits too: nothing leaks between calls
    let mut g2 = Generator::new(&m, Threaded::global(), GeneratorOptions::default()).unwrap();
    req.seed = 7;
    assert_eq!(g2.generate(&req).unwrap(), a);
}

/// Largest distance between output and given positions over the known joints.
fn known_error(out: &Motion, positions: &[f32], mask: &[bool]) -> f32 {
    let mut worst = 0.0f32;
    for (i, &k) in mask.iter().enumerate() {
        if k {
            for a in 0..3 {
                worst = worst.max((out.positions[3 * i + a] - positions[3 * i + a]).abs());
            }
        }
    }
    worst
}

fn some_motion(frames: usize, joints: usize) -> Vec<f32> {
    (0..frames * joints * 3)
        .map(|i| {
            let (f, j, a) = (i / (joints * 3), (i / 3) % joints, i % 3);
            0.1 * j as f32 + 0.3 * a as f32 + 0.02 * f as f32 + 0.05 * ((f + j) as f32 * 0.3).sin()
        })
        .collect()
}

#[test]
fn known_frames_and_joints_are_kept_within_1e5_metres() {
    let m = model("none");
    let mut g = Generator::new(&m, Threaded::global(), GeneratorOptions::default()).unwrap();
    let (frames, joints) = (48, 21);
    let given = some_motion(frames, joints);
    let lower_body = [0, 13, 14, 15, 16, 17, 18, 19, 20];
    for (name, mask) in [
        ("forecast", KnownMotion::forecast_mask(frames, joints, 12)),
        ("inbetween", KnownMotion::inbetween_mask(frames, joints, &[0, 20, 47])),
        ("lower body", KnownMotion::joint_mask(frames, joints, &lower_body)),
    ] {
        let mut req = Request::new(frames);
        req.method = DDIM10;
        req.known = Some(KnownMotion { positions: &given, mask: &mask });
        let out = g.generate(&req).unwrap();
        let err = known_error(&out, &given, &mask);
        println!("{name:10}: max error on known joints {err:.2e} m");
        assert!(err <= 1e-5, "{name}: known joints moved by {err} m");
        // and the rest was generated, not copied
        let free = mask.iter().position(|&k| !k).unwrap();
        assert_ne!(out.positions[3 * free], given[3 * free]);
    }
}

#[test]
fn any_length_is_padded_and_cropped() {
    let m = model("text");
    let mut g = Generator::new(&m, Threaded::global(), GeneratorOptions::default()).unwrap();
    let feats: Vec<f32> = (0..9 * 384).map(|i| ((i % 13) as f32 - 6.0) / 6.0).collect();
    let run = |g: &mut Generator, frames: usize| {
        let mut req = Request::new(frames);
        req.method = DDIM10;
        req.seed = 11;
        req.condition = Condition::Text { features: &feats, tokens: 9, mask: None };
        g.generate(&req).unwrap()
    };
    // a request is run padded to the U-Net's multiple (8) and cropped: its frames are the
    // first frames of the padded request, bit for bit
    for (frames, padded) in [(1, 8), (7, 8), (50, 56)] {
        let out = run(&mut g, frames);
        assert_eq!((out.frames, out.positions.len()), (frames, frames * 63));
        let full = run(&mut g, padded);
        assert_eq!(out.positions[..], full.positions[..frames * 63], "{frames} frames vs {padded}");
    }
    // longer than the window: overlapping windows, every frame present
    let out = run(&mut g, 121);
    assert_eq!((out.frames, out.positions.len()), (121, 121 * 63));
    assert!(out.positions.iter().all(|v| v.is_finite()));
}

/// |v_f − v_{f−1}| of the root-relative pose (all joints) at frame f, v_f = p_f − p_{f−1}.
fn velocity_change(m: &Motion, f: usize) -> f32 {
    let mut s = 0.0f32;
    for j in 0..m.joints {
        for a in 0..3 {
            let p = |fr: usize| m.at(fr, j)[a];
            let acc = (p(f) - p(f - 1)) - (p(f - 1) - p(f - 2));
            s += acc * acc;
        }
    }
    s.sqrt()
}

/// Long requests on the shipped (trained) model, whose motion is smooth: a seam between
/// windows would show as a jump in velocity that the motion's own frames never make. (On a
/// random-weight model every frame jumps, so the check could not fail there.)
#[test]
fn windows_of_the_trained_model_join_without_a_seam() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/bandai-text-int8.safetensors");
    let m = Model::load(&path).unwrap();
    let mut g = Generator::new(&m, Threaded::global(), GeneratorOptions::default()).unwrap();
    let (w, o) = (g.window_frames(), g.overlap_frames());
    assert_eq!((w, o), (120, 30));
    let frames = 3 * w;
    let (features, tokens) = m.prompt("a person walks normally").unwrap();
    let mut req = Request::new(frames);
    req.method = Method::Ddim { steps: 20, eta: 0.0, spacing: Spacing::Trailing };
    req.condition = Condition::Text { features, tokens, mask: None };
    req.seed = 3;
    let out = g.generate(&req).unwrap();
    assert_eq!(out.frames, frames);
    let mut all: Vec<f32> = (2..frames).map(|f| velocity_change(&out, f)).collect();
    all.sort_by(f32::total_cmp);
    let p95 = all[all.len() * 95 / 100];
    // each later window's overlap: its first half held by the mask, its second faded into the
    // new frames; the seams are where the mask lets go and where the fade ends
    let overlaps: Vec<(usize, usize)> = mofusion_runtime::generate::windows(frames, w, o, 4)
        .iter()
        .skip(1)
        .map(|x| (x.start, x.start + x.held))
        .collect();
    // the last window is as long as the others: it starts at 240 and holds the 60 frames it
    // shares with the one before
    assert_eq!(overlaps, vec![(90, 120), (180, 210), (240, 300)]);
    // the worst seam, where the first window's fade ends (frame 120), is at the motion's p95:
    // 0.0623 against 0.0611, within the 5 % held here
    for (a, b) in overlaps {
        let release = a + (b - a).div_ceil(2);
        for f in [release, release + 1, b, b + 1] {
            let jump = velocity_change(&out, f);
            println!("seam frame {f}: velocity change {jump:.4} (motion's own p95 {p95:.4})");
            assert!(jump <= 1.05 * p95, "frame {f}: velocity change {jump} above 1.05 x the motion's p95 {p95}");
        }
    }
}

fn refused(g: &mut Generator, req: &Request) -> GenerateError {
    g.generate(req).expect_err("the request must be refused")
}

#[test]
fn bad_requests_are_refused() {
    let m = model("audio");
    let mut g =
        Generator::new(&m, Threaded::global(), GeneratorOptions { max_frames: Some(600), ..Default::default() })
            .unwrap();
    let music = mel(700);
    let base = || {
        let mut r = Request::new(64);
        r.method = DDIM10;
        r
    };
    let with_music = |r: &mut Request<'_>, mel: &'static [f32], tokens| r.condition = Condition::Audio { mel, tokens };
    let music: &'static [f32] = Box::leak(music.into_boxed_slice());

    let mut r = base();
    with_music(&mut r, music, 700);
    r.frames = 0;
    assert_eq!(refused(&mut g, &r).to_string(), "request `frames`: a motion needs at least one frame");
    r.frames = 601;
    assert_eq!(
        refused(&mut g, &r).to_string(),
        "request `frames`: 601 frames requested, the generator allows at most 600"
    );

    let mut r = base();
    with_music(&mut r, music, 700);
    r.method = Method::Ddim { steps: 0, eta: 0.0, spacing: Spacing::Linspace };
    assert!(matches!(refused(&mut g, &r), GenerateError::Core(Error::Request { field: "steps", .. })));
    r.method = Method::Ddim { steps: 1001, eta: 0.0, spacing: Spacing::Linspace };
    assert!(matches!(refused(&mut g, &r), GenerateError::Core(Error::Request { field: "steps", .. })));
    r.method = Method::Ddim { steps: 10, eta: -0.1, spacing: Spacing::Linspace };
    assert!(matches!(refused(&mut g, &r), GenerateError::Core(Error::Request { field: "eta", .. })));
    r.method = DDIM10;
    r.guidance = f32::NAN;
    assert!(matches!(refused(&mut g, &r), GenerateError::Core(Error::Request { field: "guidance", .. })));

    // NaN in the conditioning
    let mut bad_music = mel(70);
    bad_music[123] = f32::NAN;
    let bad_music: &'static [f32] = Box::leak(bad_music.into_boxed_slice());
    let mut r = base();
    with_music(&mut r, bad_music, 70);
    assert_eq!(refused(&mut g, &r), GenerateError::Core(Error::NonFinite { what: "context features", index: 123 }));

    // music shorter than the motion, or no music at all for an audio model
    let mut r = base();
    with_music(&mut r, &music[..40 * 80], 40);
    let e = refused(&mut g, &r).to_string();
    assert!(
        e.starts_with("request `condition`: ")
            && e.contains("40 mel frames of music cover 1.28 s at the model's 31.25 frames a second; 64 frames of motion (2.13 s) need 67"),
        "{e}"
    );
    let r = base();
    assert_eq!(refused(&mut g, &r).to_string(), "request `condition`: this model takes a condition of kind `audio`");

    // known frames: NaN where known, a mask of another shape
    let given = some_motion(64, 21);
    let mut nan_given = given.clone();
    nan_given[3 * 21 * 2 + 5] = f32::NAN; // frame 2, joint 1
    let mask = KnownMotion::forecast_mask(64, 21, 4);
    let mut r = base();
    with_music(&mut r, music, 700);
    r.known = Some(KnownMotion { positions: &nan_given, mask: &mask });
    assert_eq!(
        refused(&mut g, &r).to_string(),
        "request `known.positions`: NaN or infinity at frame 2, joint 1, which the mask marks known"
    );
    let short_mask = KnownMotion::forecast_mask(63, 21, 4);
    r.known = Some(KnownMotion { positions: &given, mask: &short_mask });
    assert_eq!(
        refused(&mut g, &r).to_string(),
        "request `known.mask`: 1323 values; the motion [64 frames, 21 joints] needs 1344"
    );
    // NaN where nothing is known is fine
    let late_mask = KnownMotion::inbetween_mask(64, 21, &[60]);
    r.known = Some(KnownMotion { positions: &nan_given, mask: &late_mask });
    assert!(g.generate(&r).is_ok());

    // guidance on a model without conditioning
    let none = model("none");
    let mut gn = Generator::new(&none, Threaded::global(), GeneratorOptions::default()).unwrap();
    let mut r = base();
    r.guidance = 2.0;
    assert!(matches!(refused(&mut gn, &r), GenerateError::Request { field: "guidance", .. }));
}

#[test]
fn a_stream_hands_out_the_generated_motion_chunk_by_chunk_bit_for_bit() {
    let m = model("audio");
    let options = GeneratorOptions { window_frames: Some(32), overlap_frames: Some(8), ..Default::default() };
    let mut g = Generator::new(&m, Threaded::global(), options).unwrap();
    let music = mel(200);
    let mut req = Request::new(100);
    req.method = DDIM10;
    req.guidance = 2.5;
    req.condition = Condition::Audio { mel: &music, tokens: 200 };
    req.seed = 3;
    let whole = g.generate(&req).unwrap();
    let c = 21 * 3;
    let mut chunk = vec![0.0f32; g.max_chunk_frames() * c];
    let mut joined = Vec::new();
    let mut ranges = Vec::new();
    let mut stream = g.stream(req).unwrap();
    while let Some(r) = stream.next_chunk(&mut chunk).unwrap() {
        joined.extend_from_slice(&chunk[..r.len() * c]);
        ranges.push(r);
    }
    // windows of 32 frames overlapping by 8: each new window adds 24 frames, the held half of
    // its overlap (4 frames) already final; the last starts at 68, holding the 12 it shares
    assert_eq!(ranges, vec![0..28, 28..52, 52..74, 74..100]);
    assert_eq!(joined.len(), whole.positions.len());
    assert!(joined.iter().zip(&whole.positions).all(|(a, b)| a.to_bits() == b.to_bits()));
    // a chunk buffer too small for the next chunk is refused, naming the size
    let mut stream = g.stream(req).unwrap();
    let mut small = vec![0.0f32; 10 * c];
    let e = stream.next_chunk(&mut small).unwrap_err();
    assert_eq!(e.to_string(), "request `out`: 630 values; this chunk of 28 frames needs 1764");
}

/// Streaming on the trained model in 1 s chunks: the model's own 120-frame windows
/// overlapping by 90 (30 new frames each), DDIM-10, seeds 1–3; every chunk boundary and every
/// fade end within the motion's own 95th percentile of frame-to-frame velocity change.
/// (Windows of 48 frames overlapping by 18 give the same chunks at a quarter of the work, but
/// the model makes a window's whole motion in 1.6 s: seams at 1.1–1.4× that percentile.)
#[test]
fn stream_chunks_of_the_trained_model_join_without_a_seam() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/bandai-text-int8.safetensors");
    let m = Model::load(&path).unwrap();
    let (window, overlap, frames) = (120, 90, 240);
    let options = GeneratorOptions { window_frames: Some(window), overlap_frames: Some(overlap), ..Default::default() };
    let mut g = Generator::new(&m, Threaded::global(), options).unwrap();
    let (features, tokens) = m.prompt("a person walks normally").unwrap();
    // a chunk holds positions, [frames, J, 3] (the model's channels may be more: root velocity, contacts)
    let c = m.core_config().joints() * 3;
    let mut chunk = vec![0.0f32; g.max_chunk_frames() * c];
    for seed in 1..=3 {
        let mut req = Request::new(frames);
        req.method = Method::Ddim { steps: 10, eta: 0.0, spacing: Spacing::Trailing };
        req.condition = Condition::Text { features, tokens, mask: None };
        req.seed = seed;
        let mut positions = Vec::new();
        let mut starts = Vec::new();
        let mut stream = g.stream(req).unwrap();
        while let Some(r) = stream.next_chunk(&mut chunk).unwrap() {
            starts.push(r.start);
            positions.extend_from_slice(&chunk[..r.len() * c]);
        }
        // the first chunk: a window's new frames and half the overlap; then 30 frames each
        assert_eq!(starts, vec![0, 75, 105, 135, 165]);
        let out = Motion { fps: 30.0, frames, joints: c / 3, positions, contact_joints: vec![], contacts: vec![] };
        let mut all: Vec<f32> = (2..frames).map(|f| velocity_change(&out, f)).collect();
        all.sort_by(f32::total_cmp);
        let p95 = all[all.len() * 95 / 100];
        for w in mofusion_runtime::generate::windows(frames, window, overlap, 8).iter().skip(1) {
            // the chunk boundary (where the mask lets go), and where the window's fade ends
            let (s, end) = (w.start + w.held.div_ceil(2), w.start + w.held);
            for f in [s, s + 1, end, end + 1] {
                let jump = velocity_change(&out, f);
                println!("seed {seed}, seam frame {f}: velocity change {jump:.4} (motion's own p95 {p95:.4})");
                assert!(jump <= p95, "seed {seed}, frame {f}: velocity change {jump}, the motion's p95 {p95}");
            }
        }
    }
}

/// A generator plans the window its request runs, not the model's whole window: on a model
/// whose window is 20,000 frames, a 60-frame request plans 60 frames (padded to the U-Net's
/// multiple), and a longer one grows the plan once; the motion is the same bits.
#[test]
fn the_workspace_follows_the_request_not_the_model_s_window() {
    let mut raw = mofusion_tests::RawFile::read(&reference_dir().join("tiny-none.safetensors"));
    let mut cfg = raw.config();
    cfg["window_frames"] = serde_json::json!(20_000);
    raw.set_config(&cfg);
    let long = Model::from_bytes(&raw.to_bytes()).unwrap();
    let short = model("none");
    let plan = |frames| mofusion_core::Plan::generation(long.core_config(), frames, false).unwrap().bytes();
    let mut g = Generator::new(&long, Threaded::global(), GeneratorOptions::default()).unwrap();
    let mut req = Request::new(60);
    req.method = DDIM10;
    let a = g.generate(&req).unwrap();
    assert_eq!(g.workspace_bytes(), plan(64));
    assert!(plan(20_000) > 100 * plan(64));
    let mut g2 = Generator::new(&short, Threaded::global(), GeneratorOptions::default()).unwrap();
    assert_eq!(g2.generate(&req).unwrap(), a);
    req.frames = 200;
    g.generate(&req).unwrap();
    assert_eq!(g.workspace_bytes(), plan(200));
}
