//! Kinematic plausibility of a motion `[frames, joints, 3]` (metres, y up), as `mofusion
//! eval` reports it; `export/python/eval_reference.py` computes the same from the published
//! definitions and `tests/tests/eval.rs` holds the two together.
//!
//! - bone-length std: per bone (joint, parent), the standard deviation of its length over
//!   time, averaged over bones, mm (the paper's skeleton consistency; 0 for a rigid rig);
//! - bone-length error, with the skeleton's rest lengths: per bone, |its mean length − its
//!   rest length|, averaged over bones and the worst bone, mm (a bone held at the wrong
//!   length has no std: the model's forearms at 18 cm where the rig's are 22);
//! - left/right asymmetry: |length(b) − length(mirror b)| averaged over sided bones and
//!   frames, mm;
//! - foot slide: per contact step ([`super::contacts`]: height above the joint's planted
//!   height and speed, with hysteresis) the foot joint's horizontal path, cm — the mean, the
//!   worst and how many steps; and how far a foot joint goes below its planted height, cm;
//! - jitter: the mean magnitude of the third time difference (jerk), m/s³, over every joint,
//!   of the root alone, and of the other joints;
//! - the kinematic signature ([`super::signature`]).

use super::contacts;
use super::rig::Rig;
use super::signature::{signature, Signature};

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Kinematics {
    pub bone_std_mm: f64,
    /// NaN without rest lengths.
    pub bone_error_mm: f64,
    pub bone_error_worst_mm: f64,
    pub asymmetry_mm: f64,
    /// Mean and worst slide of a contact step, cm (0 without steps), and the steps counted.
    pub foot_slide_cm: f64,
    pub foot_slide_worst_cm: f64,
    pub contact_steps: usize,
    pub below_floor_cm: f64,
    pub jitter_m_s3: f64,
    pub jitter_root_m_s3: f64,
    pub jitter_limbs_m_s3: f64,
    pub signature: Signature,
}

impl Kinematics {
    /// The figures' names, in the order `mofusion eval` prints and sums them (and its JSON keys).
    pub const FIGURES: [&'static str; 15] = [
        "bone_std_mm",
        "bone_error_mm",
        "bone_error_worst_mm",
        "asymmetry_mm",
        "foot_slide_cm",
        "foot_slide_worst_cm",
        "contact_steps",
        "below_floor_cm",
        "jitter_m_s3",
        "jitter_root_m_s3",
        "jitter_limbs_m_s3",
        "speed_m_s",
        "lean_deg",
        "hand_lift_m",
        "foot_lift_m",
    ];

