//! Turning a denoiser into motion: the schedule, the timesteps, the noise, and the DDPM and
//! DDIM samplers with guidance and editing masks.

pub mod prediction;
pub mod rng;
pub mod sampler;
pub mod schedule;
pub mod timesteps;

pub use rng::{NoiseSource, Rng};
pub use sampler::{check_method, sample, Known, Method, NoTrace, Sampling, Trace};
pub use schedule::Schedule;
pub use timesteps::Spacing;
