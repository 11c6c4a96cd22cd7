//! Robots: read a robot's description (URDF), map the model's joints to its bodies, and
//! retarget a motion to its joint angles and root pose at a control rate.
//!
//! The kinematics and the per-frame solver are the core's (`mofusion_core::robot`); this module
//! reads files, builds the targets of each frame from a motion and writes trajectories.
//! `docs/ROBOTS.md` documents the mapping file and the method.

pub mod mapping;
pub mod mjcf;
pub mod retarget;
pub mod stream;
pub mod trajectory;
pub mod urdf;

pub use mapping::Mapping;
pub use retarget::{planted, retarget, Options as RetargetOptions, Retargeter};
pub use stream::RobotStream;
pub use trajectory::Trajectory;

use mofusion_core::robot::Body;
use std::fmt;
use std::path::Path;

/// The most links (and joints) a robot file may declare.
pub const MAX_LINKS: usize = 1024;
/// The largest robot or mapping file read (G1's URDF is 34 KB).
pub const MAX_FILE_BYTES: u64 = 16 << 20;

/// A robot's kinematic tree: bodies in topological order (body 0 the base) and its moving
/// joints in the file's order (the order of `q`, MuJoCo's and ROS's).
#[derive(Clone, Debug)]
pub struct Robot {
    pub name: String,
    pub bodies: Vec<Body>,
    pub body_names: Vec<String>,
    pub joints: Vec<Joint>,
}

/// A moving joint: its body and its limits (rad or m; rad/s or m/s).
#[derive(Clone, Debug, PartialEq)]
pub struct Joint {
    pub name: String,
    pub body: usize,
    pub lower: f64,
    pub upper: f64,
    pub velocity: f64,
}

/// The robots built into the binary: (short name, URDF text). Unitree's descriptions, BSD
/// 3-Clause (`robots/*/LICENSE`).
pub const BUILT_IN: [(&str, &str); 2] = [
    ("g1", include_str!("../../../robots/unitree_g1/g1_29dof_rev_1_0.urdf")),
    ("h1", include_str!("../../../robots/unitree_h1/h1.urdf")),
];

impl Robot {
    /// A built-in robot by short name (`g1`, `h1`), a URDF file, or an MJCF file (`.xml`).
    pub fn open(name_or_path: &str) -> Result<Robot, RobotError> {
        match BUILT_IN.iter().find(|(n, _)| *n == name_or_path) {
            Some((n, text)) => urdf::parse(text).map_err(|e| RobotError::new(format!("built-in robot {n}: {}", e.0))),
            None => Robot::read(Path::new(name_or_path)),
        }
    }

    /// Read a URDF file, or an MJCF one (`.xml` with `<mujoco>`): at most [`MAX_FILE_BYTES`], a
    /// regular file.
    pub fn read(path: &Path) -> Result<Robot, RobotError> {
        let bytes = crate::read::read_capped(path, MAX_FILE_BYTES)
            .map_err(|e| RobotError::new(format!("cannot read {}: {e}", path.display())))?;
        let text =
            String::from_utf8(bytes).map_err(|_| RobotError::new(format!("{}: not UTF-8 text", path.display())))?;
        let mjcf = path.extension().is_some_and(|e| e.eq_ignore_ascii_case("xml")) && text.contains("<mujoco");
        let parsed = if mjcf { mjcf::parse(&text) } else { urdf::parse(&text) };
        parsed.map_err(|e| RobotError::new(format!("{}: {}", path.display(), e.0)))
    }

    /// The body named `name`.
    pub fn body(&self, name: &str) -> Option<usize> {
        self.body_names.iter().position(|b| b == name)
    }
}

/// A robot file, a mapping file or a retargeting request that cannot be used, and why.
#[derive(Clone, Debug, PartialEq)]
pub struct RobotError(pub String);

impl RobotError {
    pub fn new(reason: String) -> RobotError {
        RobotError(reason)
    }
}

impl fmt::Display for RobotError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.0)
    }
}

impl std::error::Error for RobotError {}
