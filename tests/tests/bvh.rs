//! BVH reading and writing (`runtime/src/io/bvh/`): the reader against the PyTorch side's
//! forward kinematics (`export/python/make_bvh_fixture.py`: every rotation order, position
//! channels on some joints, cm, 60 fps), the writer's round trip (to 1 mm, exactly with
//! per-joint translations; rigid skeletons rotation-only), bad files named, and the Bandai
//! clips (opt-in: `MOFUSION_SHARED_DATA`).

use mofusion_runtime::io::bvh::{self, rotation, BvhError, Units};
use mofusion_runtime::io::motion as motion_io;
use mofusion_runtime::model::config::Skeleton;
use std::path::{Path, PathBuf};

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("data/bvh").join(name)
}

/// A float64 `.npy` (the fixtures keep the reference's precision).
fn npy_f64(path: &Path) -> Vec<f64> {
    let b = std::fs::read(path).unwrap();
    assert!(b[..10].starts_with(b"\x93NUMPY\x01\x00"));
    let header = u16::from_le_bytes([b[8], b[9]]) as usize;
    assert!(std::str::from_utf8(&b[10..10 + header]).unwrap().contains("'<f8'"));
    b[10 + header..].chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().unwrap())).collect()
}

fn max_dist(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.chunks_exact(3)
        .zip(b.chunks_exact(3))
        .map(|(p, q)| ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt())
        .fold(0.0, f64::max)
}

const NAMES: [&str; 7] = ["Hips", "Spine", "Head", "Arm", "Hand", "Leg", "Foot"];

fn skeleton(names: &[&str], parents: &[i64], offsets: Vec<[f64; 3]>) -> Skeleton {
    Skeleton {
        names: names.iter().map(|s| s.to_string()).collect(),
        parents: parents.to_vec(),
        mirror: (0..names.len()).collect(),
        offsets,
    }
}

#[test]
fn forward_kinematics_matches_the_reference_for_every_channel_order() {
    let b = bvh::parse(&std::fs::read_to_string(data("orders.bvh")).unwrap()).unwrap();
    assert_eq!((b.names.len(), b.frames), (7, 24));
    let want = npy_f64(&data("orders-positions.npy"));
    let got = bvh::positions(&b);
    let worst = got.iter().zip(&want).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    // the reference ran the same f64 products in numpy: agreement to rounding (cm)
    assert!(worst < 1e-9, "max |Δ| {worst:e} cm");
}

#[test]
fn reading_converts_centimetres_and_the_frame_rate() {
    let sk = skeleton(&NAMES, &[-1, 0, 1, 1, 3, 0, 5], vec![]);
    for units in [Units::Auto, Units::Centimetres] {
        let p = motion_io::read(&data("orders.bvh"), &sk, 30.0, units).unwrap();
        let want = npy_f64(&data("orders-30fps-m.npy"));
        assert_eq!(p.len(), want.len(), "12 frames at 30 fps from 24 at 60");
        let got: Vec<f64> = p.iter().map(|&v| v as f64).collect();
        assert!(max_dist(&got, &want) < 1e-6, "{units:?}: {} m", max_dist(&got, &want));
    }
    let metres = motion_io::read(&data("orders.bvh"), &sk, 30.0, Units::Metres).unwrap();
    assert!((metres[1] as f64 - 100.0 * npy_f64(&data("orders-30fps-m.npy"))[1]).abs() < 1e-3);
}

