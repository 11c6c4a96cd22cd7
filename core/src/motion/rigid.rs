//! Rigid bones: a generated motion's joints moved so that every bone has the skeleton's rest
//! length, each keeping its direction. A denoiser predicts joint positions one by one, so its
//! bones stretch and shrink from frame to frame (centimetres in fast motions); consumers of
//! joint positions (a game engine's skeleton, a viewer) expect a rigid one. The root stays
//! where it is; each joint is its parent's new position plus the motion's own bone direction
//! times the rest length, so the pose's angles are the motion's. A bone the motion collapses to
//! a point takes its rest offset's direction. In place, no allocation.

use crate::error::{check_len, Error};
use crate::robot::transform::norm;

/// `positions` `[frames, joints, 3]` (metres) made rigid on a skeleton of `parents` (each a
/// joint before its children, −1 for the root) and rest offsets `offsets[j]` (joint j from its
/// parent: the bone's length, and the direction of a bone the motion collapses; the root's
/// unused).
pub fn rigid_bones(positions: &mut [f32], joints: usize, parents: &[i64], offsets: &[[f64; 3]]) -> Result<(), Error> {
    check_len("rigid bones: parents", joints, parents.len())?;
    check_len("rigid bones: offsets", joints, offsets.len())?;
    if joints == 0 || !positions.len().is_multiple_of(joints * 3) {
        return Err(Error::BufferLength {
            what: "rigid bones: positions",
            expected: joints * 3 * (positions.len() / (joints * 3).max(1)),
            found: positions.len(),
        });
    }
    for (j, &p) in parents.iter().enumerate() {
        if p >= j as i64 || (p < 0 && j > 0) {
            return Err(Error::Config {
                field: "skeleton.parents",
                reason: "a joint must follow its parent",
                value: p as f64,
            });
        }
    }
    if let Some(i) = offsets.iter().position(|o| o.iter().any(|v| !v.is_finite())) {
        return Err(Error::NonFinite { what: "rigid bones: offsets", index: i });
    }
    if let Some(i) = positions.iter().position(|v| !v.is_finite()) {
        return Err(Error::NonFinite { what: "rigid bones: positions", index: i });
    }
    for frame in positions.chunks_exact_mut(joints * 3) {
        // children first: each joint's slot becomes its new bone vector, while its parent's
        // slot still holds the parent's original position
        for j in (1..joints).rev() {
            let p = parents[j] as usize;
            let d: [f64; 3] = core::array::from_fn(|c| frame[3 * j + c] as f64 - frame[3 * p + c] as f64);
            let rest = norm(&offsets[j]);
            let (dir, len) = if norm(&d) > 1e-9 { (d, norm(&d)) } else { (offsets[j], rest.max(1e-30)) };
            for c in 0..3 {
                frame[3 * j + c] = (dir[c] / len * rest) as f32;
            }
        }
        // parents first: each bone vector added to its parent's new position
        for j in 1..joints {
            let p = parents[j] as usize;
            for c in 0..3 {
                frame[3 * j + c] += frame[3 * p + c];
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    // root → a → b, root → c: a chain and a branch
    const PARENTS: [i64; 4] = [-1, 0, 1, 0];
    const OFFSETS: [[f64; 3]; 4] = [[0.0, 1.0, 0.0], [0.0, -0.5, 0.0], [0.0, -0.25, 0.0], [0.1, 0.0, 0.0]];
    // the offsets' lengths
    const LENGTHS: [f32; 4] = [1.0, 0.5, 0.25, 0.1];

    fn bone(p: &[f32], j: usize, q: usize) -> [f32; 3] {
        core::array::from_fn(|c| p[3 * j + c] - p[3 * q + c])
    }

    fn norm(v: [f32; 3]) -> f32 {
        (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
    }

    #[test]
    fn every_bone_takes_its_rest_length_and_keeps_its_direction() {
        // two frames: bones stretched and shrunk, the root away from the origin
        let before = [
            1.0, 1.0, 0.0, 1.0, 0.3, 0.0, 1.4, 0.3, 0.0, 1.3, 1.0, 0.1, //
            2.0, 0.9, 0.0, 2.6, 0.9, 0.8, 2.6, 0.8, 0.8, 2.0, 0.9, -0.02,
        ];
        let mut p = before;
        rigid_bones(&mut p, 4, &PARENTS, &OFFSETS).unwrap();
        for f in 0..2 {
            let (a, b) = (&before[12 * f..12 * f + 12], &p[12 * f..12 * f + 12]);
            assert_eq!(&b[..3], &a[..3], "the root stays");
            for j in 1..4 {
                let q = PARENTS[j] as usize;
                let (old, new) = (bone(a, j, q), bone(b, j, q));
                assert!((norm(new) - LENGTHS[j]).abs() < 1e-6, "frame {f} joint {j}: {}", norm(new));
                let cos = (0..3).map(|c| old[c] * new[c]).sum::<f32>() / (norm(old) * norm(new));
                assert!(cos > 1.0 - 1e-6, "frame {f} joint {j}: direction turned (cos {cos})");
            }
        }
    }

    #[test]
    fn a_collapsed_bone_takes_its_rest_direction() {
        let mut p = [0.0, 1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.5, 0.0, 0.1, 1.0, 0.0];
        rigid_bones(&mut p, 4, &PARENTS, &OFFSETS).unwrap();
        assert_eq!(bone(&p, 1, 0), [0.0, -0.5, 0.0]);
    }

    #[test]
    fn bad_input_is_named() {
        let mut p = [0.0f32; 12];
        p[4] = f32::NAN;
        assert_eq!(
            rigid_bones(&mut p, 4, &PARENTS, &OFFSETS),
            Err(Error::NonFinite { what: "rigid bones: positions", index: 4 })
        );
        let mut p = [0.0f32; 12];
        let after_child = [-1, 2, 0, 0];
        assert!(matches!(
            rigid_bones(&mut p, 4, &after_child, &OFFSETS),
            Err(Error::Config { field: "skeleton.parents", .. })
        ));
        assert!(matches!(rigid_bones(&mut p[..11], 4, &PARENTS, &OFFSETS), Err(Error::BufferLength { .. })));
    }
}
