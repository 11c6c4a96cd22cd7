//! DDPM ancestral sampling and DDIM, with classifier-free guidance and editing masks, inside
//! the workspace of a [`Plan::sampling`](crate::plan::Plan::sampling) plan.
//!
//! The noise stream is part of the contract, so that a reference fed the same stream gives the
//! same trajectory: first `x_T` (`[frames, channels]`), then, with known parts, one draw for
//! their q(x_T | x₀); then per step one draw for the step's noise (drawn even when its scale is
//! 0) and, with known parts, one for their q(x_{t−1} | x₀).

use super::prediction::x0_and_eps;
use super::rng::NoiseSource;
use super::schedule::Schedule;
use super::timesteps::{check_steps, timestep, Spacing};
use crate::compute::Compute;
use crate::config::Conditioning;
use crate::config::Prediction;
use crate::error::{check_bounded, check_len, Error};
use crate::plan::Workspace;
use crate::probe::NoProbe;
use crate::unet::{Item, UNet};

/// How to walk from noise to motion.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Method {
    /// Ancestral sampling over all T steps with the posterior variance β̃_t.
    Ddpm,
    /// DDIM over `steps` timesteps; `eta` 0 is deterministic, 1 matches DDPM's variance.
    Ddim { steps: u32, eta: f32, spacing: Spacing },
}

/// Parts of the motion that are known (paper §4.3), in the model's normalised channels:
/// where `mask` is true, each step replaces x by q(x_t | x₀) of `x0`.
#[derive(Clone, Copy, Debug)]
pub struct Known<'a> {
    /// `[frames, channels]`
    pub x0: &'a [f32],
    /// `[frames, channels]`, true where the value is known
    pub mask: &'a [bool],
}

#[derive(Clone, Copy, Debug)]
pub struct Sampling<'a> {
    pub method: Method,
    /// Classifier-free guidance weight w: ε̂ = ε̂_u + w·(ε̂_c − ε̂_u); 1 runs the conditional pass only.
    pub guidance: f32,
    pub known: Option<Known<'a>>,
}

/// Sees x after each step: `index` 0 is x_T, `index` i is after i steps, at timestep `t`
/// (`None` once the run is done, t = −1).
pub trait Trace {
    fn step(&mut self, index: usize, t: Option<u32>, x: &[f32]);
}

pub struct NoTrace;

impl Trace for NoTrace {
    fn step(&mut self, _index: usize, _t: Option<u32>, _x: &[f32]) {}
}

/// The largest guidance weight: papers use 1–10; beyond 100 the difference of the two passes
/// is amplified past anything the model has seen.
pub const MAX_GUIDANCE: f32 = 100.0;
/// The largest magnitude of a known value in normalised channels (a known motion is normalised
/// by the data's statistics, so real motion lies within a few units).
pub const MAX_KNOWN: f32 = 1e4;

/// Whether `cfg` can be sampled by `method` with guidance weight `guidance` (steps in 1..=T,
/// η in 0..=1, guidance in 0..=[`MAX_GUIDANCE`] and 1 for a model without conditioning); the
/// number of steps it runs. A caller that validates a request before it runs (a stream that
/// changes its request) asks this, as `sample` does.
pub fn check_method(cfg: &crate::config::Config, method: Method, guidance: f32) -> Result<usize, Error> {
    let steps = match method {
        Method::Ddpm => cfg.diffusion.steps,
        Method::Ddim { steps, eta, .. } => {
            check_steps(steps, cfg.diffusion.steps)?;
            if !(0.0..=1.0).contains(&eta) {
                return Err(Error::Request {
                    field: "eta",
                    reason: "must be in 0..=1 (0 deterministic, 1 DDPM-like; above 1 the step's variance exceeds its budget)",
                });
            }
            steps
        }
    };
    if !(0.0..=MAX_GUIDANCE).contains(&guidance) {
        return Err(Error::Request { field: "guidance", reason: "must be a weight in 0..=100 (1: none)" });
    }
    if guidance != 1.0 && cfg.conditioning.kind == Conditioning::None {
        return Err(Error::Request { field: "guidance", reason: "a model without conditioning takes guidance 1" });
    }
    Ok(steps as usize)
}

