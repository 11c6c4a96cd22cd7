//! Retargeting: a motion of the model's joints → a robot's root pose and joint angles, frame by
//! frame.
//!
//! 1. **Frames and size.** The model's motion is y-up, facing +z; a robot's is z-up, facing +x
//!    (ROS's convention): `(x, y, z)_robot = (z, x, y)_model`. Positions are scaled by the
//!    robot's leg over the human's (rest poses, along the mapping's `leg`), and lifted so that
//!    a planted human ankle lands at the height of the robot's planted ankle.
//! 2. **Targets.** Each mapped body point follows its joint's scaled position. Each foot is kept
//!    flat, its sole's corners placed about the ankle target and turned to the human foot's
//!    heading; while the foot is planted its corners are on the floor (z = 0) and weigh more.
//! 3. **Solve.** The core's damped Gauss–Newton IK (`mofusion_core::robot::ik`), warm-started
//!    from the last frame, with each joint bounded by its position limits and by what its
//!    velocity limit allows in one control period; the root is a free 6-DoF pose.

use super::description::{Robot, RobotError};
use super::mapping::{Bound, Mapping};
use super::trajectory::Trajectory;
use crate::model::config::Skeleton;
use mofusion_core::robot::ik::{solve, Options as IkOptions, Report, Target, Work};
use mofusion_core::robot::kinematics::{forward, point_world};
use mofusion_core::robot::transform::{
    add, heading, mat_mul, mat_vec, norm, rot_axis, scale, sub, yaw, Transform, Vec3,
};

/// Weight of a planted foot's sole corners, and of a swinging foot's.
const PLANTED_WEIGHT: f64 = 150.0;
const SWING_WEIGHT: f64 = 0.5;
/// Gauss–Newton steps for the first frame (from the rest pose) and for every later one (from
/// the last frame).
const FIRST_ITERATIONS: usize = 100;
const ITERATIONS: usize = 8;
/// How flat a foot lies (its ankle → toe's horizontal length over its length) from which its
/// direction gives the sole's heading in full, and below which not at all.
const FOOT_FLAT: f64 = 0.6;
const FOOT_DOWN: f64 = 0.3;
/// Height of the ankle above its planted height (m) from which a lifted sole takes the human
/// foot's whole pitch.
const PITCHED_ABOVE: f64 = 0.05;

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Options {
    /// Output frames per second (a robot's control rate).
    pub rate: f64,
}

impl Default for Options {
    fn default() -> Self {
        Options { rate: 50.0 }
    }
}

/// A retargeting in progress: the robot, its mapping, and the last frame's solution.
pub struct Retargeter {
    robot: Robot,
    map: Bound,
    scale: f64,
    /// The human ankle's planted height (m, model frame) and each robot foot's (m).
    human_planted: f64,
    robot_ankle: Vec<f64>,
    lower: Vec<f64>,
    upper: Vec<f64>,
    root: Transform,
    q: Vec<f64>,
    /// This frame's bounds and the last frame's joints (kept to allocate nothing per frame).
    lo: Vec<f64>,
    hi: Vec<f64>,
    previous: Vec<f64>,
    started: bool,
    poses: Vec<Transform>,
    normal: Vec<f64>,
    rhs: Vec<f64>,
    locked: Vec<bool>,
    targets: Vec<Target>,
    /// The placement tree: per node (the targets, then the feet's ankles) its joint, the node it
    /// hangs from and the robot's rest distance to it; `order` parents first.
    nodes: Vec<Node>,
    order: Vec<usize>,
    placed: Vec<Vec3>,
    /// Per foot and sole corner, while it stays planted: where it was put down.
    down: Vec<Vec<Option<Vec3>>>,
    /// Per foot, the heading its sole was last turned to (none before the first frame).
    foot_heading: Vec<Option<f64>>,
    /// Per foot, the elevation of the human's ankle → toe in the rest pose (rad, toe below
    /// positive): a flat foot's.
    rest_pitch: Vec<f64>,
}

