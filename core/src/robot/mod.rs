//! Robots: a kinematic tree (URDF's model), forward kinematics, and the per-frame inverse
//! kinematics a retargeter runs. The runtime reads the robot files and maps a motion's joints
//! to bodies (`runtime/src/robot/`); the numbers live here so firmware can run them too.

pub mod ik;
pub mod kinematics;
pub mod transform;

pub use ik::{solve, Options, Report, Target, Work};
pub use kinematics::{forward, Body, JointKind, MAX_DEPTH};
pub use transform::Transform;
