//! Foot-contact clean-up: each foot joint is held still where it is in contact, by a two-bone
//! IK on its leg, blended in and out so the leg never snaps.
//!
//! For every contact joint, each run of contact frames (contact value above one half, at least
//! [`MIN_RUN`] frames) gets one target: the joint's mean position over the run. Frames of the
//! run take the target fully; the `blend` frames before and after it move towards it with a
//! raised-cosine weight. An ankle (a contact joint whose leg is hip → knee → ankle) reaches its
//! target by bending the knee in the plane the leg already had, so hip–knee and knee–ankle
//! keep their lengths; everything below the ankle moves with it. A toe (a contact joint whose
//! parent is a contact ankle) is then turned about the ankle towards its target, keeping the
//! foot's length. No allocation: the per-frame targets live in a caller's buffer.

use crate::error::{check_len, Error};

/// The shortest run of contact frames that is locked.
pub const MIN_RUN: usize = 3;

/// One contact joint and the chain that moves it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Chain {
    /// An ankle: `hip` → `knee` → `joint`; `below` are the joints that move with it (the
    /// foot's descendants), at most 4.
    Ankle { hip: usize, knee: usize, joint: usize, below: [Option<usize>; 4] },
    /// A toe turned about its parent `ankle`.
    Toe { ankle: usize, joint: usize },
}

impl Chain {
    fn joint(&self) -> usize {
        match *self {
            Chain::Ankle { joint, .. } | Chain::Toe { joint, .. } => joint,
        }
    }
}

/// The chains of `contacts` on a skeleton of `parents`: a contact joint whose parent is also a
/// contact joint is a toe of it; any other is an ankle whose parent is the knee and
/// grandparent the hip. `None` for a contact joint too near the root to have a leg.
pub fn chains(parents: &[i64], contacts: &[usize], out: &mut [Option<Chain>]) -> Result<(), Error> {
    check_len("foot-lock chains", contacts.len(), out.len())?;
    let parent = |j: usize| parents.get(j).copied().filter(|&p| p >= 0).map(|p| p as usize);
    for (slot, &j) in out.iter_mut().zip(contacts) {
        *slot = match parent(j) {
            Some(p) if contacts.contains(&p) => Some(Chain::Toe { ankle: p, joint: j }),
            Some(knee) => parent(knee).map(|hip| {
                let mut below = [None; 4];
                let children = (0..parents.len()).filter(|&c| parent(c) == Some(j));
                for (b, c) in below.iter_mut().zip(children) {
                    *b = Some(c);
                }
                Chain::Ankle { hip, knee, joint: j, below }
            }),
            None => None,
        };
    }
    Ok(())
}

fn get(p: &[f32], joints: usize, f: usize, j: usize) -> [f64; 3] {
    let i = (f * joints + j) * 3;
    [p[i] as f64, p[i + 1] as f64, p[i + 2] as f64]
}

