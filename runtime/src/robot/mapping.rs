//! The mapping file: which point of which robot body follows which of the model's joints,
//! which bodies are the feet, and how the human is scaled to the robot. JSON, documented in
//! `docs/ROBOTS.md`; the files for Unitree G1 and H1 ship in `robots/` and are built in.

use super::description::{Robot, RobotError};
use crate::model::config::Skeleton;
use mofusion_core::robot::transform::Vec3;
use serde::Deserialize;

/// The mappings built into the binary, by the URDF `<robot name>` they are for.
pub const BUILT_IN: [(&str, &str); 2] = [
    ("g1_29dof_rev_1_0", include_str!("../../../robots/unitree_g1/g1.map.json")),
    ("h1_description", include_str!("../../../robots/unitree_h1/h1.map.json")),
];

/// The largest number of targets or feet a mapping may list.
pub const MAX_TARGETS: usize = 256;

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Mapping {
    /// The URDF `<robot name>` this mapping is written for.
    pub robot: String,
    /// Points on bodies that follow the model's joints.
    pub targets: Vec<TargetSpec>,
    /// The feet: held flat on the floor and still while their joints are in contact.
    pub feet: Vec<FootSpec>,
    /// Human → robot size: the robot's leg over the human's, measured along these pairs of
    /// (model joint, robot body) from hip to ankle in the rest poses.
    pub leg: Vec<(String, String)>,
    /// A fixed scale instead of the leg's ratio.
    #[serde(default)]
    pub scale: Option<f64>,
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TargetSpec {
    pub body: String,
    pub joint: String,
    /// The point in the body's frame (m); its origin when absent.
    #[serde(default)]
    pub point: Vec3,
    #[serde(default = "one")]
    pub weight: f64,
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FootSpec {
    pub body: String,
    /// The model's ankle and toe joints: where the foot is and which way it points.
    pub ankle: String,
    pub toe: String,
    /// The sole's corners: on the floor and still while their contact joint is planted (the
    /// heel's with the ankle, the ball's with the toe, so a foot can roll), never below it.
    pub sole: Vec<CornerSpec>,
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CornerSpec {
    /// In the body's frame (m).
    pub point: Vec3,
    /// The model's joint whose contact plants it.
    pub contact: String,
}

fn one() -> f64 {
    1.0
}

/// A mapping with every name turned into an index.
#[derive(Clone, Debug)]
pub struct Bound {
    /// (body, point, model joint, weight)
    pub targets: Vec<(usize, Vec3, usize, f64)>,
    pub feet: Vec<Foot>,
    pub leg: Vec<(usize, usize)>,
    pub scale: Option<f64>,
}

#[derive(Clone, Debug)]
pub struct Foot {
    pub body: usize,
    pub ankle: usize,
    pub toe: usize,
    /// (point, contact joint)
    pub sole: Vec<(Vec3, usize)>,
}

impl Mapping {
    pub fn parse(text: &str) -> Result<Mapping, RobotError> {
        serde_json::from_str(text).map_err(|e| RobotError::new(format!("mapping file: {e}")))
    }

    /// Read a mapping file (at most 16 MB).
    pub fn read(path: &std::path::Path) -> Result<Mapping, RobotError> {
        let bytes = crate::read::read_capped(path, super::description::MAX_FILE_BYTES)
            .map_err(|e| RobotError::new(format!("cannot read {}: {e}", path.display())))?;
        let text =
            String::from_utf8(bytes).map_err(|_| RobotError::new(format!("{}: not UTF-8 text", path.display())))?;
        Mapping::parse(&text).map_err(|e| RobotError::new(format!("{}: {}", path.display(), e.0)))
    }

    /// The built-in mapping for `robot`, if there is one.
    pub fn built_in(robot: &Robot) -> Option<Mapping> {
        BUILT_IN
            .iter()
            .find(|(name, _)| *name == robot.name)
            .map(|(_, text)| Mapping::parse(text).expect("a built-in mapping parses"))
    }

    /// Resolve every name against `robot` and `skeleton`; the error names the first that is
    /// not there or the first value out of range.
    pub fn bind(&self, robot: &Robot, skeleton: &Skeleton) -> Result<Bound, RobotError> {
        if self.robot != robot.name {
            return Err(RobotError::new(format!(
                "the mapping is for robot `{}`, the robot file is `{}`",
                self.robot, robot.name
            )));
        }
        if self.targets.is_empty() || self.targets.len() > MAX_TARGETS || self.feet.len() > MAX_TARGETS {
            return Err(RobotError::new(format!(
                "a mapping has 1..={MAX_TARGETS} targets and at most {MAX_TARGETS} feet"
            )));
        }
        let body = |n: &str| {
            robot.body(n).ok_or_else(|| RobotError::new(format!("mapping: robot `{}` has no body `{n}`", robot.name)))
        };
        let joint = |n: &str| {
            skeleton
                .names
                .iter()
                .position(|j| j == n)
                .ok_or_else(|| RobotError::new(format!("mapping: the model's skeleton has no joint `{n}`")))
        };
        let point = |p: &Vec3, what: &str| {
            if p.iter().all(|v| v.is_finite() && v.abs() <= 10.0) {
                Ok(*p)
            } else {
                Err(RobotError::new(format!("mapping: {what} point {p:?} must be finite and within 10 m")))
            }
        };
        let mut targets = Vec::with_capacity(self.targets.len());
        for t in &self.targets {
            if !(t.weight.is_finite() && (0.0..=1e6).contains(&t.weight)) {
                return Err(RobotError::new(format!(
                    "mapping: target `{}` weight {} must be in 0..=1e6",
                    t.body, t.weight
                )));
            }
            targets.push((body(&t.body)?, point(&t.point, &t.body)?, joint(&t.joint)?, t.weight));
        }
        let mut feet = Vec::with_capacity(self.feet.len());
        for f in &self.feet {
            if f.sole.is_empty() || f.sole.len() > 16 {
                return Err(RobotError::new(format!("mapping: foot `{}` needs 1..=16 sole corners", f.body)));
            }
            let sole = f
                .sole
                .iter()
                .map(|c| Ok((point(&c.point, &f.body)?, joint(&c.contact)?)))
                .collect::<Result<_, RobotError>>()?;
            feet.push(Foot { body: body(&f.body)?, ankle: joint(&f.ankle)?, toe: joint(&f.toe)?, sole });
        }
        if self.leg.len() < 2 || self.leg.len() > 16 {
            return Err(RobotError::new(
                "mapping: `leg` lists 2..=16 (model joint, robot body) pairs from hip to ankle".into(),
            ));
        }
        let leg = self.leg.iter().map(|(j, b)| Ok((joint(j)?, body(b)?))).collect::<Result<_, RobotError>>()?;
        if let Some(s) = self.scale {
            if !(s.is_finite() && (0.01..=100.0).contains(&s)) {
                return Err(RobotError::new(format!("mapping: scale {s} must be in 0.01..=100")));
            }
        }
        Ok(Bound { targets, feet, leg, scale: self.scale })
    }
}