#[derive(Clone, Copy, Debug)]
struct Node {
    joint: usize,
    parent: Option<(usize, f64)>,
}

impl Retargeter {
    /// `human_planted`: the height of the model's ankle joints when a foot is on the floor
    /// (m; a motion's own, see [`planted_ankle_height`]).
    pub fn new(
        robot: &Robot,
        mapping: &Mapping,
        skeleton: &Skeleton,
        human_planted: f64,
    ) -> Result<Retargeter, RobotError> {
        let map = mapping.bind(robot, skeleton)?;
        let n = robot.joints.len();
        let rest_q = vec![0.0; n];
        let mut rest = vec![Transform::IDENTITY; robot.bodies.len()];
        forward(&robot.bodies, &Transform::IDENTITY, &rest_q, &mut rest).map_err(|e| RobotError::new(e.to_string()))?;
        let scale = match map.scale {
            Some(s) => s,
            None => {
                let human = rest_positions(skeleton)?;
                let (mut h, mut r) = (0.0, 0.0);
                for w in map.leg.windows(2) {
                    h += norm(&sub(&human[w[1].0], &human[w[0].0]));
                    r += norm(&sub(&rest[w[1].1].t, &rest[w[0].1].t));
                }
                if !(h > 1e-3 && r > 1e-3) {
                    return Err(RobotError::new(format!(
                        "mapping: the leg measures {h} m on the model and {r} m on the robot; set `scale`"
                    )));
                }
                r / h
            }
        };
        let robot_ankle = map
            .feet
            .iter()
            .map(|f| {
                f.sole
                    .iter()
                    .map(|(p, _)| rest[f.body].t[2] - point_world(&rest, f.body, p)[2])
                    .fold(f64::MIN, f64::max)
            })
            .collect();
        let lower = robot.joints.iter().map(|j| j.lower).collect();
        let upper = robot.joints.iter().map(|j| j.upper).collect();
        let (nodes, order) = placement_tree(&map, skeleton, &rest);
        let down = map.feet.iter().map(|f| vec![None; f.sole.len()]).collect();
        let foot_heading = vec![None; map.feet.len()];
        // the rest pose's foot (a standing pose, the feet flat); level without rest offsets
        let rest_pitch = match rest_positions(skeleton) {
            Ok(h) => map
                .feet
                .iter()
                .map(|f| {
                    let d = sub(&h[f.toe], &h[f.ankle]);
                    elevation(&[d[2], d[0], d[1]])
                })
                .collect(),
            Err(_) => vec![0.0; map.feet.len()],
        };
        let target_count = map.targets.len() + map.feet.iter().map(|f| f.sole.len()).sum::<usize>();
        Ok(Retargeter {
            robot: robot.clone(),
            lo: vec![0.0; n],
            hi: vec![0.0; n],
            previous: vec![0.0; n],
            map,
            scale,
            human_planted,
            robot_ankle,
            lower,
            upper,
            root: Transform::IDENTITY,
            q: vec![0.0; n],
            started: false,
            poses: rest,
            normal: vec![0.0; (6 + n) * (6 + n)],
            rhs: vec![0.0; 6 + n],
            locked: vec![false; n],
            targets: Vec::with_capacity(target_count),
            placed: vec![[0.0; 3]; nodes.len()],
            nodes,
            order,
            down,
            foot_heading,
            rest_pitch,
        })
    }

    /// The model's ankle joints of the mapping's feet.
    pub fn ankles(&self) -> Vec<usize> {
        self.map.feet.iter().map(|f| f.ankle).collect()
    }

    /// Set the height of the model's ankles when planted (m), before the first frame.
    pub fn set_human_planted(&mut self, height: f64) {
        self.human_planted = height;
    }

    /// The human → robot scale in use.
    pub fn scale(&self) -> f64 {
        self.scale
    }