/// A smooth motion on a 7-joint rig whose bones vary in length by `stretch` (1 %: a few mm,
/// as generated motion does; 0: rigid), built by forward kinematics of known rotations, metres.
fn wobbly_motion(frames: usize, stretch: f64) -> (Vec<f64>, Vec<i64>, Vec<[f64; 3]>) {
    let parents = vec![-1, 0, 1, 1, 3, 0, 5];
    let offsets = vec![
        [0.0, 0.9, 0.0],
        [0.0, 0.2, 0.01],
        [0.0, 0.35, 0.02],
        [0.18, 0.25, 0.0],
        [0.3, 0.0, 0.0],
        [-0.1, -0.05, 0.0],
        [0.0, -0.8, 0.05],
    ];
    let mut p = vec![0.0; frames * 7 * 3];
    for f in 0..frames {
        let t = f as f64 / 30.0;
        let mut global = vec![rotation::IDENTITY; 7];
        for j in 0..7 {
            let a = [
                40.0 * (1.3 * t + j as f64).sin(),
                25.0 * (0.7 * t + 2.0 * j as f64).cos(),
                60.0 * (0.9 * t - j as f64).sin(),
            ];
            let r = rotation::from_zxy(a);
            let stretch = 1.0 + stretch * (5.0 * t + j as f64).sin();
            if j == 0 {
                global[0] = r;
                p[f * 21..f * 21 + 3].copy_from_slice(&[t, 0.9 + 0.05 * t.sin(), 0.3 * t]);
            } else {
                let q = parents[j] as usize;
                let v = rotation::apply(&global[q], offsets[j].map(|x| x * stretch));
                for a in 0..3 {
                    p[(f * 7 + j) * 3 + a] = p[(f * 7 + q) * 3 + a] + v[a];
                }
                global[j] = rotation::mul(&global[q], &r);
            }
        }
    }
    (p, parents, offsets)
}

#[test]
fn written_bvh_reads_back_to_the_positions_and_its_angles_are_continuous() {
    let (p, parents, offsets) = wobbly_motion(90, 0.01);
    let names: Vec<String> = NAMES.iter().map(|s| s.to_string()).collect();
    let solved = bvh::solve(&p, &names, &parents, &offsets, 30.0, true);
    assert!(solved.max_error_m < 1e-9, "{}", solved.max_error_m);
    let text = bvh::to_text(&solved.bvh);
    let back = bvh::parse(&text).unwrap();
    let q = bvh::select(&back, &bvh::positions(&back), &names).unwrap();
    let err = max_dist(&q, &p);
    assert!(err < 1e-5, "round trip through the text: {:.4} mm", err * 1e3);
    // the rotation curves are continuous: no frame-to-frame jump near a whole turn
    let w = back.width();
    let jump = (1..back.frames)
        .flat_map(|f| (0..w).map(move |c| (f, c)))
        .map(|(f, c)| (back.motion[f * w + c] - back.motion[(f - 1) * w + c]).abs())
        .fold(0.0, f64::max);
    assert!(jump < 30.0, "largest frame-to-frame channel step {jump}");
    // rotation-only: bones at rest length, so the error is the motion's own stretch (≤ 1 %)
    let rigid = bvh::solve(&p, &names, &parents, &offsets, 30.0, false);
    assert!(rigid.max_error_m > 1e-4 && rigid.max_error_m < 0.03, "{}", rigid.max_error_m);
    assert!(rigid.bvh.channels[1].len() == 3 && rigid.bvh.channels[0].len() == 6);
}

#[test]
fn rigid_motion_is_recovered_exactly_from_rotations_alone() {
    // a rigid rig moved by known rotations (every joint, the two-child hips and spine too): the
    // solved rotations alone must reproduce it
    let (p, parents, offsets) = wobbly_motion(60, 0.0);
    let names: Vec<String> = NAMES.iter().map(|s| s.to_string()).collect();
    let rigid = bvh::solve(&p, &names, &parents, &offsets, 30.0, false);
    assert!(rigid.max_error_m < 1e-9, "{:.6} mm", rigid.max_error_m * 1e3);
    let back = bvh::parse(&bvh::to_text(&rigid.bvh)).unwrap();
    let q = bvh::select(&back, &bvh::positions(&back), &names).unwrap();
    assert!(max_dist(&q, &p) < 1e-5, "through the text: {} m", max_dist(&q, &p));
}

fn parse_err(text: &str) -> BvhError {
    bvh::parse(text).unwrap_err()
}

const HEADER: &str = "HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n End Site\n {\n OFFSET 0 1 0\n }\n}\n";

