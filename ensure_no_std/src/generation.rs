//! A whole generation of the shipped model, as firmware would run it: the int8 model file
//! read in place (`mofusion_core::file`), its config parsed from the file, the prompt-bank
//! condition, DDIM-10 over one 4 s window from a static workspace, the motion in metres.
//! `ensure_no_std` runs it with no std and no allocator on the embedded file;
//! `tests/tests/no_std_selftest.rs` runs it on the host and holds its output, bit for bit, to
//! the runtime's `Generator` on the scalar backend (and the constants below to both).

use core::fmt::Write;
use mofusion_core::diffusion::{sample, NoTrace};
use mofusion_core::file::{config, FileWeights, SafeTensors};
use mofusion_core::motion::to_positions;
use mofusion_core::plan::Workspace;
use mofusion_core::{Context, Error, Method, NoProbe, Plan, Rng, Sampling, Scalar, Spacing, UNet};

/// One window of the shipped model: 120 frames (4 s at 30 fps), 21 joints.
pub const FRAMES: usize = 120;
pub const CHANNELS: usize = 63;
pub const SEED: u64 = 7;
pub const STEPS: u32 = 10;
pub const PROMPT: &str = "a person walks happily";
/// Floats of the workspace (the host test checks this equals the plan).
pub const WORKSPACE: usize = 318_341;
/// Bytes for the config JSON, unescaped.
pub const CONFIG_BYTES: usize = 65_536;
/// FNV-1a (64-bit) over the output's f32 bits, as the host computes it.
pub const MOTION_FNV: u64 = 0x203a_f9ad_6123_57bc;

/// FNV-1a over the bits of `xs`: one number that changes with any bit of the motion.
pub fn fnv(xs: &[f32]) -> u64 {
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    for x in xs {
        for b in x.to_bits().to_le_bytes() {
            h = (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    h
}

/// The motion `[FRAMES, 21, 3]` (metres) of the file `model` for [`PROMPT`] and [`SEED`].
pub fn run(
    model: &[u8],
    config_buf: &mut [u8],
    workspace: &mut [f32],
    x: &mut [f32],
    motion: &mut [f32],
) -> Result<(), Error> {
    let file = SafeTensors::parse(model)?;
    let raw = file.metadata("config")?.ok_or(Error::File { reason: "no config in the metadata", offset: 8 })?;
    let n = raw.unescape_into(config_buf)?;
    let json = &config_buf[..n];
    let cfg = config::from_json(json)?;
    let index =
        config::prompt_index(json, PROMPT)?.ok_or(Error::Context { reason: "the prompt is not in the bank" })?;
    let mut tensor = heapless::String::<32>::new();
    let _ = write!(tensor, "prompt_bank.{index}");
    let mut weights = FileWeights { file };
    let unet = UNet::load(&cfg, &mut weights)?;
    let tokens = weights.rows(&tensor)?.ok_or(Error::MissingTensor { name: mofusion_core::error::name(&tensor) })?;
    let features = weights.f32_tensor(&tensor, &[tokens, cfg.conditioning.input_dim])?;
    let mean = weights.f32_tensor("stats.mean", &[cfg.channels])?;
    let std = weights.f32_tensor("stats.std", &[cfg.channels])?;
    let plan = Plan::sampling(&cfg, FRAMES, cfg.tokens_for(FRAMES), false)?;
    let mut ws = Workspace::new(plan, workspace)?;
    unet.set_context(&Scalar, &mut ws, Some(Context { features, tokens, mask: None }), &mut NoProbe)?;
    let s = Sampling {
        method: Method::Ddim { steps: STEPS, eta: 0.0, spacing: Spacing::Trailing },
        guidance: 1.0,
        known: None,
    };
    let mut rng = Rng::new(SEED);
    x.fill(0.0);
    sample(&unet, &Scalar, &mut ws, FRAMES, &s, &mut rng, x, &mut NoTrace)?;
    to_positions(x, mean, std, motion)
}