fn check_request(unet: &UNet, ws: &Workspace, frames: usize, s: &Sampling, x: &[f32]) -> Result<usize, Error> {
    let cfg = &unet.config;
    if ws.plan.regions.sampler == 0 {
        return Err(Error::Request { field: "workspace", reason: "plan it with Plan::sampling, not Plan::new" });
    }
    unet.check_frames(ws, frames)?;
    let n = frames * cfg.channels;
    check_len("motion output", n, x.len())?;
    let steps = check_method(cfg, s.method, s.guidance)?;
    if s.guidance != 1.0 && ws.plan.slots < 2 {
        return Err(Error::Request { field: "guidance", reason: "the workspace was planned without guidance" });
    }
    if let Some(k) = &s.known {
        check_len("known motion", n, k.x0.len())?;
        check_len("known mask", n, k.mask.len())?;
        check_bounded("known motion", k.x0, MAX_KNOWN)?;
    }
    Ok(steps)
}

/// Run the sampler: `x` `[frames, channels]` receives the generated x₀ (normalised channels).
/// A conditioned model needs `set_context` (and `set_null_context` when guided) first; a
/// guided run evaluates the conditional and the null pass as one batch of two.
pub fn sample(
    unet: &UNet,
    cx: &dyn Compute,
    ws: &mut Workspace,
    frames: usize,
    s: &Sampling,
    noise: &mut dyn NoiseSource,
    x: &mut [f32],
    trace: &mut dyn Trace,
) -> Result<(), Error> {
    let steps = check_request(unet, ws, frames, s, x)?;
    let cfg = &unet.config;
    let sched = Schedule::from_config(cfg);
    let total = cfg.diffusion.steps;
    let prediction = cfg.diffusion.prediction;
    let n = frames * cfg.channels;
    let guided = s.guidance != 1.0;
    let batch = if guided { 2 } else { 1 };
    let t_at = |i: usize| -> Option<u32> {
        if i >= steps {
            return None;
        }
        Some(match s.method {
            Method::Ddpm => total - 1 - i as u32,
            Method::Ddim { steps, spacing, .. } => timestep(spacing, i as u32, steps, total),
        })
    };
    // the sampler region: the batch input [batch, n], the batch output [batch, n], a noise draw
    let draw_at = 2 * batch * n;

    noise.fill_normal(x);
    if let Some(k) = &s.known {
        let (_, smp) = ws.split();
        let z = &mut smp[draw_at..draw_at + n];
        noise.fill_normal_where(z, k.mask);
        replace_known(x, k, z, sched.alpha_bar(t_at(0)));
    }
    trace.step(0, t_at(0), x);

    for i in 0..steps {
        let t = t_at(i).expect("i < steps");
        let prev = t_at(i + 1);
        network_output(unet, cx, ws, x, frames, t, s.guidance)?;
        let (_, smp) = ws.split();
        let (_, rest) = smp.split_at_mut(batch * n);
        let (out, rest) = rest.split_at_mut(batch * n);
        let out = &out[..n];
        let z = &mut rest[..n];
        match s.method {
            // σ = 0: the draw is multiplied by zero; only the stream's position matters
            Method::Ddim { eta: 0.0, .. } => noise.skip_normal(z),
            _ => noise.fill_normal(z),
        }
        let a_p = sched.alpha_bar(prev);
        step(s.method, prediction, &sched, t, a_p, x, out, z);
        if let Some(k) = &s.known {
            // only the known values read this draw
            noise.fill_normal_where(z, k.mask);
            replace_known(x, k, z, a_p);
        }
        if x.iter().any(|v| !v.is_finite()) {
            return Err(Error::Diverged { step: i, t });
        }
        trace.step(i + 1, prev, x);
    }
    Ok(())
}