fn set(p: &mut [f32], joints: usize, f: usize, j: usize, v: [f64; 3]) {
    let i = (f * joints + j) * 3;
    for k in 0..3 {
        p[i + k] = v[k] as f32;
    }
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn add(a: [f64; 3], b: [f64; 3], s: f64) -> [f64; 3] {
    [a[0] + s * b[0], a[1] + s * b[1], a[2] + s * b[2]]
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn norm(a: [f64; 3]) -> f64 {
    libm::sqrt(dot(a, a))
}

/// Per frame and contact joint, the lock weight and target `[frames, K, 4]` (w, x, y, z) in
/// `targets`: the run whose raised-cosine ramp weighs most at that frame wins.
fn plan_targets(
    p: &[f32],
    joints: usize,
    contacts: &[f32],
    chains: &[Option<Chain>],
    blend: usize,
    targets: &mut [f64],
) {
    let k_all = chains.len();
    let frames = p.len() / (3 * joints);
    targets.iter_mut().for_each(|t| *t = 0.0);
    for (k, chain) in chains.iter().enumerate() {
        let Some(chain) = chain else { continue };
        let j = chain.joint();
        let mut f = 0;
        while f < frames {
            if contacts[f * k_all + k] <= 0.5 {
                f += 1;
                continue;
            }
            let start = f;
            while f < frames && contacts[f * k_all + k] > 0.5 {
                f += 1;
            }
            if f - start < MIN_RUN {
                continue;
            }
            let mut mean = [0.0; 3];
            for g in start..f {
                mean = add(mean, get(p, joints, g, j), 1.0 / (f - start) as f64);
            }
            let (lo, hi) = (start.saturating_sub(blend), (f + blend).min(frames));
            for g in lo..hi {
                let w = if g < start {
                    ramp(start - g, blend)
                } else if g >= f {
                    ramp(g + 1 - f, blend)
                } else {
                    1.0
                };
                let t = &mut targets[(g * k_all + k) * 4..(g * k_all + k) * 4 + 4];
                if w > t[0] {
                    t.copy_from_slice(&[w, mean[0], mean[1], mean[2]]);
                }
            }
        }
    }
}

/// The weight `d` frames outside a run, over `blend` frames: a raised cosine from 1 to 0.
fn ramp(d: usize, blend: usize) -> f64 {
    let x = d as f64 / (blend + 1) as f64;
    0.5 * (1.0 + libm::cos(core::f64::consts::PI * x))
}

/// Move `ankle` of frame `f` towards `target` by the two-bone IK of `hip` → `knee` → `ankle`,
/// carrying `below`.
fn reach(p: &mut [f32], joints: usize, f: usize, c: (usize, usize, usize, [Option<usize>; 4]), target: [f64; 3]) {
    let (hip, knee, ankle, below) = c;
    let (h, k, a) = (get(p, joints, f, hip), get(p, joints, f, knee), get(p, joints, f, ankle));
    let (l1, l2) = (norm(sub(k, h)), norm(sub(a, k)));
    let to = sub(target, h);
    let reach = norm(to);
    if l1 < 1e-9 || l2 < 1e-9 || reach < 1e-9 {
        return;
    }
    let d = reach.clamp((l1 - l2).abs() + 1e-6, l1 + l2 - 1e-6);
    let u = [to[0] / reach, to[1] / reach, to[2] / reach];
    // the knee bends in the plane it had: its offset from the hip, less the part along u
    let hk = sub(k, h);
    let mut v = add(hk, u, -dot(hk, u));
    if norm(v) < 1e-9 {
        // a straight leg: bend forward of it (any direction perpendicular to u)
        v = add([0.0, 0.0, 1.0], u, -u[2]);
    }
    let nv = norm(v).max(1e-12);
    v = [v[0] / nv, v[1] / nv, v[2] / nv];
    let cos = ((l1 * l1 + d * d - l2 * l2) / (2.0 * l1 * d)).clamp(-1.0, 1.0);
    let sin = libm::sqrt(1.0 - cos * cos);
    let new_knee = add(add(h, u, l1 * cos), v, l1 * sin);
    let new_ankle = add(h, u, d);
    let moved = sub(new_ankle, a);
    set(p, joints, f, knee, new_knee);
    set(p, joints, f, ankle, new_ankle);
    for b in below.into_iter().flatten() {
        set(p, joints, f, b, add(get(p, joints, f, b), moved, 1.0));
    }
}

/// Lock the contact joints of `positions` (`[frames, joints, 3]` metres, y up, changed in
/// place) where `contacts` (`[frames, K]`, one column per `chains` entry) says they are
/// planted, blending over `blend` frames on either side. `targets` is scratch of
/// `frames × K × 4` f64.
pub fn foot_lock(
    positions: &mut [f32],
    joints: usize,
    contacts: &[f32],
    chains: &[Option<Chain>],
    blend: usize,
    targets: &mut [f64],
) -> Result<(), Error> {
    let k_all = chains.len();
    let frames = positions.len() / (3 * joints.max(1));
    check_len("foot-lock positions", frames * joints * 3, positions.len())?;
    check_len("foot-lock contacts", frames * k_all, contacts.len())?;
    check_len("foot-lock scratch", frames * k_all * 4, targets.len())?;
    for c in chains.iter().flatten() {
        let (a, b) = match *c {
            Chain::Ankle { hip, knee, joint, .. } => (hip.max(knee), joint),
            Chain::Toe { ankle, joint } => (ankle, joint),
        };
        if a.max(b) >= joints {
            return Err(Error::Request {
                field: "foot-lock chains",
                reason: "a chain names a joint outside the skeleton",
            });
        }
    }
    plan_targets(positions, joints, contacts, chains, blend, targets);
    // ankles first (they carry their toes), then the toes about them
    for pass in 0..2 {
        for (k, c) in chains.iter().enumerate() {
            for f in 0..frames {
                let t = &targets[(f * k_all + k) * 4..(f * k_all + k) * 4 + 4];
                if t[0] <= 0.0 {
                    continue;
                }
                match (*c, pass) {
                    (Some(Chain::Ankle { hip, knee, joint, below }), 0) => {
                        let now = get(positions, joints, f, joint);
                        let goal = add(now, sub([t[1], t[2], t[3]], now), t[0]);
                        reach(positions, joints, f, (hip, knee, joint, below), goal);
                    }
                    (Some(Chain::Toe { ankle, joint }), 1) => {
                        let (a, now) = (get(positions, joints, f, ankle), get(positions, joints, f, joint));
                        let length = norm(sub(now, a));
                        let goal = sub(add(now, sub([t[1], t[2], t[3]], now), t[0]), a);
                        let n = norm(goal);
                        if n > 1e-9 {
                            set(positions, joints, f, joint, add(a, goal, length / n));
                        }
                    }
                    _ => {}
                }
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A bent leg (hip 0 → knee 1 → ankle 2 → toe 3) whose planted ankle slides 1 cm a frame
    /// for 10 frames while the hip passes over it: locked, the ankle stays put within a tenth of a
    /// millimetre, the thigh and shin keep their lengths, and frames far from the contact are
    /// untouched.
    #[test]
    fn a_sliding_planted_ankle_is_held_with_rigid_bones() {
        const FRAMES: usize = 30;
        let (frames, joints) = (FRAMES, 4usize);
        let mut p = [0.0f32; FRAMES * 4 * 3];
        for f in 0..frames {
            let z = 0.3 + 0.01 * (f as f64 - 15.0);
            let slide = if (10..20).contains(&f) { 0.01 * (f - 10) as f64 } else { 0.0 };
            let pose: [[f64; 3]; 4] =
                [[0.1, 0.9, z], [0.1, 0.5, z + 0.15], [0.1, 0.1, 0.3 + slide], [0.1, 0.04, 0.42 + slide]];
            for (j, v) in pose.iter().enumerate() {
                set(&mut p, joints, f, j, *v);
            }
        }
        let before = p;
        let parents = [-1, 0, 1, 2];
        let mut ch = [None; 1];
        chains(&parents, &[2], &mut ch).unwrap();
        assert_eq!(ch[0], Some(Chain::Ankle { hip: 0, knee: 1, joint: 2, below: [Some(3), None, None, None] }));
        let mut contacts = [0.0f32; FRAMES];
        contacts[10..20].fill(1.0);
        let mut scratch = [0.0f64; FRAMES * 4];
        foot_lock(&mut p, joints, &contacts, &ch, 3, &mut scratch).unwrap();
        let ankle = |f| get(&p, joints, f, 2);
        let path: f64 = (11..20).map(|f| norm(sub(ankle(f), ankle(f - 1)))).sum();
        assert!(path < 1e-4, "the locked ankle still moves {path} m");
        for f in 0..frames {
            let (h, k, a) = (get(&p, joints, f, 0), get(&p, joints, f, 1), get(&p, joints, f, 2));
            let (b_h, b_k, b_a) = (get(&before, joints, f, 0), get(&before, joints, f, 1), get(&before, joints, f, 2));
            assert!((norm(sub(k, h)) - norm(sub(b_k, b_h))).abs() < 1e-5, "frame {f}: the thigh changed length");
            assert!((norm(sub(a, k)) - norm(sub(b_a, b_k))).abs() < 1e-5, "frame {f}: the shin changed length");
        }
        assert_eq!(p[..5 * joints * 3], before[..5 * joints * 3]);
        assert_eq!(p[25 * joints * 3..], before[25 * joints * 3..]);
    }
}
