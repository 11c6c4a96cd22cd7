//! Rigid transforms in f64: a rotation matrix and a translation, as URDF's `<origin>` gives
//! them (roll–pitch–yaw about fixed x, y, z) and as a robot's root pose is written
//! (a unit quaternion `w, x, y, z`, MuJoCo's order).

use libm::{atan2, cos, sin, sqrt};

pub type Vec3 = [f64; 3];
pub type Mat3 = [[f64; 3]; 3];

pub const IDENTITY: Mat3 = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

/// `r * p + t`: a rotation `r` (rows) then a translation `t`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Transform {
    pub r: Mat3,
    pub t: Vec3,
}

impl Transform {
    pub const IDENTITY: Transform = Transform { r: IDENTITY, t: [0.0; 3] };

    /// URDF's `<origin xyz rpy>`: `R = Rz(yaw) Ry(pitch) Rx(roll)`.
    pub fn from_xyz_rpy(xyz: Vec3, rpy: Vec3) -> Transform {
        let r = mat_mul(
            &rot_axis([0.0, 0.0, 1.0], rpy[2]),
            &mat_mul(&rot_axis([0.0, 1.0, 0.0], rpy[1]), &rot_axis([1.0, 0.0, 0.0], rpy[0])),
        );
        Transform { r, t: xyz }
    }

    /// `self ∘ other`: `other` expressed in `self`'s frame.
    pub fn then(&self, other: &Transform) -> Transform {
        Transform { r: mat_mul(&self.r, &other.r), t: add(&self.t, &mat_vec(&self.r, &other.t)) }
    }

    pub fn apply(&self, p: &Vec3) -> Vec3 {
        add(&self.t, &mat_vec(&self.r, p))
    }
}

pub fn add(a: &Vec3, b: &Vec3) -> Vec3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

pub fn sub(a: &Vec3, b: &Vec3) -> Vec3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

pub fn scale(a: &Vec3, s: f64) -> Vec3 {
    [a[0] * s, a[1] * s, a[2] * s]
}

pub fn dot(a: &Vec3, b: &Vec3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

pub fn cross(a: &Vec3, b: &Vec3) -> Vec3 {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

pub fn norm(a: &Vec3) -> f64 {
    sqrt(dot(a, a))
}

pub fn mat_vec(m: &Mat3, v: &Vec3) -> Vec3 {
    [dot(&m[0], v), dot(&m[1], v), dot(&m[2], v)]
}

pub fn mat_mul(a: &Mat3, b: &Mat3) -> Mat3 {
    let mut out = [[0.0; 3]; 3];
    for (i, row) in out.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j];
        }
    }
    out
}

/// The rotation by `angle` radians about the unit `axis` (Rodrigues).
pub fn rot_axis(axis: Vec3, angle: f64) -> Mat3 {
    let (s, c) = (sin(angle), cos(angle));
    let [x, y, z] = axis;
    let k = 1.0 - c;
    [
        [c + x * x * k, x * y * k - z * s, x * z * k + y * s],
        [y * x * k + z * s, c + y * y * k, y * z * k - x * s],
        [z * x * k - y * s, z * y * k + x * s, c + z * z * k],
    ]
}

/// The rotation of the rotation vector `w` (axis × angle).
pub fn rot_vec(w: &Vec3) -> Mat3 {
    let angle = norm(w);
    if angle < 1e-12 {
        return IDENTITY;
    }
    rot_axis(scale(w, 1.0 / angle), angle)
}

/// The unit quaternion `[w, x, y, z]` of a rotation matrix (w ≥ 0).
pub fn quaternion(m: &Mat3) -> [f64; 4] {
    let tr = m[0][0] + m[1][1] + m[2][2];
    let q = if tr > 0.0 {
        let s = sqrt(tr + 1.0) * 2.0;
        [0.25 * s, (m[2][1] - m[1][2]) / s, (m[0][2] - m[2][0]) / s, (m[1][0] - m[0][1]) / s]
    } else if m[0][0] > m[1][1] && m[0][0] > m[2][2] {
        let s = sqrt(1.0 + m[0][0] - m[1][1] - m[2][2]) * 2.0;
        [(m[2][1] - m[1][2]) / s, 0.25 * s, (m[0][1] + m[1][0]) / s, (m[0][2] + m[2][0]) / s]
    } else if m[1][1] > m[2][2] {
        let s = sqrt(1.0 + m[1][1] - m[0][0] - m[2][2]) * 2.0;
        [(m[0][2] - m[2][0]) / s, (m[0][1] + m[1][0]) / s, 0.25 * s, (m[1][2] + m[2][1]) / s]
    } else {
        let s = sqrt(1.0 + m[2][2] - m[0][0] - m[1][1]) * 2.0;
        [(m[1][0] - m[0][1]) / s, (m[0][2] + m[2][0]) / s, (m[1][2] + m[2][1]) / s, 0.25 * s]
    };
    let n = sqrt(q.iter().map(|v| v * v).sum::<f64>());
    let sign = if q[0] < 0.0 { -1.0 } else { 1.0 };
    [q[0] * sign / n, q[1] * sign / n, q[2] * sign / n, q[3] * sign / n]
}

/// The rotation matrix of a unit quaternion `[w, x, y, z]`.
pub fn from_quaternion(q: &[f64; 4]) -> Mat3 {
    let [w, x, y, z] = *q;
    [
        [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - z * w), 2.0 * (x * z + y * w)],
        [2.0 * (x * y + z * w), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - x * w)],
        [2.0 * (x * z - y * w), 2.0 * (y * z + x * w), 1.0 - 2.0 * (x * x + y * y)],
    ]
}

/// The rotation about +z by `yaw` radians.
pub fn yaw(angle: f64) -> Mat3 {
    rot_axis([0.0, 0.0, 1.0], angle)
}

/// The heading (about +z) of the horizontal direction `(x, y)`.
pub fn heading(x: f64, y: f64) -> f64 {
    atan2(y, x)
}

/// Re-orthonormalise a rotation that has drifted after many small updates (Gram–Schmidt on
/// its columns).
pub fn orthonormalise(m: &Mat3) -> Mat3 {
    let col = |j: usize| [m[0][j], m[1][j], m[2][j]];
    let x = col(0);
    let x = scale(&x, 1.0 / norm(&x));
    let y = col(1);
    let y = sub(&y, &scale(&x, dot(&x, &y)));
    let y = scale(&y, 1.0 / norm(&y));
    let z = cross(&x, &y);
    [[x[0], y[0], z[0]], [x[1], y[1], z[1]], [x[2], y[2], z[2]]]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rpy_composes_about_fixed_axes_and_round_trips_through_a_quaternion() {
        let t = Transform::from_xyz_rpy([0.0; 3], [0.3, -0.2, 1.1]);
        // URDF: rpy is roll about x, then pitch about the fixed y, then yaw about the fixed z
        let expect = mat_mul(&yaw(1.1), &mat_mul(&rot_axis([0.0, 1.0, 0.0], -0.2), &rot_axis([1.0, 0.0, 0.0], 0.3)));
        assert_eq!(t.r, expect);
        let back = from_quaternion(&quaternion(&t.r));
        for (row, expect) in back.iter().zip(&t.r) {
            for (a, b) in row.iter().zip(expect) {
                assert!((a - b).abs() < 1e-12);
            }
        }
    }
}
