//! `mofusion eval`'s kinematic metrics against `export/python/eval_reference.py` (numpy,
//! from the published definitions) on the committed synthetic motions of `tests/data/eval/`.

use mofusion_runtime::eval::{kinematics, Rig};
use mofusion_runtime::Model;
use mofusion_tests::{reference_dir, Vectors};
use std::path::Path;

#[test]
fn kinematic_metrics_match_the_python_reference() {
    let model = Model::load(reference_dir().join("tiny-none.safetensors")).unwrap();
    let sk = &model.config.file.skeleton;
    let rig = Rig::new(&sk.parents, &sk.mirror, &sk.names);
    assert_eq!(rig.feet, vec![15, 16, 19, 20]);
    assert_eq!((rig.ankles.as_slice(), rig.hips, rig.neck), ([15, 19].as_slice(), Some([13, 17]), Some(3)));
    for case in ["wobbly", "short", "stepping"] {
        let v = Vectors::read(&Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("data/eval/{case}.safetensors")))
            .unwrap();
        let fps: f64 = v.meta("fps").unwrap();
        let rest: Vec<[f64; 3]> =
            v.get("rest_offsets").chunks_exact(3).map(|o| [o[0] as f64, o[1] as f64, o[2] as f64]).collect();
        let rig = Rig::new(&sk.parents, &sk.mirror, &sk.names).with_rest(&rest);
        let k = kinematics(v.get("positions"), 21, fps, &rig, None);
        let s = k.signature;
        for (name, got) in [
            ("bone_std_mm", k.bone_std_mm),
            ("bone_error_mm", k.bone_error_mm),
            ("bone_error_worst_mm", k.bone_error_worst_mm),
            ("asymmetry_mm", k.asymmetry_mm),
            ("foot_slide_cm", k.foot_slide_cm),
            ("foot_slide_worst_cm", k.foot_slide_worst_cm),
            ("contact_steps", k.contact_steps as f64),
            ("below_floor_cm", k.below_floor_cm),
            ("jitter_m_s3", k.jitter_m_s3),
            ("jitter_root_m_s3", k.jitter_root_m_s3),
            ("jitter_limbs_m_s3", k.jitter_limbs_m_s3),
            ("speed_m_s", s.speed_m_s),
            ("lean_deg", s.lean_deg),
            ("hand_lift_m", s.hand_lift_m),
            ("foot_lift_m", s.foot_lift_m),
        ] {
            let want: f64 = v.meta(name).unwrap();
            // NMSE of a scalar: ((got − want) / want)², or the square itself where want is 0
            let e = if want == 0.0 { got * got } else { ((got - want) / want).powi(2) };
            println!("{case} {name}: {got:.6} vs {want:.6} (NMSE {e:.1e})");
            assert!(e <= 1e-9, "{case} {name}: {got} vs {want}");
        }
    }
}

