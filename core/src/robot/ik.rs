//! Inverse kinematics of one frame: move the root (6-DoF) and the joints so that points on the
//! robot's bodies reach target positions, by damped Gauss–Newton (Levenberg–Marquardt) steps
//! warm-started from the previous frame, with each joint clamped into its bounds after every
//! step.
//!
//! Why this solver: a frame's targets move little from the last frame's, so a few Newton steps
//! from there converge, and a damped step never blows up near a singular pose (a straight knee
//! or elbow). Bounds are hard: the caller passes, per joint, the tighter of its position limits
//! and what its velocity limit allows since the last frame, and no solution leaves them. A small
//! pull towards the previous frame fixes the directions the targets do not see (a wrist's
//! twist), so they do not drift.
//!
//! The normal equations are built from each target's chain only (at most 6 + [`MAX_DEPTH`]
//! non-zero columns), then solved by Cholesky in a caller's buffer: no allocation.

use super::kinematics::{forward, point_jacobian, point_world, Body, MAX_DEPTH};
use super::transform::{dot, mat_mul, orthonormalise, rot_vec, sub, Transform, Vec3};
use crate::error::{check_len, Error};
use libm::sqrt;

/// A point fixed on a body (`point`, in the body's frame) and where it should be (`position`,
/// world), weighted in the least-squares sum.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Target {
    pub body: usize,
    pub point: Vec3,
    pub position: Vec3,
    pub weight: f64,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Options {
    /// Gauss–Newton steps at most.
    pub iterations: usize,
    /// Levenberg–Marquardt damping added to the normal matrix's diagonal (m²).
    pub damping: f64,
    /// Pull of each joint towards its previous-frame value (weight per rad²).
    pub regularisation: f64,
    /// Pull of each joint towards 0, the robot's rest pose (weight per rad²): what fixes the
    /// joints no target sees, so they neither drift nor wander to their limits.
    pub posture: f64,
    /// Stop when no variable moves more than this (m or rad) in one step.
    pub tolerance: f64,
    /// The longest step any variable takes in one iteration (m or rad).
    pub max_step: f64,
}

impl Default for Options {
    fn default() -> Self {
        Options { iterations: 12, damping: 1e-4, regularisation: 1e-3, posture: 1e-2, tolerance: 1e-6, max_step: 0.2 }
    }
}

/// Scratch space for [`solve`]: the bodies' poses, the `n × n` normal matrix and its
/// right-hand side (`n = 6 + joints`), and a flag per joint.
pub struct Work<'a> {
    pub poses: &'a mut [Transform],
    pub normal: &'a mut [f64],
    pub rhs: &'a mut [f64],
    /// Per joint: held at its bound in this step.
    pub locked: &'a mut [bool],
}

/// What a solve ended with.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Report {
    pub iterations: usize,
    /// Root-mean-square distance of the targets' points from their positions (m).
    pub rms: f64,
}