    /// A model-frame position (y up) → the robot's frame (z up), scaled and lifted.
    fn place(&self, p: [f32; 3]) -> Vec3 {
        let s = self.scale;
        let lift = self.robot_ankle.iter().sum::<f64>() / self.robot_ankle.len().max(1) as f64;
        [s * p[2] as f64, s * p[0] as f64, s * (p[1] as f64 - self.human_planted) + lift]
    }

    /// Retarget one frame: `human` `[J, 3]` model positions, `planted` `[J]` whether each model
    /// joint is in contact with the floor, `dt` the time since the last frame (s). Returns the root
    /// pose, the joint angles and how close the targets were reached.
    pub fn frame(
        &mut self,
        human: &[f32],
        planted: &[bool],
        dt: f64,
    ) -> Result<(Transform, &[f64], Report), RobotError> {
        self.set_targets(human, planted);
        let n = self.q.len();
        self.lo.copy_from_slice(&self.lower);
        self.hi.copy_from_slice(&self.upper);
        self.previous.copy_from_slice(&self.q);
        let facing = if self.started { 0.0 } else { self.facing(human) };
        let (lo, hi, previous) = (&mut self.lo, &mut self.hi, &self.previous);
        let iterations = if self.started {
            // what each joint may move in `dt`, a hair inside so that rounding never crosses it
            for (j, joint) in self.robot.joints.iter().enumerate() {
                let reach = joint.velocity * dt * (1.0 - 1e-9);
                lo[j] = lo[j].max(previous[j] - reach);
                hi[j] = hi[j].min(previous[j] + reach);
            }
            ITERATIONS
        } else {
            let pelvis = self.targets[0].position;
            self.root = Transform { r: yaw(facing), t: [pelvis[0], pelvis[1], pelvis[2] - self.targets[0].point[2]] };
            for j in 0..n {
                self.q[j] = 0.0f64.clamp(lo[j], hi[j]);
            }
            FIRST_ITERATIONS
        };
        let options = IkOptions { iterations, ..IkOptions::default() };
        let mut work =
            Work { poses: &mut self.poses, normal: &mut self.normal, rhs: &mut self.rhs, locked: &mut self.locked };
        let report = solve(
            &self.robot.bodies,
            &self.targets,
            lo,
            hi,
            previous,
            &mut self.root,
            &mut self.q,
            &options,
            &mut work,
        )
        .map_err(|e| RobotError::new(format!("retargeting: {e}")))?;
        self.started = true;
        Ok((self.root, &self.q, report))
    }