/// AIST++'s features and the set metrics against `export/python/metrics_reference.py`
/// (numpy/scipy, from the published definitions) on `tests/data/eval/sets.safetensors`.
#[test]
fn features_fid_diversity_and_multimodality_match_the_python_reference() {
    use mofusion_runtime::eval::{features, sets};
    let v = Vectors::read(&Path::new(env!("CARGO_MANIFEST_DIR")).join("data/eval/sets.safetensors")).unwrap();
    let model = Model::load(reference_dir().join("tiny-none.safetensors")).unwrap();
    let roles = features::roles(&model.config.file.skeleton.names).unwrap();
    let fps: f64 = v.meta("fps").unwrap();
    let scalar = |name: &str, got: f64| {
        let want: f64 = v.meta(name).unwrap();
        let e = ((got - want) / want).powi(2);
        println!("{name}: {got:.9} vs {want:.9} (NMSE {e:.1e})");
        assert!(e <= 1e-9, "{name}: {got} vs {want}");
    };
    let rows = |name: &str, d: usize| -> Vec<Vec<f64>> {
        v.get(name).chunks_exact(d).map(|r| r.iter().map(|&x| x as f64).collect()).collect()
    };
    let (mut ka, mut kb) = (vec![], vec![]);
    for (set, n, out) in [("a", 4, &mut ka), ("b", 3, &mut kb)] {
        let (want_k, want_g) = (rows(&format!("kinetic_{set}"), 63), rows(&format!("geometric_{set}"), 32));
        for i in 0..n {
            let p = v.get(&format!("{set}.{i}"));
            let k = features::kinetic(p, 21, fps);
            let g = features::geometric(p, 21, fps, &roles);
            let e = mofusion_tests::nmse(
                &k.iter().map(|&x| x as f32).collect::<Vec<_>>(),
                &want_k[i].iter().map(|&x| x as f32).collect::<Vec<_>>(),
            );
            assert!(e <= 1e-9, "kinetic {set}.{i}: NMSE {e:e}");
            let g32: Vec<f32> = g.iter().map(|&x| x as f32).collect();
            let w32: Vec<f32> = want_g[i].iter().map(|&x| x as f32).collect();
            assert_eq!(g32, w32, "geometric {set}.{i} (fractions of frames: exact)");
            // the stored float32 values, as the reference computed the set metrics on them
            out.push(k.iter().map(|&x| x as f32 as f64).collect::<Vec<f64>>());
        }
    }
    // the Fréchet distance on better-conditioned sets (more rows than dimensions)
    let (fa, fb) = (rows("fid_a", 6), rows("fid_b", 6));
    let by = sets::moments(&fa);
    scalar("fid", sets::fid(&sets::normalise(&fa, &by), &sets::normalise(&fb, &by)));
    let by = sets::moments(&ka);
    scalar("diversity", sets::diversity(&sets::normalise(&ka, &by)));
    let kn = sets::normalise(&kb, &by);
    scalar("multimodality", sets::multimodality(&[kn[..2].to_vec(), kn[1..].to_vec()]));
    // a set against itself: FID 0
    let n = sets::normalise(&fa, &sets::moments(&fa));
    assert!(sets::fid(&n, &n).abs() < 1e-9);
}

/// Music beats, motion beats and both Beat Alignment Scores against
/// `export/python/beats_reference.py` on `tests/data/eval/beats.safetensors`.
#[test]
fn beats_and_beat_alignment_scores_match_the_python_reference() {
    use mofusion_runtime::eval::beats;
    let v = Vectors::read(&Path::new(env!("CARGO_MANIFEST_DIR")).join("data/eval/beats.safetensors")).unwrap();
    let list = |k: &str| -> Vec<f64> { serde_json::from_str(&v.meta::<String>(k).unwrap()).unwrap() };
    let o = beats::onset_envelope(v.get("mel"), 80);
    let o32: Vec<f32> = o.iter().map(|&x| x as f32).collect();
    assert!(mofusion_tests::nmse(&o32, v.get("onset")) <= 1e-9, "onset envelope");
    let (music, bpm) = beats::music_beats(v.get("mel"), 80);
    let want_bpm: f64 = v.meta("bpm").unwrap();
    assert_eq!(bpm, want_bpm);
    let want = list("music_beats");
    assert_eq!(music.len(), want.len(), "{music:?} vs {want:?}");
    assert!(music.iter().zip(&want).all(|(a, b)| (a - b).abs() < 1e-9), "{music:?} vs {want:?}");
    let motion = beats::motion_beats(v.get("motion"), 21);
    assert_eq!(motion, list("motion_beats"));
    let frames: Vec<f64> = music.iter().map(|t| t * 30.0).collect();
    for (name, got) in
        [("bas_fact", beats::bas_fact(&motion, &frames)), ("bas_bailando", beats::bas_bailando(&motion, &frames))]
    {
        let want: f64 = v.meta(name).unwrap();
        let e = ((got - want) / want).powi(2);
        println!("{name}: {got:.9} vs {want:.9} (NMSE {e:.1e})");
        assert!(e <= 1e-9, "{name}");
    }
    // the F-measure counts each reference beat once
    assert_eq!(beats::f_measure(&[1.0, 1.01, 2.0], &[1.0, 2.05], 0.07), 0.8);
}
