//! Robots: read a robot's description (URDF), map the model's joints to its bodies, and
//! retarget a motion to its joint angles and root pose at a control rate.
//!
//! The kinematics and the per-frame solver are the core's (`mofusion_core::robot`); this module
//! reads files, builds the targets of each frame from a motion and writes trajectories.
//! `docs/ROBOTS.md` documents the mapping file and the method.

pub mod description;
pub mod files;
pub mod mapping;
pub mod mjcf;
pub mod retarget;
pub mod stream;
pub mod trajectory;
pub mod urdf;

pub use description::{Joint, Robot, RobotError, MAX_FILE_BYTES, MAX_LINKS};
pub use files::BUILT_IN;
pub use mapping::Mapping;
pub use retarget::{planted, retarget, Options as RetargetOptions, Retargeter};
pub use stream::RobotStream;
pub use trajectory::Trajectory;