/// Solve one frame in place: `root` and `q` come in as the warm start (the previous frame's
/// solution) and leave as this frame's; `previous` is the joint vector the regularisation pulls
/// towards; every `q[j]` ends in `lower[j]..=upper[j]`.
pub fn solve(
    bodies: &[Body],
    targets: &[Target],
    lower: &[f64],
    upper: &[f64],
    previous: &[f64],
    root: &mut Transform,
    q: &mut [f64],
    options: &Options,
    work: &mut Work<'_>,
) -> Result<Report, Error> {
    let joints = q.len();
    let n = 6 + joints;
    check_len("IK lower bounds", joints, lower.len())?;
    check_len("IK upper bounds", joints, upper.len())?;
    check_len("IK previous joints", joints, previous.len())?;
    check_len("IK normal matrix", n * n, work.normal.len())?;
    check_len("IK right-hand side", n, work.rhs.len())?;
    for (i, t) in targets.iter().enumerate() {
        if t.body >= bodies.len() {
            return Err(Error::Request { field: "IK target", reason: "names a body the robot does not have" });
        }
        if !(t.position.iter().chain(t.point.iter()).all(|v| v.is_finite()) && t.weight.is_finite() && t.weight >= 0.0)
        {
            return Err(Error::NonFinite { what: "IK target", index: i });
        }
    }
    check_len("IK locked joints", joints, work.locked.len())?;
    let mut columns = [0usize; MAX_DEPTH + 6];
    let mut rows = [[0.0f64; 3]; MAX_DEPTH + 6];
    let mut iterations = 0;
    while iterations < options.iterations {
        iterations += 1;
        forward(bodies, root, q, work.poses)?;
        work.locked.fill(false);
        // a joint at a bound that the step pushes outwards is held there and the step solved
        // again without it: clamping it afterwards would leave the others overshooting
        for _pass in 0..4 {
            build(bodies, targets, previous, q, options, work, &mut columns, &mut rows)?;
            let mut changed = false;
            for j in 0..joints {
                let d = work.rhs[6 + j];
                if !work.locked[j] && ((q[j] <= lower[j] && d < 0.0) || (q[j] >= upper[j] && d > 0.0)) {
                    work.locked[j] = true;
                    changed = true;
                }
            }
            if !changed {
                break;
            }
        }
        let step = work.rhs.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        if !step.is_finite() {
            return Err(Error::NonFinite { what: "IK step", index: iterations });
        }
        // a Gauss–Newton step far from the solution overshoots; a shortened one keeps its
        // direction
        let shrink = if step > options.max_step { options.max_step / step } else { 1.0 };
        let d: &mut [f64] = work.rhs;
        d.iter_mut().for_each(|v| *v *= shrink);
        root.t = [root.t[0] + d[0], root.t[1] + d[1], root.t[2] + d[2]];
        root.r = orthonormalise(&mat_mul(&rot_vec(&[d[3], d[4], d[5]]), &root.r));
        for j in 0..joints {
            q[j] = (q[j] + d[6 + j]).clamp(lower[j], upper[j]);
        }
        if step < options.tolerance {
            break;
        }
    }
    forward(bodies, root, q, work.poses)?;
    let (mut sum, mut count) = (0.0, 0usize);
    for t in targets {
        let e = sub(&t.position, &point_world(work.poses, t.body, &t.point));
        sum += dot(&e, &e);
        count += 1;
    }
    Ok(Report { iterations, rms: if count == 0 { 0.0 } else { sqrt(sum / count as f64) } })
}

/// The damped normal equations of the current pose, solved: `work.rhs` becomes the step.
/// Locked joints get no column (their step is 0).
fn build(
    bodies: &[Body],
    targets: &[Target],
    previous: &[f64],
    q: &[f64],
    options: &Options,
    work: &mut Work<'_>,
    columns: &mut [usize; MAX_DEPTH + 6],
    rows: &mut [Vec3; MAX_DEPTH + 6],
) -> Result<(), Error> {
    let n = 6 + q.len();
    work.normal.fill(0.0);
    work.rhs.fill(0.0);
    let free = |c: usize, locked: &[bool]| c < 6 || !locked[c - 6];
    for t in targets {
        let p = point_world(work.poses, t.body, &t.point);
        let e = sub(&t.position, &p);
        let m = point_jacobian(bodies, work.poses, t.body, &p, columns, rows);
        for a in 0..m {
            let ca = columns[a];
            if !free(ca, work.locked) {
                continue;
            }
            work.rhs[ca] += t.weight * dot(&rows[a], &e);
            for b in 0..m {
                if free(columns[b], work.locked) {
                    work.normal[ca * n + columns[b]] += t.weight * dot(&rows[a], &rows[b]);
                }
            }
        }
    }
    for i in 0..n {
        work.normal[i * n + i] += options.damping;
        if i >= 6 {
            if work.locked[i - 6] {
                work.normal[i * n + i] = 1.0;
                work.rhs[i] = 0.0;
            } else {
                work.normal[i * n + i] += options.regularisation + options.posture;
                work.rhs[i] += options.regularisation * (previous[i - 6] - q[i - 6]) - options.posture * q[i - 6];
            }
        }
    }
    cholesky_solve(work.normal, work.rhs, n)
}