    /// The IK's targets of one frame: the scaled human's nodes at the robot's bone lengths,
    /// then each foot's sole corners, flat on the floor where planted (and kept where they were
    /// put down until the contact lifts), lifted with the ankle otherwise.
    fn set_targets(&mut self, human: &[f32], planted: &[bool]) {
        let at = |j: usize| [human[3 * j], human[3 * j + 1], human[3 * j + 2]];
        // the root node where the scaled human is; every other node its robot's rest distance
        // from its parent, in the direction of the human's bone
        for &i in &self.order {
            let node = self.nodes[i];
            self.placed[i] = match node.parent {
                None => self.place(at(node.joint)),
                Some((p, length)) => {
                    let d = sub(&self.place(at(node.joint)), &self.place(at(self.nodes[p].joint)));
                    let l = norm(&d);
                    let base = self.placed[p];
                    if l > 1e-9 {
                        add(&base, &scale(&d, length / l))
                    } else {
                        base
                    }
                }
            };
        }
        self.targets.clear();
        for (k, &(body, point, _, weight)) in self.map.targets.iter().enumerate() {
            self.targets.push(Target { body, point, position: self.placed[k], weight });
        }
        let first_foot = self.map.targets.len();
        let facing = self.facing(human);
        for (k, foot) in self.map.feet.iter().enumerate() {
            let ankle = self.placed[first_foot + k];
            let d = sub(&self.place(at(foot.toe)), &self.place(at(foot.ankle)));
            let turn = yaw(turn_foot(&mut self.foot_heading[k], d, facing));
            let lifted = [ankle[0], ankle[1], ankle[2].max(self.robot_ankle[k])];
            // a lifted sole pitched as the human's foot is (the swing's pointed toes): held flat
            // under a deeply bent knee, it is out of the ankle's reach, and the solver turns the
            // whole leg about its hip yaw to get it there. Pitched in proportion to the ankle's
            // height above its planted one, so that the sole levels as it comes down and the
            // ankle does not snap flat when the contact begins
            let above = ((ankle[2] - self.robot_ankle[k]) / PITCHED_ABOVE).clamp(0.0, 1.0);
            let pitch = above * (elevation(&d) - self.rest_pitch[k]);
            let swing = mat_mul(&turn, &rot_axis([0.0, 1.0, 0.0], pitch));
            for (c, &(p, contact)) in foot.sole.iter().enumerate() {
                let on = planted.get(contact).copied().unwrap_or(false);
                let flat = if on {
                    let turned = mat_vec(&turn, &[p[0], p[1], 0.0]);
                    [ankle[0] + turned[0], ankle[1] + turned[1], 0.0]
                } else {
                    let r = add(&lifted, &mat_vec(&swing, &p));
                    [r[0], r[1], r[2].max(0.0)]
                };
                // a planted corner stays where it was put down until its contact lifts
                let position = match (on, self.down[k][c]) {
                    (true, Some(down)) => down,
                    (true, None) => {
                        self.down[k][c] = Some(flat);
                        flat
                    }
                    (false, _) => {
                        self.down[k][c] = None;
                        flat
                    }
                };
                let weight = if on { PLANTED_WEIGHT } else { SWING_WEIGHT };
                self.targets.push(Target { body: foot.body, point: p, position, weight });
            }
        }
    }

    /// The human's facing (about +z, robot frame) from its hips: left hip − right hip, turned
    /// a quarter right. Taken from the mapping's first two targets after the root.
    fn facing(&self, human: &[f32]) -> f64 {
        let (l, r) = (self.map.targets.get(1).map(|t| t.2), self.map.targets.get(2).map(|t| t.2));
        match (l, r) {
            (Some(l), Some(r)) => {
                let at = |j: usize| [human[3 * j], human[3 * j + 1], human[3 * j + 2]];
                let d = sub(&self.place(at(l)), &self.place(at(r)));
                // forward = left × up
                heading(d[1], -d[0])
            }
            _ => 0.0,
        }
    }

    /// This frame's targets (after [`Retargeter::frame`]).
    pub fn targets(&self) -> &[Target] {
        &self.targets
    }

    /// The world position of every foot's sole corner in the last solution.
    pub fn soles(&self) -> Vec<Vec<Vec3>> {
        self.map
            .feet
            .iter()
            .map(|f| f.sole.iter().map(|(p, _)| point_world(&self.poses, f.body, p)).collect())
            .collect()
    }

    /// The world position of every target's body point in the last solution, and its target.
    pub fn reached(&self) -> Vec<(Vec3, Vec3)> {
        self.targets.iter().map(|t| (point_world(&self.poses, t.body, &t.point), t.position)).collect()
    }
}

/// The heading a foot's sole is turned to this frame, from the human's ankle → toe `d`: that
/// direction's heading as far as the foot lies flat enough to show one, else the foot's
/// `last` heading (the body's `facing` before the first). A foot pointing down (toe-off, a
/// kick's pointed toes) has a horizontal direction of a centimetre or two whose heading swings
/// through half a turn in a few frames, and a robot following it twists its leg at its hip
/// yaw's speed limit.
fn turn_foot(last: &mut Option<f64>, d: Vec3, facing: f64) -> f64 {
    let flat = norm(&[d[0], d[1], 0.0]) / norm(&d).max(1e-9);
    let seen = heading(d[0], d[1]);
    let w = ((flat - FOOT_DOWN) / (FOOT_FLAT - FOOT_DOWN)).clamp(0.0, 1.0);
    let h = match *last {
        Some(l) => l + w * wrap(seen - l),
        None if w > 0.0 => seen,
        None => facing,
    };
    *last = Some(h);
    h
}

