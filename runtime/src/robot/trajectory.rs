//! A robot trajectory: per control frame the root pose (position, unit quaternion `w x y z`)
//! and the joint angles, and how it is written (`.csv`, `.npy`, `.json`; columns named).
//!
//! Columns: `time_s`, `root_x root_y root_z` (m), `root_qw root_qx root_qy root_qz`, then each
//! moving joint by name in the robot file's order (rad or m), then `contact_BODY` per mapped
//! foot (1 planted, 0 not). With `qpos` only the root and the joints are written: MuJoCo's
//! `qpos` of a robot with a free base and its joints in the same order (the MJCF of G1 lists
//! them as its URDF does).

use super::description::Robot;
use mofusion_core::robot::kinematics::forward;
use mofusion_core::robot::transform::Vec3;
use mofusion_core::robot::transform::{from_quaternion, quaternion};
use mofusion_core::robot::Transform;
use std::path::Path;

#[derive(Clone, Debug, PartialEq)]
pub struct Trajectory {
    pub robot: String,
    pub rate: f64,
    /// The human → robot scale used.
    pub scale: f64,
    pub joint_names: Vec<String>,
    pub frames: usize,
    /// `[frames]` of `x y z qw qx qy qz`
    pub root: Vec<[f64; 7]>,
    /// `[frames, joints]`
    pub q: Vec<f64>,
    /// Per frame: the targets' root-mean-square miss (m).
    pub rms: Vec<f64>,
    /// The mapped feet's bodies, and per frame whether each was planted (`[frames, feet]`).
    pub feet: Vec<String>,
    pub planted: Vec<bool>,
    /// The IK's targets: each one's body and point, and per frame each one's position and
    /// weight (`[frames, targets]`) — what a peer solver is given to compare on.
    pub target_points: Vec<(String, Vec3)>,
    pub targets: Vec<(Vec3, f64)>,
}

impl Trajectory {
    pub fn new(robot: &Robot, rate: f64, scale: f64, feet: Vec<String>) -> Trajectory {
        Trajectory {
            robot: robot.name.clone(),
            rate,
            scale,
            joint_names: robot.joints.iter().map(|j| j.name.clone()).collect(),
            frames: 0,
            root: Vec::new(),
            q: Vec::new(),
            rms: Vec::new(),
            feet,
            planted: Vec::new(),
            target_points: Vec::new(),
            targets: Vec::new(),
        }
    }

    pub fn push(&mut self, root: &Transform, q: &[f64], rms: f64, planted: &[bool]) {
        let w = quaternion(&root.r);
        self.root.push([root.t[0], root.t[1], root.t[2], w[0], w[1], w[2], w[3]]);
        self.q.extend_from_slice(q);
        self.rms.push(rms);
        self.planted.extend_from_slice(planted);
        self.frames += 1;
    }

    /// The joint angles of frame `f`.
    pub fn joints(&self, f: usize) -> &[f64] {
        let n = self.joint_names.len();
        &self.q[f * n..(f + 1) * n]
    }

    /// The targets as JSON: `rate_hz`, `bodies`, `points` (m, in each body's frame) and per
    /// frame `positions` (m, world) and `weights`.
    pub fn write_targets(&self, path: &Path) -> Result<(), String> {
        let k = self.target_points.len();
        let frames: Vec<serde_json::Value> = (0..self.frames)
            .map(|f| {
                let row = &self.targets[f * k..(f + 1) * k];
                serde_json::json!({
                    "positions": row.iter().map(|(p, _)| p.to_vec()).collect::<Vec<_>>(),
                    "weights": row.iter().map(|(_, w)| *w).collect::<Vec<_>>(),
                })
            })
            .collect();
        let v = serde_json::json!({
            "robot": self.robot, "rate_hz": self.rate,
            "bodies": self.target_points.iter().map(|(b, _)| b.clone()).collect::<Vec<_>>(),
            "points": self.target_points.iter().map(|(_, p)| p.to_vec()).collect::<Vec<_>>(),
            "frames": frames,
        });
        let bytes = serde_json::to_vec(&v).map_err(|e| e.to_string())?;
        crate::io::atomic::write_atomic(path, &bytes).map_err(|e| format!("{}: {e}", path.display()))
    }

