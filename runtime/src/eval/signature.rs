//! A motion's kinematic signature, to tell one action from another as the eye does: how fast
//! the root travels, how far the body leans into its facing direction, and how high the hands
//! and feet rise. Each is compared with the real clips of the same content.

use super::rig::Rig;

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Signature {
    /// Mean horizontal root speed, m/s.
    pub speed_m_s: f64,
    /// Mean angle of the root → neck line from vertical, towards the facing direction, degrees
    /// (NaN without a neck or hips).
    pub lean_deg: f64,
    /// The 95th minus the 5th percentile of the higher hand's height, m (NaN without hands).
    pub hand_lift_m: f64,
    /// The same for the feet, m.
    pub foot_lift_m: f64,
}

fn at(p: &[f32], joints: usize, f: usize, j: usize) -> [f64; 3] {
    let i = (f * joints + j) * 3;
    [p[i] as f64, p[i + 1] as f64, p[i + 2] as f64]
}

fn lift(p: &[f32], joints: usize, frames: usize, of: &[usize]) -> f64 {
    if of.is_empty() {
        return f64::NAN;
    }
    let mut h: Vec<f64> =
        (0..frames).map(|f| of.iter().map(|&j| at(p, joints, f, j)[1]).fold(f64::NEG_INFINITY, f64::max)).collect();
    let top = super::contacts::percentile(&mut h, 95.0);
    top - super::contacts::percentile(&mut h, 5.0)
}

/// The signature of `p` (`[frames, joints, 3]` metres, y up) at `fps`.
pub fn signature(p: &[f32], joints: usize, fps: f64, rig: &Rig) -> Signature {
    let frames = p.len() / (3 * joints);
    let speed_m_s = if frames > 1 {
        let path: f64 = (1..frames)
            .map(|f| {
                let (a, b) = (at(p, joints, f - 1, 0), at(p, joints, f, 0));
                ((b[0] - a[0]).powi(2) + (b[2] - a[2]).powi(2)).sqrt()
            })
            .sum();
        path / (frames - 1) as f64 * fps
    } else {
        0.0
    };
    let lean_deg = match (rig.hips, rig.neck) {
        (Some([l, r]), Some(neck)) if frames > 0 => {
            let sum: f64 = (0..frames)
                .map(|f| {
                    let (a, b) = (at(p, joints, f, l), at(p, joints, f, r));
                    let across = [a[0] - b[0], a[2] - b[2]];
                    let fwd = [-across[1], across[0]];
                    let norm = (fwd[0] * fwd[0] + fwd[1] * fwd[1]).sqrt().max(1e-9);
                    let (root, top) = (at(p, joints, f, 0), at(p, joints, f, neck));
                    let up = [top[0] - root[0], top[1] - root[1], top[2] - root[2]];
                    let ahead = (up[0] * fwd[0] + up[2] * fwd[1]) / norm;
                    ahead.atan2(up[1]).to_degrees()
                })
                .sum();
            sum / frames as f64
        }
        _ => f64::NAN,
    };
    Signature {
        speed_m_s,
        lean_deg,
        hand_lift_m: lift(p, joints, frames, &rig.hands),
        foot_lift_m: lift(p, joints, frames, &rig.ankles),
    }
}
