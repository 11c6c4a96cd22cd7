//! Forward kinematics of a [`Bvh`], units, and picking the model's joints out of a file.

use super::rotation::{apply, axis, mul, Mat3, IDENTITY};
use super::{Bvh, BvhError, Channel};

/// World positions `[frames, joints, 3]` of every joint of the file, in the file's units.
pub fn positions(b: &Bvh) -> Vec<f64> {
    let j_n = b.names.len();
    let width = b.width();
    let mut out = vec![0.0; b.frames * j_n * 3];
    let mut global: Vec<Mat3> = vec![IDENTITY; j_n];
    for f in 0..b.frames {
        let row = &b.motion[f * width..(f + 1) * width];
        let mut col = 0;
        for j in 0..j_n {
            let mut t = b.offsets[j];
            let mut r = IDENTITY;
            for c in &b.channels[j] {
                match *c {
                    Channel::Position(a) => t[a] = row[col],
                    Channel::Rotation(a) => r = mul(&r, &axis(a, row[col])),
                }
                col += 1;
            }
            let base = (f * j_n + j) * 3;
            if b.parents[j] < 0 {
                out[base..base + 3].copy_from_slice(&t);
                global[j] = r;
            } else {
                let p = b.parents[j] as usize;
                let v = apply(&global[p], t);
                let pb = (f * j_n + p) * 3;
                for a in 0..3 {
                    out[base + a] = out[pb + a] + v[a];
                }
                global[j] = mul(&global[p], &r);
            }
        }
    }
    out
}

/// The length unit of a BVH file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Units {
    /// Centimetres when the mean bone of the first frame is longer than [`AUTO_CM_ABOVE`]
    /// units (no human bone is 2 m; few are 2 cm), else metres.
    Auto,
    Metres,
    Centimetres,
}

pub const AUTO_CM_ABOVE: f64 = 2.0;

/// Metres per file unit for `units` and positions `p` `[frames, joints, 3]`.
pub fn to_metres(units: Units, p: &[f64], parents: &[i64]) -> f64 {
    match units {
        Units::Metres => 1.0,
        Units::Centimetres => 0.01,
        Units::Auto => {
            let j_n = parents.len();
            let bones: Vec<f64> = (0..j_n)
                .filter(|&j| parents[j] >= 0 && p.len() >= j_n * 3)
                .map(|j| {
                    let q = parents[j] as usize;
                    (0..3).map(|a| (p[j * 3 + a] - p[q * 3 + a]).powi(2)).sum::<f64>().sqrt()
                })
                .collect();
            let mean = bones.iter().sum::<f64>() / bones.len().max(1) as f64;
            if mean > AUTO_CM_ABOVE {
                0.01
            } else {
                1.0
            }
        }
    }
}

/// The joints `names` (in that order) of positions `p` `[frames, file joints, 3]`; the error
/// lists every name the file lacks.
pub fn select(b: &Bvh, p: &[f64], names: &[String]) -> Result<Vec<f64>, BvhError> {
    let idx: Vec<Option<usize>> = names.iter().map(|n| b.names.iter().position(|m| m == n)).collect();
    let missing: Vec<String> = names.iter().zip(&idx).filter(|(_, i)| i.is_none()).map(|(n, _)| n.clone()).collect();
    if !missing.is_empty() {
        return Err(BvhError::MissingJoints { missing, file: b.names.clone() });
    }
    let j_n = b.names.len();
    let mut out = Vec::with_capacity(b.frames * names.len() * 3);
    for f in 0..b.frames {
        for i in idx.iter().flatten() {
            out.extend_from_slice(&p[(f * j_n + i) * 3..(f * j_n + i) * 3 + 3]);
        }
    }
    Ok(out)
}
