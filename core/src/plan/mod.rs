//! The memory plan: exactly how many `f32` one denoiser needs for (config, frames, tokens,
//! batch), and the [`Workspace`] that carves a caller's buffer into the regions the U-Net
//! uses.

mod build;
mod regions;
mod workspace;

pub use crate::unet::layout::MAX_BLOCKS;
pub use regions::Plan;
pub(crate) use workspace::Parts;
pub use workspace::Workspace;