/// Solve `a x = b` for a symmetric positive-definite `a` (`n × n`, row-major; overwritten by
/// its Cholesky factor); `b` becomes `x`.
pub fn cholesky_solve(a: &mut [f64], b: &mut [f64], n: usize) -> Result<(), Error> {
    for j in 0..n {
        let mut d = a[j * n + j];
        for k in 0..j {
            d -= a[j * n + k] * a[j * n + k];
        }
        if d.is_nan() || d <= 0.0 {
            return Err(Error::NonFinite { what: "IK normal matrix pivot", index: j });
        }
        let d = sqrt(d);
        a[j * n + j] = d;
        for i in j + 1..n {
            let mut s = a[i * n + j];
            for k in 0..j {
                s -= a[i * n + k] * a[j * n + k];
            }
            a[i * n + j] = s / d;
        }
    }
    for i in 0..n {
        let mut s = b[i];
        for k in 0..i {
            s -= a[i * n + k] * b[k];
        }
        b[i] = s / a[i * n + i];
    }
    for i in (0..n).rev() {
        let mut s = b[i];
        for k in i + 1..n {
            s -= a[k * n + i] * b[k];
        }
        b[i] = s / a[i * n + i];
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::super::kinematics::JointKind;
    use super::*;

    /// A planar two-link arm on a base held by a heavy pull: the solver must bend the elbow to
    /// reach a point inside its reach, and stop at a bound it is given.
    fn arm() -> [Body; 3] {
        let y = [0.0, 1.0, 0.0];
        [
            Body { parent: None, origin: Transform::IDENTITY, kind: JointKind::Fixed, axis: y, dof: 0 },
            Body { parent: Some(0), origin: Transform::IDENTITY, kind: JointKind::Revolute, axis: y, dof: 0 },
            Body {
                parent: Some(1),
                origin: Transform { r: super::super::transform::IDENTITY, t: [1.0, 0.0, 0.0] },
                kind: JointKind::Revolute,
                axis: y,
                dof: 1,
            },
        ]
    }

    fn run(lower: [f64; 2], upper: [f64; 2], target: Vec3) -> ([f64; 2], Report) {
        let bodies = arm();
        let mut poses = [Transform::IDENTITY; 3];
        let (mut normal, mut rhs) = ([0.0; 64], [0.0; 8]);
        let mut locked = [false; 2];
        let mut work = Work { poses: &mut poses, normal: &mut normal, rhs: &mut rhs, locked: &mut locked };
        // the base is pinned by three targets of its own
        let pin = |p: Vec3| Target { body: 0, point: p, position: p, weight: 1e6 };
        let targets = [
            pin([0.0, 0.0, 0.0]),
            pin([0.0, 0.0, 1.0]),
            pin([0.0, 1.0, 0.0]),
            Target { body: 2, point: [1.0, 0.0, 0.0], position: target, weight: 1.0 },
        ];
        let (mut root, mut q) = (Transform::IDENTITY, [0.0, 0.3]);
        let options = Options { iterations: 50, posture: 0.0, ..Options::default() };
        let r = solve(&bodies, &targets, &lower, &upper, &[0.0, 0.3], &mut root, &mut q, &options, &mut work).unwrap();
        (q, r)
    }

    #[test]
    fn reaches_a_point_in_reach_and_stops_at_a_bound() {
        // (1, 0, -1): shoulder at -90° about y... any solution puts the tip there
        let (q, r) = run([-3.0; 2], [3.0; 2], [1.0, 0.0, -1.0]);
        assert!(r.rms < 1e-3, "{r:?} {q:?}");
        let (q, _) = run([-3.0, -0.2], [3.0, 0.2], [0.5, 0.0, 0.0]);
        assert!(q[1].abs() <= 0.2 + 1e-15, "{q:?}");
    }

    #[test]
    fn cholesky_solves_a_small_system() {
        let mut a = [4.0, 2.0, 2.0, 3.0];
        let mut b = [2.0, 1.0];
        cholesky_solve(&mut a, &mut b, 2).unwrap();
        assert!((b[0] - 0.5).abs() < 1e-15 && b[1].abs() < 1e-15, "{b:?}");
    }
}
