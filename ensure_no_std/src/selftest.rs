//! The self-test both sides run: `tiny` (no conditioning) with [`SeededWeights`] over a fixed
//! input, one denoiser call at t = 10 over 16 frames. `ensure_no_std` runs it with no std and
//! no allocator; `tests/tests/no_std_selftest.rs` runs it on the host and holds the
//! constants below to what it computes.

use mofusion_core::plan::Workspace;
use mofusion_core::{seeded_table, Conditioning, Config, Error, NoProbe, Plan, Scalar, SeededWeights, UNet};

pub const FRAMES: usize = 16;
pub const CHANNELS: usize = 63;
/// Floats the workspace needs (the host test checks this equals the plan).
pub const WORKSPACE: usize = 5_512;
/// The largest tensor of `tiny`: 32 × 128 × 5.
pub const TABLE: usize = 20_480;

pub static WEIGHTS: [f32; TABLE] = seeded_table::<TABLE>(0x5EED);

/// Σ ε̂ and Σ |ε̂| of the host's run (f64 sums of the f32 output).
pub const EPS_SUM: f64 = 92.13916175905615;
pub const EPS_ABS_SUM: f64 = 248.8984680613503;

/// ε̂ of the self-test into `eps` `[FRAMES, CHANNELS]`.
pub fn run(workspace: &mut [f32], eps: &mut [f32]) -> Result<(), Error> {
    let cfg = Config::tiny(Conditioning::None);
    let unet = UNet::load(&cfg, &mut SeededWeights { table: &WEIGHTS })?;
    let plan = Plan::new(&cfg, FRAMES, 0)?;
    let mut ws = Workspace::new(plan, workspace)?;
    let mut x_t = [0.0f32; FRAMES * CHANNELS];
    for (i, x) in x_t.iter_mut().enumerate() {
        *x = libm::sinf(i as f32 * 0.37) * 1.5;
    }
    unet.set_context(&Scalar, &mut ws, None, &mut NoProbe)?;
    unet.denoise(&Scalar, &mut ws, &x_t, FRAMES, 10, eps, &mut NoProbe)
}

/// (Σ ε̂, Σ |ε̂|)
pub fn sums(eps: &[f32]) -> (f64, f64) {
    eps.iter().fold((0.0, 0.0), |(s, a), &e| (s + e as f64, a + libm::fabs(e as f64)))
}