    /// Each figure by its name of [`Kinematics::FIGURES`]; one the rig cannot give (no neck,
    /// no hands) is NaN.
    pub fn figures(&self) -> [(&'static str, f64); 15] {
        let s = &self.signature;
        let values = [
            self.bone_std_mm,
            self.bone_error_mm,
            self.bone_error_worst_mm,
            self.asymmetry_mm,
            self.foot_slide_cm,
            self.foot_slide_worst_cm,
            self.contact_steps as f64,
            self.below_floor_cm,
            self.jitter_m_s3,
            self.jitter_root_m_s3,
            self.jitter_limbs_m_s3,
            s.speed_m_s,
            s.lean_deg,
            s.hand_lift_m,
            s.foot_lift_m,
        ];
        core::array::from_fn(|i| (Self::FIGURES[i], values[i]))
    }
}

fn at(p: &[f32], joints: usize, f: usize, j: usize) -> [f64; 3] {
    let i = (f * joints + j) * 3;
    [p[i] as f64, p[i + 1] as f64, p[i + 2] as f64]
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// The metrics of one motion at `fps`, the feet's planted heights `planted` (one per
/// `rig.feet`; `None`: the motion's own, [`contacts::planted_heights`]). Jitter needs 4 frames
/// (else 0).
pub fn kinematics(p: &[f32], joints: usize, fps: f64, rig: &Rig, planted: Option<&[f64]>) -> Kinematics {
    let frames = p.len() / (3 * joints);
    let bones: Vec<usize> = (1..joints).filter(|&j| rig.parents[j] >= 0).collect();
    let length = |f: usize, j: usize| dist(at(p, joints, f, j), at(p, joints, f, rig.parents[j] as usize));
    // bone-length std (population std over frames), mean over bones; the mean length's error
    let (mut std_sum, mut error_sum, mut error_worst) = (0.0, 0.0, 0.0f64);
    for &j in &bones {
        let l: Vec<f64> = (0..frames).map(|f| length(f, j)).collect();
        let mean = l.iter().sum::<f64>() / frames as f64;
        std_sum += (l.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / frames as f64).sqrt();
        if let Some(rest) = rig.rest.get(j) {
            error_sum += (mean - rest).abs();
            error_worst = error_worst.max((mean - rest).abs());
        }
    }
    let bone_std_mm = 1000.0 * std_sum / bones.len().max(1) as f64;
    let (bone_error_mm, bone_error_worst_mm) = if rig.rest.is_empty() {
        (f64::NAN, f64::NAN)
    } else {
        (1000.0 * error_sum / bones.len().max(1) as f64, 1000.0 * error_worst)
    };
    // asymmetry over sided bones (the mirror joint differs; each pair counted from both sides)
    let sided: Vec<usize> = bones.iter().copied().filter(|&j| rig.mirror[j] != j).collect();
    let mut asym = 0.0;
    for f in 0..frames {
        for &j in &sided {
            asym += (length(f, j) - length(f, rig.mirror[j])).abs();
        }
    }
    let asymmetry_mm = 1000.0 * asym / (sided.len() * frames).max(1) as f64;
    let own;
    let planted = match planted {
        Some(h) => h,
        None => {
            own = contacts::planted_heights(&[p], joints, &rig.feet);
            &own
        }
    };
    let labels = contacts::labels(p, joints, fps, &rig.feet, planted);
    let slides: Vec<f64> = contacts::steps(&labels, rig.feet.len())
        .into_iter()
        .map(|s| contacts::slide_cm(p, joints, rig.feet[s.k], s))
        .collect();
    let foot_slide_cm = if slides.is_empty() { 0.0 } else { slides.iter().sum::<f64>() / slides.len() as f64 };
    let foot_slide_worst_cm = slides.iter().copied().fold(0.0, f64::max);
    let lowest = (0..frames)
        .flat_map(|f| rig.feet.iter().zip(planted).map(move |(&j, &h)| at(p, joints, f, j)[1] - h))
        .fold(f64::INFINITY, f64::min);
    let below_floor_cm = (-100.0 * lowest).max(0.0);
    let (jitter_m_s3, jitter_root_m_s3, jitter_limbs_m_s3) = jitter(p, joints, fps);
    Kinematics {
        bone_std_mm,
        bone_error_mm,
        bone_error_worst_mm,
        asymmetry_mm,
        foot_slide_cm,
        foot_slide_worst_cm,
        contact_steps: slides.len(),
        below_floor_cm,
        jitter_m_s3,
        jitter_root_m_s3,
        jitter_limbs_m_s3,
        signature: signature(p, joints, fps, rig),
    }
}

/// The mean jerk |p[f] − 3p[f−1] + 3p[f−2] − p[f−3]| · fps³ over every joint, of the root, and
/// of the other joints, m/s³ (0 under 4 frames).
fn jitter(p: &[f32], joints: usize, fps: f64) -> (f64, f64, f64) {
    let frames = p.len() / (3 * joints);
    let jerk_of = |j: usize| -> f64 {
        (3..frames)
            .map(|f| {
                let q =
                    [at(p, joints, f, j), at(p, joints, f - 1, j), at(p, joints, f - 2, j), at(p, joints, f - 3, j)];
                (0..3).map(|a| (q[0][a] - 3.0 * q[1][a] + 3.0 * q[2][a] - q[3][a]).powi(2)).sum::<f64>().sqrt()
            })
            .sum::<f64>()
            * fps.powi(3)
    };
    let per_joint: Vec<f64> = (0..joints).map(jerk_of).collect();
    let n = frames.saturating_sub(3) as f64;
    let mean = |s: f64, count: f64| if count > 0.0 { s / count } else { 0.0 };
    let jitter_m_s3 = mean(per_joint.iter().sum(), n * joints as f64);
    let jitter_root_m_s3 = mean(per_joint[0], n);
    let jitter_limbs_m_s3 = mean(per_joint[1..].iter().sum(), n * (joints - 1) as f64);
    (jitter_m_s3, jitter_root_m_s3, jitter_limbs_m_s3)
}
