//! The Rust samplers against the float64 PyTorch sampler (`export/python/dump_sampler.py`),
//! both fed the noise of the same portable RNG: every intermediate x_t and the final x₀
//! within NMSE 1e-8, on the committed `tiny-audio` model read as predicting ε, x₀ and v.

use mofusion_core::diffusion::{sample, Known, Method, Sampling, Trace};
use mofusion_core::plan::Workspace;
use mofusion_core::{Context, NoiseSource, Plan, Rng, Spacing};
use mofusion_runtime::{Model, Threaded};
use mofusion_tests::{max_abs, nmse, reference_dir, sampler_dir, RawFile, Vectors, SAMPLER_VS_REFERENCE};

#[test]
fn rng_matches_the_python_port_bit_for_bit() {
    let v = Vectors::read(&sampler_dir().join("rng.safetensors")).unwrap();
    for seed in [0u64, 42, 12345678901234567] {
        let mut r = Rng::new(seed);
        let bytes = v.bytes(&format!("u64.{seed}"));
        for (i, w) in bytes.chunks_exact(8).enumerate() {
            assert_eq!(r.next_u64(), u64::from_le_bytes(w.try_into().unwrap()), "seed {seed} word {i}");
        }
        let mut normals = [0.0f32; 64];
        Rng::new(seed).fill_normal(&mut normals);
        let want = v.get(&format!("normal.{seed}"));
        for i in 0..64 {
            assert_eq!(
                normals[i].to_bits(),
                want[i].to_bits(),
                "seed {seed} normal {i}: {} vs {}",
                normals[i],
                want[i]
            );
        }
    }
}

struct Collect(Vec<Vec<f32>>);

impl Trace for Collect {
    fn step(&mut self, _index: usize, _t: Option<u32>, x: &[f32]) {
        self.0.push(x.to_vec());
    }
}

/// Counts the noise draws, to check the stream contract against the reference's.
struct Counting(Rng, usize);

impl NoiseSource for Counting {
    fn fill_normal(&mut self, out: &mut [f32]) {
        self.1 += 1;
        self.0.fill_normal(out);
    }
}

fn method_of(v: &Vectors) -> Method {
    match v.metadata["method"].as_str() {
        "ddpm" => Method::Ddpm,
        _ => Method::Ddim {
            steps: v.meta("steps").unwrap(),
            eta: v.meta("eta").unwrap(),
            spacing: Spacing::parse(&v.metadata["spacing"])
                .unwrap_or_else(|| panic!("unknown spacing `{}` in the sampler vectors", v.metadata["spacing"])),
        },
    }
}

/// `tiny-audio`, its weights read as predicting `prediction` (the config changed, as
/// `dump_sampler.py` does for its `sample-…` and `v-…` cases).
fn tiny_audio_predicting(prediction: &str) -> Model {
    let mut raw = RawFile::read(&reference_dir().join("tiny-audio.safetensors"));
    let mut cfg = raw.config();
    cfg["diffusion"]["prediction"] = serde_json::json!(prediction);
    raw.set_config(&cfg);
    Model::from_bytes(&raw.to_bytes()).unwrap()
}

fn run(case: &str, cx: &dyn mofusion_core::Compute) -> (f64, f64) {
    let v = Vectors::read(&sampler_dir().join(format!("{case}.safetensors"))).unwrap();
    let prediction = v.metadata.get("prediction").map(String::as_str).unwrap_or("epsilon");
    let model = tiny_audio_predicting(prediction);
    assert_eq!(model.core_config().diffusion.prediction.as_str(), prediction);
    let cfg = model.core_config();
    let unet = model.unet().unwrap();
    let frames: usize = v.meta("frames").unwrap();
    let guidance: f32 = v.meta("guidance").unwrap();
    let tokens = v.shape("context")[0];
    let mask: Vec<bool> = v.get("mask").iter().map(|&m| m != 0.0).collect();
    let plan = Plan::sampling(cfg, frames, tokens, guidance != 1.0).unwrap();
    let mut buf = vec![0.0f32; plan.floats];
    let mut ws = Workspace::new(plan, &mut buf).unwrap();
    unet.set_context(
        cx,
        &mut ws,
        Some(Context { features: v.get("context"), tokens, mask: Some(&mask) }),
        &mut mofusion_core::NoProbe,
    )
    .unwrap();
    if guidance != 1.0 {
        unet.set_null_context(cx, &mut ws, tokens, Some(&mask)).unwrap();
    }
    let known_mask: Vec<bool>;
    let known = if v.tensors.contains_key("known.x0") {
        known_mask = v.get("known.mask").iter().map(|&m| m != 0.0).collect();
        Some(Known { x0: v.get("known.x0"), mask: &known_mask })
    } else {
        None
    };
    let s = Sampling { method: method_of(&v), guidance, known };
    let mut x = vec![0.0f32; frames * cfg.channels];
    let mut trace = Collect(Vec::new());
    let mut noise = Counting(Rng::new(v.meta("seed").unwrap()), 0);
    sample(&unet, cx, &mut ws, frames, &s, &mut noise, &mut x, &mut trace).unwrap();

    let traj = v.get("trajectory");
    let steps = v.shape("timesteps")[0];
    assert_eq!(trace.0.len(), steps + 1, "{case}: trajectory length");
    let per = if known.is_some() { 2 } else { 1 };
    assert_eq!(noise.1, per * (steps + 1), "{case}: noise draws");
    let n = frames * cfg.channels;
    let (mut worst, mut worst_abs) = (0.0f64, 0.0f64);
    for (i, got) in trace.0.iter().enumerate() {
        let want = &traj[i * n..(i + 1) * n];
        let e = nmse(got, want);
        assert!(
            e <= SAMPLER_VS_REFERENCE.nmse,
            "{case}: x after step {i}: NMSE {e:.3e} > {:.0e}",
            SAMPLER_VS_REFERENCE.nmse
        );
        worst = worst.max(e);
        worst_abs = worst_abs.max(max_abs(got, want));
    }
    assert_eq!(&x, trace.0.last().unwrap());
    // the final motion in metres: de-normalised, root added back
    let mut positions = vec![0.0f32; n];
    mofusion_core::motion::to_positions(&x, model.stats_mean(), model.stats_std(), &mut positions).unwrap();
    let e = nmse(&positions, v.get("motion"));
    assert!(e <= SAMPLER_VS_REFERENCE.nmse, "{case}: final motion NMSE {e:.3e}");
    worst = worst.max(e);
    println!("{case:24} {steps:4} steps: worst NMSE {worst:.3e}, max-abs {worst_abs:.3e}");
    (worst, worst_abs)
}

