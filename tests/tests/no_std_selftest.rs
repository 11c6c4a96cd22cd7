//! The host side of `ensure_no_std`'s self-test: the same code (`ensure_no_std/src/selftest.rs`,
//! included here) run with std, whose ε̂ sums must be the constants the no_std binary checks
//! its own output against, and whose workspace must fit the binary's static buffer.

#[allow(dead_code)]
#[path = "../../ensure_no_std/src/selftest.rs"]
mod selftest;

use mofusion_core::{Conditioning, Config, Plan};

#[test]
fn the_no_std_self_test_constants_are_what_the_host_computes() {
    let plan = Plan::new(&Config::tiny(Conditioning::None), selftest::FRAMES, 0).unwrap();
    assert_eq!(plan.floats, selftest::WORKSPACE, "WORKSPACE in selftest.rs must be the plan's floats");
    let mut ws = vec![0.0f32; plan.floats];
    let mut eps = vec![0.0f32; selftest::FRAMES * selftest::CHANNELS];
    selftest::run(&mut ws, &mut eps).unwrap();
    let (sum, abs) = selftest::sums(&eps);
    println!("EPS_SUM = {sum:?}, EPS_ABS_SUM = {abs:?}");
    assert!(abs > 1.0, "the seeded weights give a non-trivial ε̂");
    assert_eq!((sum, abs), (selftest::EPS_SUM, selftest::EPS_ABS_SUM), "update the constants in selftest.rs");
}

#[allow(dead_code)]
#[path = "../../ensure_no_std/src/generation.rs"]
mod generation;

/// The firmware generation on the host: the same bits as the runtime's `Generator` on the
/// scalar backend for the same model, prompt, seed and sampler, and the constants
/// `ensure_no_std` checks its own run against.
#[test]
fn the_firmware_generation_is_the_runtime_s_bit_for_bit() {
    use mofusion_core::{Method, Spacing};
    use mofusion_runtime::{Condition, Generator, GeneratorOptions, Model, Request};
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/bandai-text-int8.safetensors");
    let bytes = std::fs::read(&path).unwrap();
    let mut words = vec![0u64; bytes.len().div_ceil(8)];
    bytemuck::cast_slice_mut::<u64, u8>(&mut words)[..bytes.len()].copy_from_slice(&bytes);
    let image = &bytemuck::cast_slice::<u64, u8>(&words)[..bytes.len()];
    let model = Model::from_bytes(image).unwrap();
    let cfg = model.core_config();
    let plan = Plan::sampling(cfg, generation::FRAMES, cfg.tokens_for(generation::FRAMES), false).unwrap();
    assert_eq!(plan.floats, generation::WORKSPACE, "WORKSPACE in generation.rs must be the plan's floats");
    let mut ws = vec![0.0f32; plan.floats];
    let mut config = vec![0u8; generation::CONFIG_BYTES];
    let n = generation::FRAMES * generation::CHANNELS;
    let (mut x, mut motion) = (vec![0.0f32; n], vec![0.0f32; n]);
    generation::run(image, &mut config, &mut ws, &mut x, &mut motion).unwrap();

    let mut g = Generator::new(&model, &mofusion_core::Scalar, GeneratorOptions::default()).unwrap();
    let (features, tokens) = model.prompt(generation::PROMPT).unwrap();
    let mut req = Request::new(generation::FRAMES);
    req.seed = generation::SEED;
    req.method = Method::Ddim { steps: generation::STEPS, eta: 0.0, spacing: Spacing::Trailing };
    req.condition = Condition::Text { features, tokens, mask: None };
    let want = g.generate(&req).unwrap();
    let differ = motion.iter().zip(&want.positions).filter(|(a, b)| a.to_bits() != b.to_bits()).count();
    assert_eq!(differ, 0, "{differ} of {n} values differ from the runtime's");
    println!("MOTION_FNV = {:#x}", generation::fnv(&motion));
    assert_eq!(generation::fnv(&motion), generation::MOTION_FNV, "update MOTION_FNV in generation.rs");
}
