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
