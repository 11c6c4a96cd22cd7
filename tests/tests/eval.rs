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
    for case in ["wobbly", "short"] {
        let v = Vectors::read(&Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("data/eval/{case}.safetensors")))
            .unwrap();
        let fps: f64 = v.meta("fps").unwrap();
        let k = kinematics(v.get("positions"), 21, fps, &rig);
        for (name, got) in [
            ("bone_std_mm", k.bone_std_mm),
            ("asymmetry_mm", k.asymmetry_mm),
            ("foot_skating_m_s", k.foot_skating_m_s),
            ("jitter_m_s3", k.jitter_m_s3),
        ] {
            let want: f64 = v.meta(name).unwrap();
            // NMSE of a scalar: ((got − want) / want)²
            let e = ((got - want) / want).powi(2);
            println!("{case} {name}: {got:.6} vs {want:.6} (NMSE {e:.1e})");
            assert!(e <= 1e-9, "{case} {name}: {got} vs {want}");
        }
    }
}
