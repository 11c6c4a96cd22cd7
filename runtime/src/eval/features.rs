//! The motion features of AIST++'s evaluation (FACT, Li et al. 2021; as Bailando computes them),
//! on positions `[frames, joints, 3]`, metres, y up, at `fps`:
//!
//! - kinetic, 3 per joint: the mean squared horizontal and vertical speed and the mean
//!   acceleration magnitude, each from velocities averaged over a sliding window of ±2 frames;
//! - geometric, 32: the fraction of frames in which each of Müller et al.'s boolean pose
//!   relations holds (a hand moving forward, a knee bent, a foot raised, …), thresholds in units
//!   of the motion's own humerus length, shoulder width and hip width.
//!
//! Where the published code differs from its own definition, the definition is followed and
//! said: the acceleration is (Δv)/dt with both velocities divided by dt (the code divides only
//! one term), and the geometric relations' velocities use the motion's frame time (the code
//! fixes 1/120 s).

/// Velocities are averaged over `2·WINDOW + 1` frame differences.
pub const WINDOW: isize = 2;

fn at(p: &[f32], joints: usize, f: usize, j: usize) -> [f64; 3] {
    let i = (f * joints + j) * 3;
    [p[i] as f64, p[i + 1] as f64, p[i + 2] as f64]
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn norm(a: [f64; 3]) -> f64 {
    dot(a, a).sqrt()
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

/// Kinetic features `[3·joints]`: per joint (KE_horizontal m²/s², KE_vertical m²/s²,
/// energy expenditure m/s²). Needs 3 frames or more.
pub fn kinetic(p: &[f32], joints: usize, fps: f64) -> Vec<f64> {
    let frames = p.len() / (3 * joints);
    let dt = 1.0 / fps;
    let mut out = Vec::with_capacity(3 * joints);
    for j in 0..joints {
        let (mut h, mut v, mut e) = (0.0, 0.0, 0.0);
        for i in 1..frames as isize {
            let (mut vel, mut nv) = ([0.0; 3], 0);
            let (mut acc, mut na) = ([0.0; 3], 0);
            for k in -WINDOW..=WINDOW {
                let (a, b) = (i + k - 1, i + k);
                if a >= 0 && (b as usize) < frames {
                    let d = sub(at(p, joints, b as usize, j), at(p, joints, a as usize, j));
                    (0..3).for_each(|x| vel[x] += d[x]);
                    nv += 1;
                }
                if a >= 0 && ((b + 1) as usize) < frames {
                    let (p0, p1, p2) = (
                        at(p, joints, a as usize, j),
                        at(p, joints, b as usize, j),
                        at(p, joints, (b + 1) as usize, j),
                    );
                    (0..3).for_each(|x| acc[x] += (p2[x] - 2.0 * p1[x] + p0[x]) / (dt * dt));
                    na += 1;
                }
            }
            let vel = vel.map(|x| x / (nv as f64 * dt));
            h += vel[0] * vel[0] + vel[2] * vel[2];
            v += vel[1] * vel[1];
            if na > 0 {
                e += norm(acc.map(|x| x / na as f64));
            }
        }
        let n = (frames - 1) as f64;
        out.extend_from_slice(&[h / n, v / n, e / n]);
    }
    out
}

/// The joints the geometric relations name (SMPL's names), found in a skeleton by these
/// names (Bandai-Namco's, HumanML3D/SMPL's).
pub const ROLES: [(&str, &[&str]); 18] = [
    ("root", &["Hips", "pelvis", "root"]),
    ("lhip", &["UpperLeg_L", "left_hip", "lhip"]),
    ("rhip", &["UpperLeg_R", "right_hip", "rhip"]),
    ("belly", &["Spine", "spine1", "belly"]),
    ("lknee", &["LowerLeg_L", "left_knee", "lknee"]),
    ("rknee", &["LowerLeg_R", "right_knee", "rknee"]),
    ("chest", &["Chest", "spine3", "chest"]),
    ("lankle", &["Foot_L", "left_ankle", "lankle"]),
    ("rankle", &["Foot_R", "right_ankle", "rankle"]),
    ("ltoes", &["Toes_L", "left_foot", "ltoes"]),
    ("rtoes", &["Toes_R", "right_foot", "rtoes"]),
    ("neck", &["Neck", "neck"]),
    ("lshoulder", &["UpperArm_L", "left_shoulder", "lshoulder"]),
    ("rshoulder", &["UpperArm_R", "right_shoulder", "rshoulder"]),
    ("lelbow", &["LowerArm_L", "left_elbow", "lelbow"]),
    ("relbow", &["LowerArm_R", "right_elbow", "relbow"]),
    ("lwrist", &["Hand_L", "left_wrist", "lwrist"]),
    ("rwrist", &["Hand_R", "right_wrist", "rwrist"]),
];

/// A point a relation refers to: a role (index into [`ROLES`]) or a fixed one.
#[derive(Clone, Copy)]
enum P {
    J(usize),
    Zero,
    YUnit,
    MinusYUnit,
    /// (0, lowest joint height of the frame, 0)
    YMin,
}

/// Which body length a threshold is a multiple of.
#[derive(Clone, Copy)]
enum L {
    Humerus,
    Shoulders,
    Hips,
}

#[derive(Clone, Copy)]
enum Rel {
    /// velocity of p3 relative to p1 along p1→p2 > t (m/s; p4 unused, as in the published code)
    Move,
    /// velocity of p4 relative to p1 along the normal (p3−p1)×(p2−p1) > t
    NMove,
    /// signed distance of p4 from the plane through p1, p2, p3 (normal (p3−p1)×(p2−p1)) > t
    Plane,
    /// signed distance of p4 from the plane through p3 with normal p2−p1 > t
    NPlane,
    /// the angle between p1→p2 and p3→p4 within (lo, hi) degrees
    Angle(f64, f64),
    /// speed of p1 > t
    Fast,
}

const fn r(name: &str) -> P {
    let mut i = 0;
    while i < ROLES.len() {
        if eq(ROLES[i].0, name) {
            return P::J(i);
        }
        i += 1;
    }
    panic!("unknown role")
}

const fn eq(a: &str, b: &str) -> bool {
    let (a, b) = (a.as_bytes(), b.as_bytes());
    if a.len() != b.len() {
        return false;
    }
    let mut i = 0;
    while i < a.len() {
        if a[i] != b[i] {
            return false;
        }
        i += 1;
    }
    true
}

/// The 32 relations in the published order: (relation, points, threshold × length).
const RELATIONS: [(Rel, [P; 4], f64, L); 32] = {
    use Rel::*;
    use L::*;
    use P::{MinusYUnit, YMin, YUnit, Zero};
    [
        (NMove, [r("neck"), r("rhip"), r("lhip"), r("rwrist")], 1.8, Humerus),
        (NMove, [r("neck"), r("lhip"), r("rhip"), r("lwrist")], 1.8, Humerus),
        (NPlane, [r("chest"), r("neck"), r("neck"), r("rwrist")], 0.2, Humerus),
        (NPlane, [r("chest"), r("neck"), r("neck"), r("lwrist")], 0.2, Humerus),
        (Move, [r("belly"), r("chest"), r("chest"), r("rwrist")], 1.8, Humerus),
        (Move, [r("belly"), r("chest"), r("chest"), r("lwrist")], 1.8, Humerus),
        (Angle(0.0, 110.0), [r("relbow"), r("rshoulder"), r("relbow"), r("rwrist")], 0.0, Humerus),
        (Angle(0.0, 110.0), [r("lelbow"), r("lshoulder"), r("lelbow"), r("lwrist")], 0.0, Humerus),
        (NPlane, [r("lshoulder"), r("rshoulder"), r("lwrist"), r("rwrist")], 2.5, Shoulders),
        (Move, [r("lwrist"), r("rwrist"), r("rwrist"), r("lwrist")], 1.4, Humerus),
        (Move, [r("rwrist"), r("root"), r("lwrist"), r("root")], 1.4, Humerus),
        (Move, [r("lwrist"), r("root"), r("rwrist"), r("root")], 1.4, Humerus),
        (Fast, [r("rwrist"), Zero, Zero, Zero], 2.5, Humerus),
        (Fast, [r("lwrist"), Zero, Zero, Zero], 2.5, Humerus),
        (Plane, [r("root"), r("lhip"), r("ltoes"), r("rankle")], 0.38, Humerus),
        (Plane, [r("root"), r("rhip"), r("rtoes"), r("lankle")], 0.38, Humerus),
        (NPlane, [Zero, YUnit, YMin, r("rankle")], 1.2, Humerus),
        (NPlane, [Zero, YUnit, YMin, r("lankle")], 1.2, Humerus),
        (NPlane, [r("lhip"), r("rhip"), r("lankle"), r("rankle")], 2.1, Hips),
        (Angle(0.0, 110.0), [r("rknee"), r("rhip"), r("rknee"), r("rankle")], 0.0, Humerus),
        (Angle(0.0, 110.0), [r("lknee"), r("lhip"), r("lknee"), r("lankle")], 0.0, Humerus),
        (Fast, [r("rankle"), Zero, Zero, Zero], 2.5, Humerus),
        (Fast, [r("lankle"), Zero, Zero, Zero], 2.5, Humerus),
        (Angle(25.0, 180.0), [r("neck"), r("root"), r("rshoulder"), r("relbow")], 0.0, Humerus),
        (Angle(25.0, 180.0), [r("neck"), r("root"), r("lshoulder"), r("lelbow")], 0.0, Humerus),
        (Angle(50.0, 180.0), [r("neck"), r("root"), r("rhip"), r("rknee")], 0.0, Humerus),
        (Angle(50.0, 180.0), [r("neck"), r("root"), r("lhip"), r("lknee")], 0.0, Humerus),
        (Plane, [r("rankle"), r("neck"), r("lankle"), r("root")], 0.5, Humerus),
        (Angle(70.0, 110.0), [r("neck"), r("root"), Zero, YUnit], 0.0, Humerus),
        (NPlane, [Zero, MinusYUnit, YMin, r("rwrist")], -1.2, Humerus),
        (NPlane, [Zero, MinusYUnit, YMin, r("lwrist")], -1.2, Humerus),
        (Fast, [r("root"), Zero, Zero, Zero], 2.3, Humerus),
    ]
};

/// Where each of [`ROLES`] is in a skeleton of `names`; the error names the first role found
/// under none of its names.
pub fn roles(names: &[String]) -> Result<[usize; ROLES.len()], String> {
    let mut out = [0; ROLES.len()];
    for (k, (role, candidates)) in ROLES.iter().enumerate() {
        out[k] = names.iter().position(|n| candidates.iter().any(|c| c.eq_ignore_ascii_case(n))).ok_or_else(|| {
            format!("the geometric features need a `{role}` joint (one of {})", candidates.join(", "))
        })?;
    }
    Ok(out)
}

/// Geometric features `[32]` of a motion (needs 2 frames or more); `roles` from [`roles`].
pub fn geometric(p: &[f32], joints: usize, fps: f64, roles: &[usize; ROLES.len()]) -> Vec<f64> {
    let frames = p.len() / (3 * joints);
    let dt = 1.0 / fps;
    let mean_dist = |a: usize, b: usize| {
        (0..frames).map(|f| norm(sub(at(p, joints, f, roles[a]), at(p, joints, f, roles[b])))).sum::<f64>()
            / frames as f64
    };
    let idx = |name: &str| ROLES.iter().position(|r| r.0 == name).unwrap_or(0);
    let hl = mean_dist(idx("lshoulder"), idx("lelbow"));
    let sw = mean_dist(idx("lshoulder"), idx("rshoulder"));
    let hw = mean_dist(idx("lhip"), idx("rhip"));
    let mut counts = [0usize; 32];
    for f in 1..frames {
        let ymin = (0..joints).map(|j| at(p, joints, f, j)[1]).fold(f64::INFINITY, f64::min);
        let pt = |q: P, f: usize| match q {
            P::J(k) => at(p, joints, f, roles[k]),
            P::Zero => [0.0; 3],
            P::YUnit => [0.0, 1.0, 0.0],
            P::MinusYUnit => [0.0, -1.0, 0.0],
            P::YMin => [0.0, ymin, 0.0],
        };
        for (k, (rel, q, mult, len)) in RELATIONS.iter().enumerate() {
            let t = mult
                * match len {
                    L::Humerus => hl,
                    L::Shoulders => sw,
                    L::Hips => hw,
                };
            let [a, b, c, d] = q.map(|q| pt(q, f));
            let [pa, _, pc, pd] = q.map(|q| pt(q, f - 1));
            let holds = match rel {
                Rel::Move => {
                    let v = sub(sub(c, a), sub(pc, pa));
                    dot(v, sub(b, a)) / norm(sub(b, a)) / dt > t
                }
                Rel::NMove => {
                    let v = sub(sub(d, a), sub(pd, pa));
                    let n = cross(sub(c, a), sub(b, a));
                    dot(v, n) / norm(n) / dt > t
                }
                Rel::Plane => {
                    let n = cross(sub(c, a), sub(b, a));
                    dot(n, sub(d, a)) / norm(n) > t
                }
                Rel::NPlane => {
                    let n = sub(b, a);
                    dot(n, sub(d, c)) / norm(n) > t
                }
                Rel::Angle(lo, hi) => {
                    let (u, w) = (sub(b, a), sub(d, c));
                    let angle = (dot(u, w) / (norm(u) * norm(w))).clamp(-1.0, 1.0).acos().to_degrees();
                    angle > *lo && angle < *hi
                }
                Rel::Fast => norm(sub(a, pa)) / dt > t,
            };
            counts[k] += holds as usize;
        }
    }
    counts.iter().map(|&c| c as f64 / (frames - 1).max(1) as f64).collect()
}