const CASES: [&str; 18] = [
    "ddim10-eta0-linspace",
    "ddim10-eta1-leading",
    "ddim50-eta0-trailing",
    "ddpm1000",
    "ddim10-guidance2.5",
    "forecast-ddim10",
    "inbetween-ddim10",
    "joints-ddim10",
    // x0- and v-prediction
    "sample-ddim10-eta0-linspace",
    "sample-ddim10-eta1-leading",
    "sample-ddpm1000",
    "sample-ddim10-guidance2.5",
    "sample-forecast-ddim10",
    "v-ddim10-eta0-linspace",
    "v-ddim10-eta1-leading",
    "v-ddpm1000",
    "v-ddim10-guidance2.5",
    "v-forecast-ddim10",
];

#[test]
fn trajectories_match_pytorch_scalar() {
    for case in CASES {
        run(case, &mofusion_core::Scalar);
    }
}

#[test]
fn trajectories_match_pytorch_threaded() {
    for case in CASES {
        run(case, Threaded::global());
    }
}

#[test]
fn sampler_refuses_misplanned_or_unprepared_workspaces() {
    use mofusion_core::Error;
    let model = Model::load(reference_dir().join("tiny-audio.safetensors")).unwrap();
    let cfg = model.core_config();
    let unet = model.unet().unwrap();
    let s = Sampling { method: Method::Ddpm, guidance: 1.0, known: None };
    let mut x = vec![0.0f32; 16 * 63];
    // a denoiser-only plan has no sampler buffers
    let plan = Plan::new(cfg, 16, 20).unwrap();
    let mut buf = vec![0.0; plan.floats];
    let mut ws = Workspace::new(plan, &mut buf).unwrap();
    let e = sample(
        &unet,
        Threaded::global(),
        &mut ws,
        16,
        &s,
        &mut Rng::new(1),
        &mut x,
        &mut mofusion_core::diffusion::NoTrace,
    );
    assert!(matches!(e, Err(Error::Request { field: "workspace", .. })));
    // guidance planned but the null context never set
    let plan = Plan::sampling(cfg, 16, 20, true).unwrap();
    let mut buf = vec![0.0; plan.floats];
    let mut ws = Workspace::new(plan, &mut buf).unwrap();
    let feats = vec![0.0f32; 20 * 80];
    unet.set_context(
        Threaded::global(),
        &mut ws,
        Some(Context { features: &feats, tokens: 20, mask: None }),
        &mut mofusion_core::NoProbe,
    )
    .unwrap();
    let guided = Sampling {
        method: Method::Ddim { steps: 5, eta: 0.0, spacing: Spacing::Linspace },
        guidance: 3.0,
        known: None,
    };
    let e = sample(
        &unet,
        Threaded::global(),
        &mut ws,
        16,
        &guided,
        &mut Rng::new(1),
        &mut x,
        &mut mofusion_core::diffusion::NoTrace,
    );
    assert_eq!(e, Err(Error::Context { reason: "set_null_context must be called before guided sampling" }));
    // a known mask of another shape
    let x0 = vec![0.0f32; 16 * 63];
    let mask = vec![true; 15 * 63];
    let edit = Sampling { method: Method::Ddpm, guidance: 1.0, known: Some(Known { x0: &x0, mask: &mask }) };
    let e = sample(
        &unet,
        Threaded::global(),
        &mut ws,
        16,
        &edit,
        &mut Rng::new(1),
        &mut x,
        &mut mofusion_core::diffusion::NoTrace,
    );
    assert_eq!(e, Err(Error::BufferLength { what: "known mask", expected: 1008, found: 945 }));
    // frames not a multiple of 8 reach the sampler only through a bug: refused all the same
    let mut x12 = vec![0.0f32; 12 * 63];
    let e = sample(
        &unet,
        Threaded::global(),
        &mut ws,
        12,
        &s,
        &mut Rng::new(1),
        &mut x12,
        &mut mofusion_core::diffusion::NoTrace,
    );
    assert_eq!(e, Err(Error::Frames { frames: 12, multiple: 8 }));
}