/// How far `d` (robot frame, z up) points below the horizontal (rad).
fn elevation(d: &Vec3) -> f64 {
    (-d[2]).atan2(norm(&[d[0], d[1], 0.0]))
}

/// An angle difference in (−π, π].
fn wrap(a: f64) -> f64 {
    let t = core::f64::consts::TAU;
    let r = a - t * (a / t).round();
    if r <= -core::f64::consts::PI {
        r + t
    } else {
        r
    }
}

/// The placement tree of a mapping: its targets, then its feet's ankles (at their body's
/// origin), each hung from the nearest target up the model's skeleton, at the distance the two
/// points have on the robot at rest. Returns the nodes and an order that puts parents first.
fn placement_tree(map: &Bound, skeleton: &Skeleton, rest: &[Transform]) -> (Vec<Node>, Vec<usize>) {
    let mut points: Vec<(usize, Vec3, usize)> = map.targets.iter().map(|&(b, p, j, _)| (b, p, j)).collect();
    points.extend(map.feet.iter().map(|f| (f.body, [0.0; 3], f.ankle)));
    let parent_joint = |j: usize| skeleton.parents.get(j).copied().filter(|&p| p >= 0).map(|p| p as usize);
    let depth = |mut j: usize| {
        let mut d = 0;
        while let Some(p) = parent_joint(j) {
            j = p;
            d += 1;
            if d > skeleton.parents.len() {
                break;
            }
        }
        d
    };
    let nodes: Vec<Node> = points
        .iter()
        .map(|&(body, point, joint)| {
            let mut up = parent_joint(joint);
            let mut guard = 0;
            while let Some(j) = up {
                // the first target on this joint (a node never hangs from a foot)
                if let Some(p) = map.targets.iter().position(|t| t.2 == j) {
                    let here = point_world(rest, body, &point);
                    let there = point_world(rest, map.targets[p].0, &map.targets[p].1);
                    return Node { joint, parent: Some((p, norm(&sub(&here, &there)))) };
                }
                up = parent_joint(j);
                guard += 1;
                if guard > skeleton.parents.len() {
                    break;
                }
            }
            Node { joint, parent: None }
        })
        .collect();
    let mut order: Vec<usize> = (0..nodes.len()).collect();
    order.sort_by_key(|&i| (depth(nodes[i].joint), i));
    (nodes, order)
}

/// Each joint's rest position (m, model frame) from the skeleton's offsets.
fn rest_positions(skeleton: &Skeleton) -> Result<Vec<Vec3>, RobotError> {
    if skeleton.offsets.len() != skeleton.parents.len() {
        return Err(RobotError::new("the model's skeleton has no rest offsets; set `scale` in the mapping".into()));
    }
    let mut out: Vec<Vec3> = Vec::with_capacity(skeleton.offsets.len());
    for (j, o) in skeleton.offsets.iter().enumerate() {
        let base = match skeleton.parents[j] {
            p if p >= 0 && (p as usize) < j => out[p as usize],
            _ => [0.0; 3],
        };
        out.push([base[0] + o[0], base[1] + o[1], base[2] + o[2]]);
    }
    Ok(out)
}

/// The height of a motion's ankles when planted: the mean over the mapping's feet of their
/// ankle joint's low (2nd percentile) height, as `mofusion eval` finds planted heights.
pub fn planted_ankle_height(positions: &[f32], joints: usize, ankles: &[usize]) -> f64 {
    let h = crate::eval::contacts::planted_heights(&[positions], joints, ankles);
    if h.is_empty() {
        0.0
    } else {
        h.iter().sum::<f64>() / h.len() as f64
    }
}

