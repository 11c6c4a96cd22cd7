//! Joint rotations from joint positions, for writing a motion as BVH.
//!
//! Per frame, joints parents first: a joint's local rotation L_j (relative to its parent's
//! global rotation G_p) turns its rest pose onto the positions. With one child it is the swing
//! from the child's rest offset to the child's current direction seen from the parent (no
//! twist of its own, so the twist follows the parent); with several, the rotation that puts
//! the first child exactly on its direction and the others' plane (the last minus the second
//! child: across the hips or the shoulders) onto theirs; a leaf keeps its parent's rotation.
//! Euler angles are unwrapped to the previous frame's, so curves are continuous.
//!
//! With `translations` every joint also carries position channels holding its offset as the
//! positions have it (bone lengths of generated motion vary by millimetres), so reading the
//! file back gives the positions exactly; without, only the root does and the bones keep
//! their rest lengths (what some game tools want), at the error [`Solved::max_error_m`] says.

use super::rotation::{align, apply, mul, norm, sub, swing, to_zxy, transpose, unit, Mat3, Vec3, IDENTITY};
use super::{fk, Bvh, Channel};

/// A motion as BVH, and how far its forward kinematics land from the positions solved for.
pub struct Solved {
    pub bvh: Bvh,
    /// The largest distance between a joint as the BVH gives it and as asked, metres.
    pub max_error_m: f64,
}

/// Rest offsets from a motion (for a model whose skeleton stores none): each bone's mean
/// length along its direction in the first frame; the root's first position.
pub fn offsets_from(p: &[f64], parents: &[i64]) -> Vec<Vec3> {
    let j_n = parents.len();
    let frames = p.len() / (3 * j_n);
    let at = |f: usize, j: usize| [p[(f * j_n + j) * 3], p[(f * j_n + j) * 3 + 1], p[(f * j_n + j) * 3 + 2]];
    (0..j_n)
        .map(|j| {
            if parents[j] < 0 {
                return at(0, j);
            }
            let q = parents[j] as usize;
            let mean = (0..frames).map(|f| norm(sub(at(f, j), at(f, q)))).sum::<f64>() / frames as f64;
            unit(sub(at(0, j), at(0, q))).map_or([0.0, mean, 0.0], |d| d.map(|v| v * mean))
        })
        .collect()
}

/// Joints in depth-first order from the root (a BVH's nesting order).
fn depth_first(parents: &[i64]) -> Vec<usize> {
    let mut order = vec![];
    let mut stack: Vec<usize> = (0..parents.len()).filter(|&j| parents[j] < 0).rev().collect();
    while let Some(j) = stack.pop() {
        order.push(j);
        stack.extend((0..parents.len()).filter(|&c| parents[c] == j as i64).rev());
    }
    order
}

/// Joint `j`'s rotation in its parent's frame (seen through `seen`) that turns its rest bones
/// (`offsets` of its children `ch`) onto the frame's (`at`: a joint's position): none for a
/// leaf, the swing onto its one bone, or the frame of two of its bones; None when degenerate.
fn rotation_of(
    ch: &[usize],
    offsets: &[Vec3],
    at: &impl Fn(usize) -> Vec3,
    j: usize,
    seen: &impl Fn(Vec3) -> Vec3,
) -> Option<Mat3> {
    match ch.len() {
        0 => Some(IDENTITY),
        1 => unit(offsets[ch[0]]).zip(unit(seen(sub(at(ch[0]), at(j))))).and_then(|(u, v)| swing(u, v)),
        n => {
            let (a, b, c) = (ch[0], ch[1], ch[n - 1]);
            let (rb, vb) = if n >= 3 {
                (sub(offsets[c], offsets[b]), seen(sub(at(c), at(b))))
            } else {
                (offsets[b], seen(sub(at(b), at(j))))
            };
            align(offsets[a], rb, seen(sub(at(a), at(j))), vb)
        }
    }
}

/// A BVH of positions `p` `[frames, joints, 3]` (metres) on the skeleton (`names`,
/// `parents`, rest `offsets` in metres, the root's its rest position) at `fps`.
pub fn solve(p: &[f64], names: &[String], parents: &[i64], offsets: &[Vec3], fps: f64, translations: bool) -> Solved {
    let j_n = parents.len();
    let frames = p.len() / (3 * j_n);
    let order = depth_first(parents);
    let children: Vec<Vec<usize>> = (0..j_n).map(|j| (0..j_n).filter(|&c| parents[c] == j as i64).collect()).collect();
    let at = |f: usize, j: usize| [p[(f * j_n + j) * 3], p[(f * j_n + j) * 3 + 1], p[(f * j_n + j) * 3 + 2]];
    let channels: Vec<Vec<Channel>> = order
        .iter()
        .map(|&j| {
            let rot = [Channel::Rotation(2), Channel::Rotation(0), Channel::Rotation(1)];
            if parents[j] < 0 || translations {
                [Channel::Position(0), Channel::Position(1), Channel::Position(2)].into_iter().chain(rot).collect()
            } else {
                rot.to_vec()
            }
        })
        .collect();
    let mut local: Vec<Mat3> = vec![IDENTITY; j_n];
    let mut angles: Vec<Vec3> = vec![[0.0; 3]; j_n];
    let mut global: Vec<Mat3> = vec![IDENTITY; j_n];
    let mut motion = Vec::with_capacity(frames * channels.iter().map(Vec::len).sum::<usize>());
    for f in 0..frames {
        let mut values: Vec<Vec<f64>> = vec![vec![]; j_n];
        for &j in &order {
            let gp = if parents[j] < 0 { IDENTITY } else { global[parents[j] as usize] };
            let seen = |v: Vec3| apply(&transpose(&gp), v);
            let ch = &children[j];
            let solved = rotation_of(ch, offsets, &|q| at(f, q), j, &seen);
            // degenerate (a bone of zero length, a reversed bone): keep the last frame's
            if let Some(l) = solved {
                local[j] = l;
            }
            global[j] = mul(&gp, &local[j]);
            angles[j] = to_zxy(&local[j], angles[j]);
            let t = if parents[j] < 0 { at(f, j) } else { seen(sub(at(f, j), at(f, parents[j] as usize))) };
            if parents[j] < 0 || translations {
                values[j].extend_from_slice(&t);
            }
            values[j].extend_from_slice(&angles[j]);
        }
        for &j in &order {
            motion.extend_from_slice(&values[j]);
        }
    }
    let bvh = Bvh {
        names: order.iter().map(|&j| names[j].clone()).collect(),
        parents: order
            .iter()
            .map(|&j| {
                if parents[j] < 0 {
                    -1
                } else {
                    order.iter().position(|&q| q as i64 == parents[j]).unwrap_or(0) as i64
                }
            })
            .collect(),
        offsets: order.iter().map(|&j| offsets[j]).collect(),
        channels,
        end_sites: order.iter().map(|&j| children[j].is_empty().then(|| offsets[j].map(|v| v * 0.5))).collect(),
        frame_time: 1.0 / fps,
        frames,
        motion,
    };
    let back = fk::select(&bvh, &fk::positions(&bvh), names).map(|q| {
        q.iter()
            .zip(p)
            .collect::<Vec<_>>()
            .chunks_exact(3)
            .map(|c| ((c[0].0 - c[0].1).powi(2) + (c[1].0 - c[1].1).powi(2) + (c[2].0 - c[2].1).powi(2)).sqrt())
            .fold(0.0, f64::max)
    });
    Solved { bvh, max_error_m: back.unwrap_or(f64::INFINITY) }
}