    /// Every body's origin per frame, `[frames, bodies, 3]`, in the model's frame (y up, as
    /// the renderer and viewer draw motions): the robot as a stick figure of its links.
    pub fn body_positions(&self, robot: &Robot) -> Vec<f32> {
        let mut poses = vec![Transform::IDENTITY; robot.bodies.len()];
        let mut out = Vec::with_capacity(self.frames * robot.bodies.len() * 3);
        for f in 0..self.frames {
            let r = self.root[f];
            let root = Transform { r: from_quaternion(&[r[3], r[4], r[5], r[6]]), t: [r[0], r[1], r[2]] };
            forward(&robot.bodies, &root, self.joints(f), &mut poses).expect("a trajectory of this robot");
            for p in &poses {
                out.extend([p.t[1] as f32, p.t[2] as f32, p.t[0] as f32]);
            }
        }
        out
    }

    pub fn columns(&self, qpos: bool) -> Vec<String> {
        let root = ["root_x", "root_y", "root_z", "root_qw", "root_qx", "root_qy", "root_qz"];
        let time = if qpos { None } else { Some("time_s") };
        let contacts = self.feet.iter().filter(|_| !qpos).map(|f| format!("contact_{f}"));
        time.into_iter()
            .chain(root)
            .map(str::to_string)
            .chain(self.joint_names.iter().cloned())
            .chain(contacts)
            .collect()
    }

    pub fn row(&self, f: usize, qpos: bool) -> Vec<f64> {
        let time = if qpos { None } else { Some(f as f64 / self.rate) };
        let k = self.feet.len();
        let contacts = self.planted[f * k..(f + 1) * k].iter().filter(|_| !qpos).map(|&p| if p { 1.0 } else { 0.0 });
        time.into_iter()
            .chain(self.root[f].iter().copied())
            .chain(self.joints(f).iter().copied())
            .chain(contacts)
            .collect()
    }

    /// Write to `path` by its extension: `.csv` (a header of column names), `.npy` (float32
    /// `[frames, columns]`; the names in the `.json`/`.csv` forms and `docs/ROBOTS.md`) or
    /// `.json` (`robot`, `rate_hz`, `scale`, `columns`, `frames`). Atomic, as every output.
    pub fn write(&self, path: &Path, qpos: bool) -> Result<(), String> {
        let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
        let columns = self.columns(qpos);
        let bytes = match ext.as_str() {
            "csv" => {
                let mut s = columns.join(",");
                s.push('\n');
                for f in 0..self.frames {
                    let row: Vec<String> = self.row(f, qpos).iter().map(|v| format!("{v:.6}")).collect();
                    s.push_str(&row.join(","));
                    s.push('\n');
                }
                s.into_bytes()
            }
            "npy" => {
                let values: Vec<f32> = (0..self.frames).flat_map(|f| self.row(f, qpos)).map(|v| v as f32).collect();
                crate::io::npy::encode(&[self.frames, columns.len()], &values)
            }
            "json" => {
                let frames: Vec<Vec<f64>> = (0..self.frames).map(|f| self.row(f, qpos)).collect();
                let v = serde_json::json!({
                    "robot": self.robot, "rate_hz": self.rate, "scale": self.scale, "columns": columns, "frames": frames,
                });
                serde_json::to_vec(&v).map_err(|e| e.to_string())?
            }
            other => {
                return Err(format!(
                    "{}: a trajectory is written as .csv, .npy or .json, not `.{other}`",
                    path.display()
                ))
            }
        };
        crate::io::atomic::write_atomic(path, &bytes).map_err(|e| format!("{}: {e}", path.display()))
    }
}
