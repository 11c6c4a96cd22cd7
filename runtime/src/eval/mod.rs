//! What `mofusion eval` measures: per motion, kinematic plausibility, foot contacts and the
//! motion's signature ([`kinematics`], [`contacts`], [`signature`]); for
//! sets of motions against a reference set, FID_k/FID_g, Diversity and Multimodality on
//! AIST++'s kinetic and geometric features ([`features`], [`sets`]); against music, the
//! Beat Alignment Score in its two published variants ([`beats`]). Each has a Python reference
//! in `export/python/` written from the published definitions; `tests/tests/eval.rs` holds the
//! two together.

pub mod beats;
pub mod contacts;
pub mod features;
mod kinematics;
mod rig;
pub mod sets;
pub mod signature;

pub use kinematics::{kinematics, Kinematics};
pub use rig::Rig;
pub use signature::Signature;