/// The network's output for `x` at `t` into the sampler region's output (its first `n`
/// values), guided: u + w·(c − u) (the same mix of ε̂ and of x̂₀, each being affine in the
/// output), the conditional and the null pass as one batch of two.
fn network_output(
    unet: &UNet,
    cx: &dyn Compute,
    ws: &mut Workspace,
    x: &[f32],
    frames: usize,
    t: u32,
    guidance: f32,
) -> Result<(), Error> {
    let n = x.len();
    let guided = guidance != 1.0;
    let batch = if guided { 2 } else { 1 };
    let (parts, smp) = ws.split();
    let (input, rest) = smp.split_at_mut(batch * n);
    let out = &mut rest[..batch * n];
    let items = [Item { t, slot: 0 }, Item { t, slot: 1 }];
    let input: &[f32] = if guided {
        input[..n].copy_from_slice(x);
        input[n..].copy_from_slice(x);
        input
    } else {
        x
    };
    unet.forward(cx, parts, input, frames, &items[..batch], out, &mut NoProbe)?;
    if guided {
        let (c, u) = out.split_at_mut(n);
        c.iter_mut().zip(u.iter()).for_each(|(c, u)| *c = u + guidance * (*c - u));
    }
    Ok(())
}

/// One step of `method` from timestep `t` to the one whose ᾱ is `a_p`: `x` from the network's
/// `out` and the draw `z`.
// the step's inputs are the sampler loop's own, handed in one by one
#[allow(clippy::too_many_arguments)]
fn step(
    method: Method,
    prediction: Prediction,
    sched: &Schedule,
    t: u32,
    a_p: f64,
    x: &mut [f32],
    out: &[f32],
    z: &[f32],
) {
    let a_t = sched.alpha_bar(Some(t));
    let (sa_t, s1a_t) = (libm::sqrt(a_t), libm::sqrt(1.0 - a_t));
    match method {
        Method::Ddim { eta, .. } => {
            let sigma = eta as f64 * libm::sqrt((1.0 - a_p) / (1.0 - a_t)) * libm::sqrt(1.0 - a_t / a_p);
            let dir = libm::sqrt((1.0 - a_p - sigma * sigma).max(0.0));
            let sa_p = libm::sqrt(a_p);
            for ((xv, &o), &zv) in x.iter_mut().zip(out.iter()).zip(z.iter()) {
                let (x0, e) = x0_and_eps(prediction, o, *xv, sa_t, s1a_t);
                *xv = (sa_p * x0 + dir * e + sigma * zv as f64) as f32;
            }
        }
        Method::Ddpm => {
            let beta = sched.beta(t);
            let c0 = beta * libm::sqrt(a_p) / (1.0 - a_t);
            let ct = (1.0 - a_p) * libm::sqrt(1.0 - beta) / (1.0 - a_t);
            let sd = libm::sqrt(beta * (1.0 - a_p) / (1.0 - a_t));
            for ((xv, &o), &zv) in x.iter_mut().zip(out.iter()).zip(z.iter()) {
                let (x0, _) = x0_and_eps(prediction, o, *xv, sa_t, s1a_t);
                *xv = (c0 * x0 + ct * *xv as f64 + sd * zv as f64) as f32;
            }
        }
    }
}

/// x ← √ᾱ·x₀ + √(1−ᾱ)·z where the mask is set (exactly x₀ when ᾱ = 1).
fn replace_known(x: &mut [f32], k: &Known, z: &[f32], alpha_bar: f64) {
    let (a, b) = (libm::sqrt(alpha_bar), libm::sqrt(1.0 - alpha_bar));
    for i in 0..x.len() {
        if k.mask[i] {
            x[i] = (a * k.x0[i] as f64 + b * z[i] as f64) as f32;
        }
    }
}
