//! Foot contacts as people see them: a foot joint is planted while it is low and still, with
//! hysteresis so that it neither flickers at a threshold nor counts as planted through its
//! swing (the labels training uses, `export/python/mofusion_ref/representation.py`, and the
//! same definition on generated and real motion); a contact step is a run of at least
//! [`MIN_STEP_FRAMES`] planted frames, and its slide is the joint's horizontal path during it.

/// A joint enters contact below this height above its planted height (m) and speed (m/s).
pub const ENTER_HEIGHT_M: f64 = 0.03;
pub const ENTER_SPEED_M_S: f64 = 0.30;
/// It leaves contact above this height or speed.
pub const LEAVE_HEIGHT_M: f64 = 0.05;
pub const LEAVE_SPEED_M_S: f64 = 0.50;
/// The shortest run of planted frames that counts as a step.
pub const MIN_STEP_FRAMES: usize = 3;
/// The percentile of a joint's heights taken as its planted height.
pub const PLANTED_PERCENTILE: f64 = 2.0;

fn at(p: &[f32], joints: usize, f: usize, j: usize) -> [f64; 3] {
    let i = (f * joints + j) * 3;
    [p[i] as f64, p[i + 1] as f64, p[i + 2] as f64]
}

/// numpy's default (linear) percentile of `values`, `q` in 0..=100; NaN when empty.
pub fn percentile(values: &mut [f64], q: f64) -> f64 {
    if values.is_empty() {
        return f64::NAN;
    }
    values.sort_by(f64::total_cmp);
    let pos = q / 100.0 * (values.len() - 1) as f64;
    let (lo, frac) = (pos.floor() as usize, pos - pos.floor());
    let hi = (lo + 1).min(values.len() - 1);
    values[lo] + (values[hi] - values[lo]) * frac
}

/// Each of `feet`'s planted height: the [`PLANTED_PERCENTILE`] of its height over every frame
/// of `motions` (`[frames, joints, 3]` each).
pub fn planted_heights(motions: &[&[f32]], joints: usize, feet: &[usize]) -> Vec<f64> {
    feet.iter()
        .map(|&j| {
            let mut h: Vec<f64> =
                motions.iter().flat_map(|p| (0..p.len() / (3 * joints)).map(move |f| at(p, joints, f, j)[1])).collect();
            percentile(&mut h, PLANTED_PERCENTILE)
        })
        .collect()
}

/// `[frames, feet]` planted or not. The speed at a frame is the central difference of the
/// horizontal position (one-sided at the ends), as numpy's `gradient`.
pub fn labels(p: &[f32], joints: usize, fps: f64, feet: &[usize], planted: &[f64]) -> Vec<bool> {
    let frames = p.len() / (3 * joints);
    let mut out = vec![false; frames * feet.len()];
    for (k, (&j, &rest)) in feet.iter().zip(planted).enumerate() {
        let mut state = false;
        for f in 0..frames {
            let (a, b) = (f.saturating_sub(1), (f + 1).min(frames - 1));
            let (pa, pb) = (at(p, joints, a, j), at(p, joints, b, j));
            let span = if b > a { (b - a) as f64 } else { 1.0 };
            let speed = ((pb[0] - pa[0]).powi(2) + (pb[2] - pa[2]).powi(2)).sqrt() / span * fps;
            let h = at(p, joints, f, j)[1] - rest;
            let enter = h < ENTER_HEIGHT_M && speed < ENTER_SPEED_M_S;
            let leave = h > LEAVE_HEIGHT_M || speed > LEAVE_SPEED_M_S;
            if f == 0 {
                state = enter;
            }
            state = if state { !leave } else { enter };
            out[f * feet.len() + k] = state;
        }
    }
    out
}

/// A run of planted frames `first..end` of foot `k`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Step {
    pub k: usize,
    pub first: usize,
    pub end: usize,
}

/// Every contact step of `labels` (`[frames, feet]`), foot by foot.
pub fn steps(labels: &[bool], feet: usize) -> Vec<Step> {
    let frames = labels.len() / feet.max(1);
    let mut out = Vec::new();
    for k in 0..feet {
        let mut f = 0;
        while f < frames {
            if !labels[f * feet + k] {
                f += 1;
                continue;
            }
            let first = f;
            while f < frames && labels[f * feet + k] {
                f += 1;
            }
            if f - first >= MIN_STEP_FRAMES {
                out.push(Step { k, first, end: f });
            }
        }
    }
    out
}

/// The horizontal path of joint `j` over a step, cm.
pub fn slide_cm(p: &[f32], joints: usize, j: usize, s: Step) -> f64 {
    let path: f64 = (s.first + 1..s.end)
        .map(|f| {
            let (a, b) = (at(p, joints, f - 1, j), at(p, joints, f, j));
            ((b[0] - a[0]).powi(2) + (b[2] - a[2]).powi(2)).sqrt()
        })
        .sum();
    100.0 * path
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One joint planted at 0.1 m: raised 2 and 4 cm it stays planted (below the 5 cm it
    /// leaves at), raised 5.5 cm it leaves, and it enters again once low: two steps.
    #[test]
    fn hysteresis_keeps_a_low_still_joint_planted_and_a_lifted_one_not() {
        let heights = [0.1, 0.1, 0.12, 0.14, 0.1, 0.155, 0.155, 0.1, 0.1, 0.1, 0.1];
        let p: Vec<f32> = heights.iter().flat_map(|&h| [0.0, h as f32, 0.0]).collect();
        let l = labels(&p, 1, 30.0, &[0], &[0.1]);
        assert_eq!(l, [true, true, true, true, true, false, false, true, true, true, true]);
        assert_eq!(steps(&l, 1), [Step { k: 0, first: 0, end: 5 }, Step { k: 0, first: 7, end: 11 }]);
        // a joint still for 5 frames, then moving at 0.4 m/s, stays planted (below the
        // 0.5 m/s it leaves at); moving at 0.4 m/s from the start, it never enters (0.3)
        let x = |f: usize| if f < 5 { 0.0 } else { 0.4 * (f - 4) as f32 / 30.0 };
        let p: Vec<f32> = (0..10).flat_map(|f| [x(f), 0.1, 0.0]).collect();
        assert_eq!(labels(&p, 1, 30.0, &[0], &[0.1]), [true; 10]);
        let p: Vec<f32> = (0..10).flat_map(|f| [0.4 * f as f32 / 30.0, 0.1, 0.0]).collect();
        assert_eq!(labels(&p, 1, 30.0, &[0], &[0.1]), [false; 10]);
        let mut v = vec![3.0, 1.0, 2.0, 4.0];
        assert_eq!(percentile(&mut v, 50.0), 2.5);
    }
}
