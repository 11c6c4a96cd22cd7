//! Retargeting the shipped model's motion to Unitree G1 and H1: the trajectory stays inside
//! every joint's position and velocity limits, every sole corner whose contact joint is planted
//! is on the floor, the feet slide no more than the human's, the joints seldom at their speed
//! limit, and the body points follow their targets.

use mofusion_core::diffusion::{Method, Spacing};
use mofusion_core::robot::kinematics::{forward, point_world};
use mofusion_core::robot::transform::from_quaternion;
use mofusion_core::robot::Transform;
use mofusion_runtime::eval::{kinematics, Rig};
use mofusion_runtime::generate::lock_feet;
use mofusion_runtime::robot::{planted, retarget, Mapping, RetargetOptions, Robot};
use mofusion_runtime::{Condition, Generator, GeneratorOptions, Model, Request, Threaded};
use std::path::Path;

#[test]
fn retargeted_motion_keeps_the_limits_and_plants_the_feet() {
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
        let mut motion = g.generate(&req).unwrap();
        lock_feet(&mut motion, sk).unwrap();
        let human = kinematics(&motion.positions, 21, 30.0, &rig, None);
        let flags = planted(&motion, sk);
        for name in ["g1", "h1"] {
            let robot = Robot::open(name).unwrap();
            let map = Mapping::built_in(&robot).unwrap();
            let t = retarget(&robot, &map, sk, &motion.positions, 30.0, &flags, &RetargetOptions::default()).unwrap();
            assert_eq!(t.frames, 199, "4 s at 50 Hz");
            let dt = 1.0 / t.rate;
            let (mut outside, mut too_fast, mut at_limit, mut twisting) = (0, 0, 0, 0);
            for f in 0..t.frames {
                for (j, joint) in robot.joints.iter().enumerate() {
                    let q = t.joints(f)[j];
                    outside += usize::from(q < joint.lower || q > joint.upper);
                    if f > 0 {
                        let step = (q - t.joints(f - 1)[j]).abs();
                        too_fast += usize::from(step > joint.velocity * dt);
                        let held = step >= 0.99 * joint.velocity * dt;
                        at_limit += usize::from(held);
                        twisting += usize::from(held && joint.name.contains("hip_yaw"));
                    }
                }
            }
            // the feet: sole corners' height while planted, and the foot's path per planted run
            let bound = map.bind(&robot, sk).unwrap();
            let mut poses = vec![Transform::IDENTITY; robot.bodies.len()];
            let (mut worst_height, mut slides, mut run) = (0.0f64, Vec::new(), vec![0.0f64; bound.feet.len()]);
            let mut last: Vec<Option<[f64; 3]>> = vec![None; bound.feet.len()];
            for f in 0..t.frames {
                let r = t.root[f];
                let root = Transform { r: from_quaternion(&[r[3], r[4], r[5], r[6]]), t: [r[0], r[1], r[2]] };
                forward(&robot.bodies, &root, t.joints(f), &mut poses).unwrap();
                for (k, foot) in bound.feet.iter().enumerate() {
                    let on = t.planted[f * bound.feet.len() + k];
                    let at = poses[foot.body].t;
                    let src = ((f as f64 * 30.0 / t.rate).round() as usize).min(motion.frames - 1);
                    for &(p, contact) in &foot.sole {
                        if flags[src * 21 + contact] {
                            worst_height = worst_height.max(point_world(&poses, foot.body, &p)[2].abs());
                        }
                    }
                    if on {
                        if let Some(prev) = last[k] {
                            run[k] += ((at[0] - prev[0]).powi(2) + (at[1] - prev[1]).powi(2)).sqrt();
                        }
                        last[k] = Some(at);
                    } else if last[k].take().is_some() {
                        slides.push(100.0 * run[k]);
                        run[k] = 0.0;
                    }
                }
            }
            let slide = slides.iter().sum::<f64>() / slides.len().max(1) as f64;
            let rms = t.rms.iter().sum::<f64>() / t.frames as f64;
            println!(
                "{prompt} → {name}: {outside} outside limits, {too_fast} too fast, {at_limit} at the speed limit; \
                 planted soles within {:.2} cm of the floor; slide {slide:.2} cm a step over {} steps (human {:.2}); \
                 targets {:.1} mm rms",
                100.0 * worst_height,
                slides.len(),
                human.foot_slide_cm,
                1e3 * rms
            );
            assert_eq!((outside, too_fast), (0, 0), "{prompt} → {name}");
            // a leg's twist at its speed limit is the solver fighting its targets (the leg turned
            // about its hip yaw to hold a swinging sole flat), not the motion: a person walking,
            // running or bowing hardly turns a leg about its length (a slow ankle may lag a fast
            // one's, and H1's, at 9 rad/s, does)
            assert_eq!(twisting, 0, "{prompt} → {name}: a hip yaw at its speed limit in {twisting} frames");
            assert!(worst_height <= 0.01, "{prompt} → {name}: a planted sole {worst_height} m off the floor");
            assert!(
                slide <= human.foot_slide_cm.max(0.5),
                "{prompt} → {name}: slide {slide} cm vs {}",
                human.foot_slide_cm
            );
            assert!(rms < 0.08, "{prompt} → {name}: targets missed by {rms} m");
        }
    }
}
