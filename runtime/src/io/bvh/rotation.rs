//! 3×3 rotation matrices (f64, acting on column vectors) and the BVH Euler angles of the
//! writer's channel order `Zrotation Xrotation Yrotation` (R = Rz·Rx·Ry, degrees).

pub type Mat3 = [[f64; 3]; 3];
pub type Vec3 = [f64; 3];

pub const IDENTITY: Mat3 = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

pub fn mul(a: &Mat3, b: &Mat3) -> Mat3 {
    let mut r = [[0.0; 3]; 3];
    for (i, row) in r.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    r
}

pub fn transpose(a: &Mat3) -> Mat3 {
    let mut r = [[0.0; 3]; 3];
    for (i, row) in r.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = a[j][i];
        }
    }
    r
}

pub fn apply(a: &Mat3, v: Vec3) -> Vec3 {
    [0, 1, 2].map(|i| a[i][0] * v[0] + a[i][1] * v[1] + a[i][2] * v[2])
}

pub fn sub(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

pub fn dot(a: Vec3, b: Vec3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

pub fn cross(a: Vec3, b: Vec3) -> Vec3 {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

pub fn norm(a: Vec3) -> f64 {
    dot(a, a).sqrt()
}

/// `a / |a|`, or `None` for a (near-)zero vector.
pub fn unit(a: Vec3) -> Option<Vec3> {
    let n = norm(a);
    (n > 1e-12).then(|| a.map(|v| v / n))
}

/// The rotation by `degrees` about axis 0 (x), 1 (y) or 2 (z).
pub fn axis(axis: usize, degrees: f64) -> Mat3 {
    let (s, c) = degrees.to_radians().sin_cos();
    let (j, k) = ((axis + 1) % 3, (axis + 2) % 3);
    let mut r = [[0.0; 3]; 3];
    r[axis][axis] = 1.0;
    r[j][j] = c;
    r[j][k] = -s;
    r[k][j] = s;
    r[k][k] = c;
    r
}

/// The smallest rotation taking direction `from` to direction `to` (both unit): no twist
/// about either. `None` when they are opposite (any axis would do; the caller decides).
pub fn swing(from: Vec3, to: Vec3) -> Option<Mat3> {
    let c = dot(from, to);
    if c < -1.0 + 1e-9 {
        return None;
    }
    let k = cross(from, to);
    let kx: Mat3 = [[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]];
    let kx2 = mul(&kx, &kx);
    let f = 1.0 / (1.0 + c);
    let mut r = IDENTITY;
    for i in 0..3 {
        for j in 0..3 {
            r[i][j] += kx[i][j] + kx2[i][j] * f;
        }
    }
    Some(r)
}

/// The orthonormal frame (as columns) of a primary direction `a` and a secondary `b`:
/// e1 = a, e2 = b's part orthogonal to a, e3 = e1 × e2. `None` when degenerate.
pub fn frame(a: Vec3, b: Vec3) -> Option<Mat3> {
    let e1 = unit(a)?;
    let e2 = unit(sub(b, e1.map(|v| v * dot(b, e1))))?;
    if norm(cross(unit(a)?, unit(b)?)) < 1e-6 {
        return None;
    }
    let e3 = cross(e1, e2);
    Some([[e1[0], e2[0], e3[0]], [e1[1], e2[1], e3[1]], [e1[2], e2[2], e3[2]]])
}

/// The rotation taking rest vectors (`ra`, `rb`) onto (`va`, `vb`): `ra`'s direction exactly
/// onto `va`'s, and the plane of the two onto theirs.
pub fn align(ra: Vec3, rb: Vec3, va: Vec3, vb: Vec3) -> Option<Mat3> {
    Some(mul(&frame(va, vb)?, &transpose(&frame(ra, rb)?)))
}

/// Euler angles (z, x, y) in degrees with R = Rz(z)·Rx(x)·Ry(y), the solution nearest `prev`
/// (each angle moved by whole turns, and the second solution z+180, 180−x, y+180 considered)
/// so that a motion's angles are continuous over time.
pub fn to_zxy(r: &Mat3, prev: Vec3) -> Vec3 {
    let x = r[2][1].clamp(-1.0, 1.0).asin();
    let (z, y) = if x.cos() > 1e-9 {
        ((-r[0][1]).atan2(r[1][1]), (-r[2][0]).atan2(r[2][2]))
    } else {
        // gimbal lock: only z ± y is defined; keep z where it was
        let z = prev[0].to_radians();
        let zy = r[1][0].atan2(r[0][0]);
        (z, if x > 0.0 { zy - z } else { z - zy })
    };
    let near = |a: f64, p: f64| a + 360.0 * ((p - a) / 360.0).round();
    let first = [z.to_degrees(), x.to_degrees(), y.to_degrees()];
    let second = [first[0] + 180.0, 180.0 - first[1], first[2] + 180.0];
    let fit = |s: Vec3| {
        let s = [near(s[0], prev[0]), near(s[1], prev[1]), near(s[2], prev[2])];
        let d = (0..3).map(|i| (s[i] - prev[i]).powi(2)).sum::<f64>();
        (s, d)
    };
    let (a, da) = fit(first);
    let (b, db) = fit(second);
    if db < da {
        b
    } else {
        a
    }
}

/// R = Rz(z)·Rx(x)·Ry(y) for angles in degrees.
pub fn from_zxy(a: Vec3) -> Mat3 {
    mul(&mul(&axis(2, a[0]), &axis(0, a[1])), &axis(1, a[2]))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: &Mat3, b: &Mat3) -> f64 {
        (0..9).map(|i| (a[i / 3][i % 3] - b[i / 3][i % 3]).abs()).fold(0.0, f64::max)
    }

    #[test]
    fn euler_round_trip_including_gimbal_lock() {
        for a in [[10.0, 20.0, 30.0], [-170.0, 85.0, 120.0], [45.0, 90.0, 10.0], [5.0, -90.0, -30.0], [0.0, 0.0, 0.0]] {
            let r = from_zxy(a);
            let b = to_zxy(&r, [0.0; 3]);
            assert!(close(&r, &from_zxy(b)) < 1e-9, "{a:?} -> {b:?}");
        }
    }

    #[test]
    fn euler_angles_stay_continuous_across_the_wrap() {
        // z from 170° to 190° must not jump to −170°
        let b = to_zxy(&from_zxy([190.0, 10.0, 0.0]), [170.0, 10.0, 0.0]);
        assert!((b[0] - 190.0).abs() < 1e-9 && (b[1] - 10.0).abs() < 1e-9, "{b:?}");
    }

    #[test]
    fn swing_and_align_take_vectors_where_asked() {
        let r = swing([1.0, 0.0, 0.0], [0.0, 0.6, 0.8]).unwrap();
        let v = apply(&r, [1.0, 0.0, 0.0]);
        assert!(norm(sub(v, [0.0, 0.6, 0.8])) < 1e-12);
        assert!(swing([1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]).is_none());
        let q = from_zxy([30.0, -40.0, 75.0]);
        let (ra, rb) = ([0.0, 1.0, 0.0], [0.3, 0.0, 1.0]);
        let got = align(ra, rb, apply(&q, ra), apply(&q, rb)).unwrap();
        assert!(close(&got, &q) < 1e-12);
    }
}
