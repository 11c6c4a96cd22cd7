//! The generator on a `root-velocity` model (`tests/data/representation/tiny-velocity.safetensors`,
//! seeded weights from `export/python/dump_representation.py --model`): known positions come
//! back where the mask holds them, windows join without a jump in the root, the contact
//! channels come out beside the positions (the CLI's NAME.contacts.npy: `runtime/tests/cli.rs`).

use mofusion_runtime::{Condition, Generator, GeneratorOptions, KnownMotion, Model, Request, Threaded};
use mofusion_tests::{representation_dir, Vectors};

fn model() -> Model {
    Model::load(representation_dir().join("tiny-velocity.safetensors")).unwrap()
}

/// Four tokens of made-up text features (the model is a text model).
const FEATURES: [f32; 4 * 384] = {
    let mut f = [0.0f32; 4 * 384];
    let mut i = 0;
    while i < f.len() {
        f[i] = ((i % 7) as f32 - 3.0) * 0.1;
        i += 1;
    }
    f
};

fn request(frames: usize) -> Request<'static> {
    let mut req = Request::new(frames);
    req.method = ddim10();
    req.condition = Condition::Text { features: &FEATURES, tokens: 4, mask: None };
    req
}

fn ddim10() -> mofusion_core::diffusion::Method {
    mofusion_core::diffusion::Method::Ddim { steps: 10, eta: 0.0, spacing: mofusion_core::diffusion::Spacing::Trailing }
}

/// The reference walk (90 frames): it turns past ±π, so a generator that ignored the known
/// frames' heading would put its continuation off by a rotation.
#[test]
fn a_forecast_keeps_the_known_frames_of_a_turning_walk_within_a_tenth_of_a_millimetre() {
    let m = model();
    let walk = Vectors::read(&representation_dir().join("walk.safetensors")).unwrap();
    let given = walk.get("positions").to_vec();
    let (frames, joints, seed_frames) = (90, 21, 30);
    let mask = KnownMotion::forecast_mask(frames, joints, seed_frames);
    let mut g = Generator::new(&m, Threaded::global(), GeneratorOptions::default()).unwrap();
    let mut req = request(frames);
    req.known = Some(KnownMotion { positions: &given, mask: &mask });
    let out = g.generate(&req).unwrap();
    let err = (0..seed_frames * joints * 3).map(|i| (out.positions[i] - given[i]).abs()).fold(0.0f32, f32::max);
    println!("forecast: largest error on the {seed_frames} known frames {err:.2e} m");
    assert!(err <= 1e-4, "known frames moved by {err} m");
    // the frames after the seed are generated, starting where the seed ends
    let step = |f: usize| {
        let (a, b) = ((f - 1) * joints * 3, f * joints * 3);
        ((out.positions[b] - out.positions[a]).powi(2) + (out.positions[b + 2] - out.positions[a + 2]).powi(2)).sqrt()
    };
    assert_ne!(out.positions[seed_frames * joints * 3], given[seed_frames * joints * 3]);
    assert!(step(seed_frames) < 0.5, "the root jumps {} m after the seed", step(seed_frames));
}

/// 10 s in three 120-frame windows: the root's step over each later window's overlap (held,
/// then cross-faded) is within twice the motion's median step (a window decoded from the origin
/// and not moved onto the frames it holds would drift metres across the fade), and every frame
/// has its four contact values.
#[test]
fn windows_join_without_a_jump_and_carry_the_contacts() {
    let m = model();
    let mut g = Generator::new(&m, Threaded::global(), GeneratorOptions::default()).unwrap();
    let req = request(300);
    let out = g.generate(&req).unwrap();
    assert_eq!(out.contact_joints, [15, 16, 19, 20]);
    assert_eq!(out.contacts.len(), 300 * 4);
    assert!(out.contacts.iter().chain(&out.positions).all(|v| v.is_finite()));
    let steps: Vec<f32> = (1..300)
        .map(|f| {
            let (a, b) = ((f - 1) * 63, f * 63);
            ((out.positions[b] - out.positions[a]).powi(2) + (out.positions[b + 2] - out.positions[a + 2]).powi(2))
                .sqrt()
        })
        .collect();
    let mut sorted = steps.clone();
    sorted.sort_by(f32::total_cmp);
    let median = sorted[sorted.len() / 2];
    for w in mofusion_runtime::generate::windows(300, 120, 30, 8).iter().skip(1) {
        let s = steps[w.start - 1..w.start + 30].iter().copied().fold(0.0f32, f32::max);
        println!("window from frame {}: largest root step over its overlap {s:.4} m (median {median:.4})", w.start);
        assert!(s <= 2.0 * median, "the root jumps {s} m in the overlap of the window from frame {}", w.start);
    }
}
