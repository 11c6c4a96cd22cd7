//! The `root-positions` channels of `docs/MODEL.md`: normalised `[frames, 3J]` (joint 0 the
//! root's position, the others relative to it) ↔ absolute joint positions `[frames, J, 3]` in
//! metres.

use crate::error::{check_len, Error};

/// `x` `[frames, C]` normalised → `positions` `[frames, C]` (= `[frames, J, 3]`), metres:
/// de-normalise with `mean`/`std` `[C]`, then add the root to every other joint.
pub fn to_positions(x: &[f32], mean: &[f32], std: &[f32], positions: &mut [f32]) -> Result<(), Error> {
    let c = mean.len();
    check_len("std", c, std.len())?;
    check_len("positions", x.len(), positions.len())?;
    for (xr, pr) in x.chunks_exact(c).zip(positions.chunks_exact_mut(c)) {
        for ch in 0..c {
            pr[ch] = (xr[ch] as f64 * std[ch] as f64 + mean[ch] as f64) as f32;
        }
        let root = [pr[0], pr[1], pr[2]];
        for joint in pr[3..].chunks_exact_mut(3) {
            for a in 0..3 {
                joint[a] += root[a];
            }
        }
    }
    Ok(())
}

/// The inverse of [`to_positions`]: absolute positions → normalised channels.
pub fn from_positions(positions: &[f32], mean: &[f32], std: &[f32], x: &mut [f32]) -> Result<(), Error> {
    let c = mean.len();
    check_len("std", c, std.len())?;
    check_len("normalised motion", positions.len(), x.len())?;
    for (pr, xr) in positions.chunks_exact(c).zip(x.chunks_exact_mut(c)) {
        for ch in 0..c {
            let root = pr[ch % 3];
            let v = if ch < 3 { pr[ch] as f64 } else { pr[ch] as f64 - root as f64 };
            xr[ch] = ((v - mean[ch] as f64) / std[ch] as f64) as f32;
        }
    }
    Ok(())
}

/// A joint mask `[frames, J]` → a channel mask `[frames, 3J]`. A non-root joint is stored
/// relative to the root, so its channels are known only where the root is known too.
pub fn channel_mask(joint_mask: &[bool], joints: usize, channels: &mut [bool]) -> Result<(), Error> {
    check_len("channel mask", joint_mask.len() * 3, channels.len())?;
    for (jm, cm) in joint_mask.chunks_exact(joints).zip(channels.chunks_exact_mut(3 * joints)) {
        for j in 0..joints {
            let known = jm[j] && (j == 0 || jm[0]);
            cm[3 * j..3 * j + 3].fill(known);
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn positions_round_trip_and_root_is_added() {
        let mean = [1.0f32, 0.0, 0.0, 0.5, 0.5, 0.5];
        let std = [2.0f32, 1.0, 1.0, 0.5, 0.5, 0.5];
        let x = [0.5f32, 1.0, -1.0, 0.0, 2.0, -2.0];
        let mut p = [0.0f32; 6];
        to_positions(&x, &mean, &std, &mut p).unwrap();
        // root = (0.5·2 + 1, 1, −1) = (2, 1, −1); joint 1 = root + (0.5, 1.5, −0.5)
        assert_eq!(p, [2.0, 1.0, -1.0, 2.5, 2.5, -1.5]);
        let mut back = [0.0f32; 6];
        from_positions(&p, &mean, &std, &mut back).unwrap();
        assert_eq!(back, x);
    }

    #[test]
    fn joints_need_the_root() {
        let jm = [true, true, false, true]; // frame 0: both; frame 1: joint 1 without the root
        let mut cm = [false; 12];
        channel_mask(&jm, 2, &mut cm).unwrap();
        assert_eq!(cm, [true, true, true, true, true, true, false, false, false, false, false, false]);
    }
}