#[test]
fn unreadable_files_are_named() {
    let ok = format!("{HEADER}MOTION\nFrames: 1\nFrame Time: 0.033\n0 0 0 0 0 0\n");
    assert!(bvh::parse(&ok).is_ok());
    assert!(matches!(parse_err("hello"), BvhError::Syntax(_)));
    let e = parse_err(&ok.replace("Yrotation", "Wrotation"));
    assert_eq!(e.to_string(), "joint Hips: channel order not readable: unknown channel \"Wrotation\"");
    let e = parse_err(&ok.replace("Yrotation", "Xrotation"));
    assert_eq!(e.to_string(), "joint Hips: channel order not readable: Xrotation twice");
    let e = parse_err(&ok.replace("0 0 0 0 0 0\n", "0 0 0\n"));
    assert_eq!(e.to_string(), "MOTION holds 3 numbers, expected 1 frames × 6 channels");
    assert!(matches!(parse_err(&ok.replace("0.033", "0")), BvhError::Limit(_)));
    assert!(matches!(parse_err(&ok.replace("Frames: 1", "Frames: 1e300")), BvhError::Limit(_)));
    assert!(matches!(parse_err(&ok.replace("0 0 0 0 0 0\n", "0 0 nan 0 0 0\n")), BvhError::Syntax(_)));
    assert!(matches!(parse_err(&ok[..60]), BvhError::Syntax(_)));
    // a hierarchy nested deeper than the joint limit is refused before it is built
    let deep = "HIERARCHY\nROOT a\n{\n".to_string() + &"JOINT a\n{\n".repeat(bvh::MAX_JOINTS + 1);
    assert!(matches!(parse_err(&deep), BvhError::Limit(_)));
}

#[test]
fn a_bvh_without_the_models_joints_lists_them() {
    let file = format!("{HEADER}MOTION\nFrames: 1\nFrame Time: 0.033\n0 0 0 0 0 0\n");
    let dir = std::env::temp_dir().join(format!("mofusion-bvh-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("one.bvh");
    std::fs::write(&path, file).unwrap();
    let sk = skeleton(&["Hips", "Spine", "Head"], &[-1, 0, 1], vec![]);
    let e = motion_io::read(&path, &sk, 30.0, Units::Auto).unwrap_err();
    assert!(
        e.ends_with("the BVH's joints do not match the model's skeleton: missing Spine, Head (the file has Hips)"),
        "{e}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The Bandai rig (the shipped skeleton's joints), opt-in: every 8th clip.
#[test]
fn bandai_clips_round_trip_through_the_writer_within_a_millimetre() {
    let Ok(dir) = std::env::var("MOFUSION_SHARED_DATA") else {
        println!("MOFUSION_SHARED_DATA not set: real-data suite skipped");
        return;
    };
    let folder = PathBuf::from(dir).join("bandai-namco-1/data");
    let mut clips: Vec<PathBuf> = std::fs::read_dir(&folder)
        .unwrap_or_else(|e| panic!("MOFUSION_SHARED_DATA is set but {}: {e}", folder.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "bvh"))
        .collect();
    clips.sort();
    assert_eq!(clips.len(), 174, "the Bandai set has 174 clips");
    let model = mofusion_runtime::Model::load(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/bandai-text-int8.safetensors"),
    )
    .unwrap();
    let sk = &model.config.file.skeleton;
    let (mut full, mut rigid) = (0.0f64, 0.0f64);
    for path in clips.iter().step_by(8) {
        let p: Vec<f64> = motion_io::read(path, sk, 30.0, Units::Auto).unwrap().iter().map(|&v| v as f64).collect();
        // with the shipped rest pose and per-joint translations: exact
        let s = bvh::solve(&p, &sk.names, &sk.parents, &sk.offsets, 30.0, true);
        let back = bvh::parse(&bvh::to_text(&s.bvh)).unwrap();
        full = full.max(max_dist(&bvh::select(&back, &bvh::positions(&back), &sk.names).unwrap(), &p));
        // rotations only, on the clip's own (rigid) bones
        let own = bvh::solve::offsets_from(&p, &sk.parents);
        rigid = rigid.max(bvh::solve(&p, &sk.names, &sk.parents, &own, 30.0, false).max_error_m);
    }
    println!("Bandai round trip: {:.4} mm with translations, {:.4} mm rotations only", full * 1e3, rigid * 1e3);
    assert!(full < 1e-3 && rigid < 1e-3, "{full} {rigid}");
}
