//! Rigid bones on the shipped model's motion: every bone at the skeleton's rest length in
//! every frame (the kick, whose bones the model stretches most),
//! each bone's direction the motion's own, the root untouched; a model file without rest
//! offsets gets a clear error.

use mofusion_core::diffusion::{Method, Spacing};
use mofusion_runtime::eval::{kinematics, Rig};
use mofusion_runtime::generate::rigid_bones;
use mofusion_runtime::{Condition, Generator, GeneratorOptions, Model, Request, Threaded};
use std::path::Path;

#[test]
fn rigid_bones_have_the_rest_lengths_and_the_motion_s_directions() {
    let m = Model::load(Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/bandai-text-int8.safetensors")).unwrap();
    let sk = &m.config.file.skeleton;
    let rig = Rig::new(&sk.parents, &sk.mirror, &sk.names);
    let mut g = Generator::new(&m, Threaded::global(), GeneratorOptions::default()).unwrap();
    let (features, tokens) = m.prompt("a person kicks normally").unwrap();
    let mut req = Request::new(120);
    req.method = Method::Ddim { steps: 20, eta: 0.0, spacing: Spacing::Trailing };
    req.condition = Condition::Text { features, tokens, mask: None };
    req.seed = 1;
    let raw = g.generate(&req).unwrap();
    let mut rigid = raw.clone();
    rigid_bones(&mut rigid, sk).unwrap();
    let (a, b) = (kinematics(&raw.positions, 21, 30.0, &rig, None), kinematics(&rigid.positions, 21, 30.0, &rig, None));
    println!("kick: bone-length std {:.3} → {:.5} mm", a.bone_std_mm, b.bone_std_mm);
    assert!(a.bone_std_mm > 1.0, "the raw kick's bones: {} mm", a.bone_std_mm);
    assert!(b.bone_std_mm < 0.01, "rigid: {} mm", b.bone_std_mm);
    let at = |p: &[f32], f: usize, j: usize| -> [f64; 3] { std::array::from_fn(|c| p[(f * 21 + j) * 3 + c] as f64) };
    for f in 0..120 {
        assert_eq!(at(&raw.positions, f, 0), at(&rigid.positions, f, 0), "frame {f}: the root moved");
        for j in 1..21 {
            let p = sk.parents[j] as usize;
            let (r0, r1, g0, g1) = (
                at(&raw.positions, f, j),
                at(&raw.positions, f, p),
                at(&rigid.positions, f, j),
                at(&rigid.positions, f, p),
            );
            let (d, e): ([f64; 3], [f64; 3]) =
                (std::array::from_fn(|c| r0[c] - r1[c]), std::array::from_fn(|c| g0[c] - g1[c]));
            let norm = |v: &[f64; 3]| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            let rest = norm(&sk.offsets[j]);
            assert!((norm(&e) - rest).abs() < 1e-5, "frame {f} joint {j}: {} m against the rest {rest}", norm(&e));
            let cos = (0..3).map(|c| d[c] * e[c]).sum::<f64>() / (norm(&d) * norm(&e));
            assert!(cos > 1.0 - 1e-6, "frame {f} joint {j}: the bone turned (cos {cos})");
        }
    }
    let mut no_offsets = sk.clone();
    no_offsets.offsets.clear();
    let err = rigid_bones(&mut rigid, &no_offsets).unwrap_err();
    assert_eq!(
        err,
        "rigid bones: the model's skeleton has 0 rest offsets for 21 joints (re-export the model to store them)"
    );
}
