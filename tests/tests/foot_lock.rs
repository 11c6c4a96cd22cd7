//! The foot lock on the shipped model's motion (which predicts no contacts, so they are
//! detected on the motion): measured by `mofusion eval`'s foot slide per contact step, it
//! must at least halve the slide of every prompt here and leave the bones as they were.

use mofusion_core::diffusion::{Method, Spacing};
use mofusion_runtime::eval::{kinematics, Rig};
use mofusion_runtime::generate::lock_feet;
use mofusion_runtime::{Condition, Generator, GeneratorOptions, Model, Request, Threaded};
use std::path::Path;

#[test]
fn locking_the_feet_cuts_the_slide_and_keeps_the_bones() {
    let m = Model::load(Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/bandai-text-int8.safetensors")).unwrap();
    let sk = &m.config.file.skeleton;
    let rig = Rig::new(&sk.parents, &sk.mirror, &sk.names);
    let mut g = Generator::new(&m, Threaded::global(), GeneratorOptions::default()).unwrap();
    for prompt in ["a person walks happily", "a person runs normally", "a person bows normally"] {
        let (features, tokens) = m.prompt(prompt).unwrap();
        let mut req = Request::new(120);
        req.method = Method::Ddim { steps: 20, eta: 0.0, spacing: Spacing::Trailing };
        req.condition = Condition::Text { features, tokens, mask: None };
        req.seed = 1;
        let raw = g.generate(&req).unwrap();
        let mut locked = raw.clone();
        lock_feet(&mut locked, sk).unwrap();
        let (a, b) =
            (kinematics(&raw.positions, 21, 30.0, &rig, None), kinematics(&locked.positions, 21, 30.0, &rig, None));
        println!(
            "{prompt}: foot slide {:.2} → {:.2} cm a step (worst {:.2} → {:.2}), bone-length std {:.3} → {:.3} mm",
            a.foot_slide_cm,
            b.foot_slide_cm,
            a.foot_slide_worst_cm,
            b.foot_slide_worst_cm,
            a.bone_std_mm,
            b.bone_std_mm
        );
        assert!(b.foot_slide_cm <= 0.5 * a.foot_slide_cm, "{prompt}: {} → {} cm", a.foot_slide_cm, b.foot_slide_cm);
        assert!(
            (b.bone_std_mm - a.bone_std_mm).abs() < 0.2,
            "{prompt}: bones {} → {} mm",
            a.bone_std_mm,
            b.bone_std_mm
        );
    }
}
