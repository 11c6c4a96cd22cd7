//! BVH motion files: reading (any channel order, forward kinematics, unit and frame-rate
//! conversion) and writing (rotations solved from joint positions).
//!
//! A joint's local transform is a translation (its position channels when it has them, else
//! its OFFSET) followed by the rotations in the order its CHANNELS list them (R = R₁·R₂·R₃
//! on column vectors, degrees). World: p_j = G_parent·t_j + p_parent, G_j = G_parent·R_j —
//! the convention of `export/python/mofusion_ref/bvh.py`, which the tests hold this to.

mod fk;
mod parse;
pub mod rotation;
pub mod solve;
mod text;

pub use fk::{positions, select, to_metres, Units};
pub use parse::parse;
pub use solve::{solve, Solved};
pub use text::to_text;

use std::fmt;

/// One channel of a joint: a position or rotation about axis 0 (X), 1 (Y), 2 (Z).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Channel {
    Position(usize),
    Rotation(usize),
}

impl Channel {
    pub fn name(self) -> String {
        match self {
            Channel::Position(a) => format!("{}position", ["X", "Y", "Z"][a]),
            Channel::Rotation(a) => format!("{}rotation", ["X", "Y", "Z"][a]),
        }
    }
}

/// A BVH file in memory: the hierarchy (joints in file order, parents before children) and
/// the motion, `frames × Σ channels` values, in the file's units and degrees.
#[derive(Clone, Debug, PartialEq)]
pub struct Bvh {
    pub names: Vec<String>,
    /// −1 for the root.
    pub parents: Vec<i64>,
    pub offsets: Vec<[f64; 3]>,
    pub channels: Vec<Vec<Channel>>,
    /// Per joint, the OFFSET of its End Site (leaf joints only).
    pub end_sites: Vec<Option<[f64; 3]>>,
    pub frame_time: f64,
    pub frames: usize,
    pub motion: Vec<f64>,
}

impl Bvh {
    pub fn width(&self) -> usize {
        self.channels.iter().map(Vec::len).sum()
    }
    pub fn fps(&self) -> f64 {
        1.0 / self.frame_time
    }
}

/// Most joints and values a BVH may declare (a crafted file cannot ask for more memory).
pub const MAX_JOINTS: usize = 1024;
pub const MAX_VALUES: usize = 200_000_000;

#[derive(Clone, Debug, PartialEq)]
pub enum BvhError {
    /// Not a BVH, or a token where another was expected.
    Syntax(String),
    /// A CHANNELS list this reader cannot use (unknown name, repeated axis, over 6).
    Channels { joint: String, reason: String },
    /// Joints of the model's skeleton the file lacks.
    MissingJoints { missing: Vec<String>, file: Vec<String> },
    /// The MOTION section does not hold frames × channels numbers.
    Values { got: usize, frames: usize, width: usize },
    /// A size beyond [`MAX_JOINTS`]/[`MAX_VALUES`], or a frame time ≤ 0.
    Limit(String),
}

impl fmt::Display for BvhError {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        match self {
            BvhError::Syntax(s) => write!(f, "not a readable BVH: {s}"),
            BvhError::Channels { joint, reason } => write!(f, "joint {joint}: channel order not readable: {reason}"),
            BvhError::MissingJoints { missing, file } => write!(
                f,
                "the BVH's joints do not match the model's skeleton: missing {} (the file has {})",
                missing.join(", "),
                file.join(", ")
            ),
            BvhError::Values { got, frames, width } => {
                write!(f, "MOTION holds {got} numbers, expected {frames} frames × {width} channels")
            }
            BvhError::Limit(s) => write!(f, "{s}"),
        }
    }
}

impl std::error::Error for BvhError {}