/// Retarget a whole motion: `positions` `[frames, J, 3]` at `fps`, `planted` per frame and per
/// model joint (`[frames, J]`, from the model's contacts or detected), resampled to
/// `options.rate`.
pub fn retarget(
    robot: &Robot,
    mapping: &Mapping,
    skeleton: &Skeleton,
    positions: &[f32],
    fps: f64,
    planted: &[bool],
    options: &Options,
) -> Result<Trajectory, RobotError> {
    let joints = skeleton.names.len();
    let frames = positions.len() / (3 * joints).max(1);
    if frames == 0 || positions.len() != frames * joints * 3 || planted.len() != frames * joints {
        return Err(RobotError::new(format!(
            "retargeting: a motion of {} values and {} contact flags for {joints} joints",
            positions.len(),
            planted.len()
        )));
    }
    if !(options.rate.is_finite() && (1.0..=1000.0).contains(&options.rate)) {
        return Err(RobotError::new(format!("--rate {} must be in 1..=1000 Hz", options.rate)));
    }
    if !(fps.is_finite() && fps > 0.0) {
        return Err(RobotError::new(format!("retargeting: the motion's rate {fps} must be above 0")));
    }
    let bound = mapping.bind(robot, skeleton)?;
    let ankles: Vec<usize> = bound.feet.iter().map(|f| f.ankle).collect();
    let mut r = Retargeter::new(robot, mapping, skeleton, planted_ankle_height(positions, joints, &ankles))?;
    let wide: Vec<f64> = positions.iter().map(|&v| v as f64).collect();
    let resampled = crate::io::motion::resample(&wide, joints, fps, options.rate);
    let out_frames = resampled.len() / (3 * joints);
    let dt = 1.0 / options.rate;
    let feet_names = bound.feet.iter().map(|f| robot.body_names[f.body].clone()).collect();
    let mut t = Trajectory::new(robot, options.rate, r.scale(), feet_names);
    let mut human = vec![0.0f32; joints * 3];
    let mut feet = vec![false; bound.feet.len()];
    let mut contact = vec![false; joints];
    for f in 0..out_frames {
        for (h, &v) in human.iter_mut().zip(&resampled[f * joints * 3..(f + 1) * joints * 3]) {
            *h = v as f32;
        }
        let src = ((f as f64 * fps / options.rate).round() as usize).min(frames - 1);
        contact.copy_from_slice(&planted[src * joints..(src + 1) * joints]);
        for (k, foot) in bound.feet.iter().enumerate() {
            feet[k] = foot.sole.iter().any(|&(_, j)| contact[j]);
        }
        let (root, q, report) = r.frame(&human, &contact, dt)?;
        t.push(&root, q, report.rms, &feet);
        if f == 0 {
            t.target_points = r.targets().iter().map(|x| (robot.body_names[x.body].clone(), x.point)).collect();
        }
        t.targets.extend(r.targets().iter().map(|x| (x.position, x.weight)));
    }
    Ok(t)
}

/// Per frame and model joint (`[frames, J]`): planted, from the motion's contact channels
/// (above one half) or, for a model without them, detected on height and speed as `mofusion
/// eval` detects them.
pub fn planted(m: &crate::Motion, skeleton: &Skeleton) -> Vec<bool> {
    let mut out = vec![false; m.frames * m.joints];
    let (feet, labels): (Vec<usize>, Vec<bool>) = if m.contact_joints.is_empty() {
        let rig = crate::eval::Rig::new(&skeleton.parents, &skeleton.mirror, &skeleton.names);
        let heights = crate::eval::contacts::planted_heights(&[&m.positions], m.joints, &rig.feet);
        let labels = crate::eval::contacts::labels(&m.positions, m.joints, m.fps, &rig.feet, &heights);
        (rig.feet, labels)
    } else {
        (m.contact_joints.clone(), m.contacts.iter().map(|&c| c > 0.5).collect())
    };
    for f in 0..m.frames {
        for (k, &j) in feet.iter().enumerate() {
            out[f * m.joints + j] = labels[f * feet.len() + k];
        }
    }
    out
}
