//! A robot as a tree of bodies, each hung from its parent by one joint (URDF's model): forward
//! kinematics and the Jacobian of a point on a body.
//!
//! Bodies are in topological order (a parent before its children); body 0 is the floating
//! base, whose pose is the root's 6-DoF pose rather than a joint. Every other body's frame is
//! `parent ∘ origin ∘ motion(q)`, where the motion turns about (revolute) or slides along
//! (prismatic) the joint's unit axis, or is the identity (fixed).

use super::transform::{add, cross, mat_vec, rot_axis, scale, sub, Transform, Vec3};
use crate::error::{check_len, Error};

/// The longest chain of bodies from the base to any body.
pub const MAX_DEPTH: usize = 32;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JointKind {
    Fixed,
    Revolute,
    Prismatic,
}

/// One body and the joint that carries it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Body {
    /// The parent body's index (lower than this body's); `None` only for body 0.
    pub parent: Option<usize>,
    /// The joint frame in the parent body's frame.
    pub origin: Transform,
    pub kind: JointKind,
    /// Unit axis in the joint frame (unused for fixed joints).
    pub axis: Vec3,
    /// The joint's index in the joint vector `q` (moving joints only).
    pub dof: usize,
}

/// Each body's pose in the world for the root pose `root` and joint values `q`.
pub fn forward(bodies: &[Body], root: &Transform, q: &[f64], poses: &mut [Transform]) -> Result<(), Error> {
    check_len("robot body poses", bodies.len(), poses.len())?;
    for (i, b) in bodies.iter().enumerate() {
        poses[i] = match b.parent {
            None => *root,
            Some(p) => {
                let joint = poses[p].then(&b.origin);
                let v = if b.kind == JointKind::Fixed { 0.0 } else { q[b.dof] };
                match b.kind {
                    JointKind::Fixed => joint,
                    JointKind::Revolute => joint.then(&Transform { r: rot_axis(b.axis, v), t: [0.0; 3] }),
                    JointKind::Prismatic => {
                        joint.then(&Transform { r: super::transform::IDENTITY, t: scale(&b.axis, v) })
                    }
                }
            }
        };
    }
    Ok(())
}

/// The Jacobian of the world point `point` (fixed on body `body`) with respect to the root's
/// translation (3), the root's rotation vector (3, applied on the left in world axes) and the
/// joints on the body's chain: `(columns, rows)` where `columns[c]` is the variable index
/// (`0..6` root, `6 + dof` a joint) and `rows[c]` the point's velocity for a unit change of it.
/// Returns how many columns were written.
pub fn point_jacobian(
    bodies: &[Body],
    poses: &[Transform],
    body: usize,
    point: &Vec3,
    columns: &mut [usize; MAX_DEPTH + 6],
    rows: &mut [Vec3; MAX_DEPTH + 6],
) -> usize {
    let root = poses[0].t;
    for k in 0..3 {
        let mut e = [0.0; 3];
        e[k] = 1.0;
        columns[k] = k;
        rows[k] = e;
        columns[3 + k] = 3 + k;
        rows[3 + k] = cross(&e, &sub(point, &root));
    }
    let mut n = 6;
    let mut b = body;
    while let Some(p) = bodies[b].parent {
        let body = &bodies[b];
        if body.kind != JointKind::Fixed && n < MAX_DEPTH + 6 {
            let axis = mat_vec(&poses[b].r, &body.axis);
            columns[n] = 6 + body.dof;
            rows[n] = match body.kind {
                JointKind::Revolute => cross(&axis, &sub(point, &poses[b].t)),
                _ => axis,
            };
            n += 1;
        }
        b = p;
    }
    n
}

/// The world position of `point` on body `body`.
pub fn point_world(poses: &[Transform], body: usize, point: &Vec3) -> Vec3 {
    add(&poses[body].t, &mat_vec(&poses[body].r, point))
}

/// The checks the solver relies on: each parent comes before its child, only body 0 has
/// none, every joint index is inside `q`, and no chain is deeper than [`MAX_DEPTH`].
pub fn check_tree(bodies: &[Body], dofs: usize) -> Result<(), Error> {
    for (i, b) in bodies.iter().enumerate() {
        match b.parent {
            None if i == 0 => {}
            Some(p) if p < i => {}
            _ => {
                return Err(Error::Request {
                    field: "robot bodies",
                    reason: "a body's parent must come before it; only body 0 has none",
                })
            }
        }
        if b.kind != JointKind::Fixed && b.dof >= dofs {
            return Err(Error::Request {
                field: "robot bodies",
                reason: "a joint's index is outside the joint vector",
            });
        }
    }
    for i in 0..bodies.len() {
        let (mut b, mut d) = (i, 0);
        while let Some(p) = bodies[b].parent {
            b = p;
            d += 1;
            if d > MAX_DEPTH {
                return Err(Error::Request { field: "robot bodies", reason: "a chain is deeper than 32 bodies" });
            }
        }
    }
    Ok(())
}
