//! Finite in, finite out: every number that reaches the sampler is range-checked, and no run
//! hands back a motion that is not one. Each crafted request below was a NaN, an infinity or
//! a 1e32-metre motion written with exit code 0 before (the hardening issue, second round).

use mofusion_core::diffusion::{Method, Spacing};
use mofusion_runtime::{Condition, Generator, GeneratorOptions, KnownMotion, Model, Request, Threaded};
use mofusion_tests::{reference_dir, RawFile};

fn model(kind: &str) -> Model {
    Model::load(reference_dir().join(format!("tiny-{kind}.safetensors"))).unwrap()
}

fn ddim(eta: f32) -> Method {
    Method::Ddim { steps: 4, eta, spacing: Spacing::Trailing }
}

fn error(m: &Model, req: &Request) -> String {
    let mut g = Generator::new(m, Threaded::global(), GeneratorOptions::default()).unwrap();
    let e = g.generate(req).expect_err("the request must be refused").to_string();
    println!("{e}");
    e
}

#[test]
fn out_of_range_condition_features_are_refused_by_name() {
    let m = model("text");
    let cases: [(f32, &str); 4] = [
        (3e38, "request refused by the core: context features holds 3e38 at index 5, beyond ±1e4"),
        (-1e5, "request refused by the core: context features holds -1e5 at index 5, beyond ±1e4"),
        (f32::NAN, "context features holds a NaN or infinite value at index 5"),
        (f32::INFINITY, "context features holds a NaN or infinite value at index 5"),
    ];
    for (v, want) in cases {
        let mut f = vec![0.1f32; 4 * 384];
        f[5] = v;
        let mut req = Request::new(16);
        req.method = ddim(0.0);
        req.condition = Condition::Text { features: &f, tokens: 4, mask: None };
        let e = error(&m, &req);
        assert!(e.contains(want.trim_start_matches("request refused by the core: ")), "{e}");
    }
}

#[test]
fn guidance_and_eta_outside_their_ranges_are_refused() {
    let m = model("text");
    let f = vec![0.1f32; 4 * 384];
    let eta = "request `eta`: must be in 0..=1";
    let guidance = "request `guidance`: must be a weight in 0..=100 (1: none)";
    for (eta_v, w, want) in [
        (3e38, 1.0, eta),
        (1e30, 1.0, eta),
        (1.5, 1.0, eta),
        (-1.0, 1.0, eta),
        (f32::NAN, 1.0, eta),
        (0.0, 3e38, guidance),
        (0.0, f32::NAN, guidance),
        (0.0, -2.0, guidance),
        (0.0, 101.0, guidance),
    ] {
        let mut req = Request::new(16);
        req.method = ddim(eta_v);
        req.guidance = w;
        req.condition = Condition::Text { features: &f, tokens: 4, mask: None };
        let e = error(&m, &req);
        assert!(e.contains(want), "η {eta_v}, guidance {w}: {e}");
    }
}

#[test]
fn known_positions_beyond_any_motion_are_refused_with_their_frame_and_joint() {
    let m = model("none");
    let (frames, joints) = (16, 21);
    let mut given = vec![0.5f32; frames * joints * 3];
    given[(3 * joints + 4) * 3 + 1] = 1e30;
    let mask = KnownMotion::forecast_mask(frames, joints, 8);
    let mut req = Request::new(frames);
    req.method = ddim(0.0);
    req.known = Some(KnownMotion { positions: &given, mask: &mask });
    let e = error(&m, &req);
    assert_eq!(e, "request `known.positions`: a coordinate beyond ±1e5 m at frame 3, joint 4: not a motion");
}

/// Statistics of 1e38 used to de-normalise every motion to infinity or NaN: refused at load.
#[test]
fn statistics_beyond_any_motion_are_refused_at_load() {
    for (tensor, v, want) in [
        ("stats.std", 1e38f32, "stats.std holds 1e38 at index 2, beyond ±1e4: not a value a model takes"),
        ("stats.mean", -3e9, "stats.mean holds -3e9 at index 2, beyond ±1e4: not a value a model takes"),
    ] {
        let mut raw = RawFile::read(&reference_dir().join("tiny-none.safetensors"));
        raw.tensors.get_mut(tensor).unwrap().2[8..12].copy_from_slice(&v.to_le_bytes());
        let e = Model::from_bytes(&raw.to_bytes()).expect_err("must be refused").to_string();
        assert!(e.ends_with(want), "{e}");
    }
}
