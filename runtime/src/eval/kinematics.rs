//! Kinematic plausibility of a motion `[frames, joints, 3]` (metres, y up), as `mofusion
//! eval` reports it; `export/python/eval_reference.py` computes the same from the published
//! definitions and `tests/tests/eval.rs` holds the two together.
//!
//! - bone-length std: per bone (joint, parent), the standard deviation of its length over
//!   time, averaged over bones, mm (the paper's skeleton consistency; 0 for a rigid rig);
//! - left/right asymmetry: |length(b) − length(mirror b)| averaged over sided bones and
//!   frames, mm;
//! - foot skating: the mean horizontal speed of a foot joint in the frames it is in contact
//!   (within [`CONTACT_M`] of the motion's lowest foot height), m/s;
//! - jitter: the mean magnitude of the third time difference (jerk) over joints, m/s³.

/// A foot joint is in contact within this height of the motion's lowest foot position (m).
pub const CONTACT_M: f64 = 0.05;

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Kinematics {
    pub bone_std_mm: f64,
    pub asymmetry_mm: f64,
    pub foot_skating_m_s: f64,
    pub jitter_m_s3: f64,
}

/// The skeleton the metrics need: parents (−1 for the root), mirror map, foot joints.
pub struct Rig<'a> {
    pub parents: &'a [i64],
    pub mirror: &'a [usize],
    pub feet: Vec<usize>,
}

impl<'a> Rig<'a> {
    /// Feet are the joints whose names contain `foot`, `toe` or `ankle`.
    pub fn new(parents: &'a [i64], mirror: &'a [usize], names: &[String]) -> Rig<'a> {
        let feet = names
            .iter()
            .enumerate()
            .filter(|(_, n)| {
                let n = n.to_ascii_lowercase();
                n.contains("foot") || n.contains("toe") || n.contains("ankle")
            })
            .map(|(i, _)| i)
            .collect();
        Rig { parents, mirror, feet }
    }
}

fn at(p: &[f32], joints: usize, f: usize, j: usize) -> [f64; 3] {
    let i = (f * joints + j) * 3;
    [p[i] as f64, p[i + 1] as f64, p[i + 2] as f64]
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// The metrics of one motion at `fps`. Jitter needs 4 frames, skating 2 (else 0).
pub fn kinematics(p: &[f32], joints: usize, fps: f64, rig: &Rig) -> Kinematics {
    let frames = p.len() / (3 * joints);
    let bones: Vec<usize> = (1..joints).filter(|&j| rig.parents[j] >= 0).collect();
    let length = |f: usize, j: usize| dist(at(p, joints, f, j), at(p, joints, f, rig.parents[j] as usize));
    // bone-length std (population std over frames), mean over bones
    let mut std_sum = 0.0;
    for &j in &bones {
        let l: Vec<f64> = (0..frames).map(|f| length(f, j)).collect();
        let mean = l.iter().sum::<f64>() / frames as f64;
        std_sum += (l.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / frames as f64).sqrt();
    }
    let bone_std_mm = 1000.0 * std_sum / bones.len().max(1) as f64;
    // asymmetry over sided bones (the mirror joint differs; each pair counted from both sides)
    let sided: Vec<usize> = bones.iter().copied().filter(|&j| rig.mirror[j] != j).collect();
    let mut asym = 0.0;
    for f in 0..frames {
        for &j in &sided {
            asym += (length(f, j) - length(f, rig.mirror[j])).abs();
        }
    }
    let asymmetry_mm = 1000.0 * asym / (sided.len() * frames).max(1) as f64;
    // foot skating
    let floor =
        rig.feet.iter().flat_map(|&j| (0..frames).map(move |f| at(p, joints, f, j)[1])).fold(f64::INFINITY, f64::min);
    let (mut skate, mut contacts) = (0.0, 0usize);
    for &j in &rig.feet {
        for f in 1..frames {
            let (a, b) = (at(p, joints, f - 1, j), at(p, joints, f, j));
            if b[1] <= floor + CONTACT_M {
                skate += ((b[0] - a[0]).powi(2) + (b[2] - a[2]).powi(2)).sqrt() * fps;
                contacts += 1;
            }
        }
    }
    let foot_skating_m_s = if contacts > 0 { skate / contacts as f64 } else { 0.0 };
    // jitter: |p[f] − 3p[f−1] + 3p[f−2] − p[f−3]| · fps³
    let (mut jerk, mut n) = (0.0, 0usize);
    for j in 0..joints {
        for f in 3..frames {
            let q = [at(p, joints, f, j), at(p, joints, f - 1, j), at(p, joints, f - 2, j), at(p, joints, f - 3, j)];
            let d: f64 =
                (0..3).map(|a| (q[0][a] - 3.0 * q[1][a] + 3.0 * q[2][a] - q[3][a]).powi(2)).sum::<f64>().sqrt();
            jerk += d * fps.powi(3);
            n += 1;
        }
    }
    let jitter_m_s3 = if n > 0 { jerk / n as f64 } else { 0.0 };
    Kinematics { bone_std_mm, asymmetry_mm, foot_skating_m_s, jitter_m_s3 }
}
