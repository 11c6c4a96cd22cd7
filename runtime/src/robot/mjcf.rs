//! MuJoCo MJCF → a [`Robot`], for the subset a kinematic tree shares with URDF: nested
//! `<body name pos quat|euler>` under `<worldbody>` (one top-level body: the base), `<joint
//! name type pos axis range>` (`hinge`, `slide`; a `free` joint marks the base), `<compiler
//! angle eulerseq>`. Refused with a message: `<default>` classes and `class=` (their values
//! would be silently missed), `<include>`, and orientations other than `quat` and `euler`.
//! MJCF has no joint velocity limits: its joints get none (infinite), so the retargeter bounds
//! them by their ranges only — give a URDF where the limits matter.

use super::description::{Joint, Robot, RobotError, MAX_LINKS};
use mofusion_core::robot::transform::{from_quaternion, mat_mul, norm, rot_axis, scale, Mat3, Vec3, IDENTITY};
use mofusion_core::robot::{Body, JointKind, Transform};

struct Settings {
    degrees: bool,
    eulerseq: [usize; 3],
    intrinsic: bool,
}

/// Parse MJCF text.
pub fn parse(text: &str) -> Result<Robot, RobotError> {
    let doc = super::description::xml(text)?;
    let root = super::description::top(&doc, "mujoco")?;
    if let Some(n) = root
        .descendants()
        .find(|n| n.has_tag_name("default") || n.has_tag_name("include") || n.attribute("class").is_some())
    {
        return Err(RobotError::new(format!(
            "<{}>: default classes and includes are not read (expand them, or give the URDF)",
            n.tag_name().name()
        )));
    }
    let mut s = Settings { degrees: true, eulerseq: [0, 1, 2], intrinsic: true };
    if let Some(c) = root.children().find(|n| n.has_tag_name("compiler")) {
        match c.attribute("angle") {
            Some("radian") => s.degrees = false,
            Some("degree") | None => {}
            Some(o) => return Err(RobotError::new(format!("compiler angle `{o}`"))),
        }
        if let Some(seq) = c.attribute("eulerseq") {
            let b = seq.as_bytes();
            let axis = |c: u8| match c.to_ascii_lowercase() {
                b'x' => Some(0),
                b'y' => Some(1),
                b'z' => Some(2),
                _ => None,
            };
            match (
                b.len(),
                b.first().and_then(|&c| axis(c)),
                b.get(1).and_then(|&c| axis(c)),
                b.get(2).and_then(|&c| axis(c)),
            ) {
                (3, Some(a), Some(bb), Some(cc)) => {
                    s.eulerseq = [a, bb, cc];
                    s.intrinsic = b[0].is_ascii_lowercase();
                }
                _ => return Err(RobotError::new(format!("compiler eulerseq `{seq}`"))),
            }
        }
    }
    let world = root
        .children()
        .find(|n| n.has_tag_name("worldbody"))
        .ok_or_else(|| RobotError::new("no <worldbody>".into()))?;
    let tops: Vec<_> = world.children().filter(|n| n.has_tag_name("body")).collect();
    let [base] = tops.as_slice() else {
        return Err(RobotError::new(format!("<worldbody> holds {} bodies; a robot has one base", tops.len())));
    };
    let mut robot = Robot {
        name: root.attribute("model").unwrap_or("robot").to_string(),
        bodies: vec![],
        body_names: vec![],
        joints: vec![],
    };
    add_body(&mut robot, base, None, &s, 0)?;
    mofusion_core::robot::kinematics::check_tree(&robot.bodies, robot.joints.len()).map_err(|e| match e {
        mofusion_core::Error::Request { reason, .. } => RobotError::new(reason.to_string()),
        e => RobotError::new(e.to_string()),
    })?;
    Ok(robot)
}

fn add_body(
    r: &mut Robot,
    node: &roxmltree::Node,
    parent: Option<usize>,
    s: &Settings,
    depth: usize,
) -> Result<(), RobotError> {
    let name = node.attribute("name").unwrap_or("").to_string();
    let what = |reason: String| RobotError::new(format!("body `{name}`: {reason}"));
    if depth > mofusion_core::robot::MAX_DEPTH {
        return Err(RobotError::new("a chain is deeper than 32 bodies".into()));
    }
    let origin =
        Transform { r: orientation(node, s).map_err(what)?, t: vec3(node.attribute("pos"), "pos").map_err(what)? };
    let joints: Vec<_> = node.children().filter(|n| n.has_tag_name("joint") || n.has_tag_name("freejoint")).collect();
    let moving: Vec<_> =
        joints.iter().filter(|j| !(j.has_tag_name("freejoint") || j.attribute("type") == Some("free"))).collect();
    if parent.is_none() && moving.len() != joints.len() && !moving.is_empty() {
        return Err(what("a free base with other joints".into()));
    }
    if parent.is_some() && moving.len() != joints.len() {
        return Err(what("a free joint below the base".into()));
    }
    // a body of k joints: k bodies on one frame, each carrying one joint (the last named as the body)
    let mut at = parent;
    let count = moving.len().max(1);
    for i in 0..count {
        if r.bodies.len() >= MAX_LINKS {
            return Err(RobotError::new(format!("more than {MAX_LINKS} bodies")));
        }
        let b = r.bodies.len();
        let here = if i == 0 { origin } else { Transform::IDENTITY };
        let body = match (at, moving.get(i)) {
            (None, _) => Body {
                parent: None,
                origin: Transform::IDENTITY,
                kind: JointKind::Fixed,
                axis: [1.0, 0.0, 0.0],
                dof: 0,
            },
            (Some(p), None) => {
                Body { parent: Some(p), origin: here, kind: JointKind::Fixed, axis: [1.0, 0.0, 0.0], dof: 0 }
            }
            (Some(p), Some(j)) => {
                let (jname, kind, axis, lower, upper) = hinge_or_slide(j, s)?;
                r.joints.push(Joint { name: jname, body: b, lower, upper, velocity: f64::INFINITY });
                Body { parent: Some(p), origin: here, kind, axis, dof: r.joints.len() - 1 }
            }
        };
        r.bodies.push(body);
        r.body_names.push(if i + 1 == count { name.clone() } else { format!("{name}#{i}") });
        at = Some(b);
    }
    for child in node.children().filter(|n| n.has_tag_name("body")) {
        add_body(r, &child, at, s, depth + 1)?;
    }
    Ok(())
}

/// A hinge or slide joint: its name, kind, unit axis and limits (radians or metres; none when
/// it has no range or is not limited).
fn hinge_or_slide(j: &roxmltree::Node, s: &Settings) -> Result<(String, JointKind, Vec3, f64, f64), RobotError> {
    let jname = j.attribute("name").unwrap_or("").to_string();
    let jwhat = |reason: String| RobotError::new(format!("joint `{jname}`: {reason}"));
    if j.attribute("pos").is_some_and(|p| vec3(Some(p), "pos").map(|v| norm(&v) > 1e-9).unwrap_or(true)) {
        return Err(jwhat("a joint away from its body's origin is not read".into()));
    }
    let kind = match j.attribute("type").unwrap_or("hinge") {
        "hinge" => JointKind::Revolute,
        "slide" => JointKind::Prismatic,
        other => return Err(jwhat(format!("type `{other}` (hinge and slide are read)"))),
    };
    let axis = vec3(Some(j.attribute("axis").unwrap_or("0 0 1")), "axis").map_err(jwhat)?;
    let l = norm(&axis);
    if l < 1e-9 {
        return Err(jwhat("its axis is zero".into()));
    }
    let (lower, upper) = match (j.attribute("range"), j.attribute("limited")) {
        (_, Some("false")) | (None, _) => (f64::NEG_INFINITY, f64::INFINITY),
        (Some(range), _) => {
            let v: Vec<f64> = range.split_whitespace().map(|x| x.parse::<f64>().unwrap_or(f64::NAN)).collect();
            let k = if s.degrees && kind == JointKind::Revolute { core::f64::consts::PI / 180.0 } else { 1.0 };
            match v.as_slice() {
                [a, b] if a.is_finite() && b.is_finite() && a <= b => (a * k, b * k),
                _ => return Err(jwhat(format!("range `{range}` is not two finite numbers, lower first"))),
            }
        }
    };
    Ok((jname, kind, scale(&axis, 1.0 / l), lower, upper))
}

fn orientation(node: &roxmltree::Node, s: &Settings) -> Result<Mat3, String> {
    if let Some(o) = ["axisangle", "xyaxes", "zaxis"].iter().find(|a| node.attribute(**a).is_some()) {
        return Err(format!("orientation `{o}` is not read (give quat or euler)"));
    }
    if let Some(q) = node.attribute("quat") {
        let v: Vec<f64> = q.split_whitespace().map(|x| x.parse::<f64>().unwrap_or(f64::NAN)).collect();
        let [w, x, y, z] = v.as_slice() else { return Err(format!("quat `{q}` is not four numbers")) };
        let n = (w * w + x * x + y * y + z * z).sqrt();
        if !(n.is_finite() && n > 1e-9) {
            return Err(format!("quat `{q}` is not a rotation"));
        }
        return Ok(from_quaternion(&[w / n, x / n, y / n, z / n]));
    }
    if let Some(e) = node.attribute("euler") {
        let v = vec3(Some(e), "euler")?;
        let k = if s.degrees { core::f64::consts::PI / 180.0 } else { 1.0 };
        let mut m = IDENTITY;
        for (i, &a) in s.eulerseq.iter().enumerate() {
            let mut axis = [0.0; 3];
            axis[a] = 1.0;
            let r = rot_axis(axis, v[i] * k);
            // intrinsic (moving axes): post-multiply; extrinsic (fixed axes): pre-multiply
            m = if s.intrinsic { mat_mul(&m, &r) } else { mat_mul(&r, &m) };
        }
        return Ok(m);
    }
    Ok(IDENTITY)
}

fn vec3(text: Option<&str>, what: &str) -> Result<Vec3, String> {
    let Some(text) = text else { return Ok([0.0; 3]) };
    let v: Vec<f64> = text.split_whitespace().map(|x| x.parse::<f64>().unwrap_or(f64::NAN)).collect();
    match v.as_slice() {
        [a, b, c] if [a, b, c].iter().all(|x| x.is_finite() && x.abs() <= 1e6) => Ok([*a, *b, *c]),
        _ => Err(format!("{what} `{text}` is not three finite numbers")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mofusion_core::robot::kinematics::forward;

    /// G1's MJCF and its URDF describe one robot: the same joints in the same order, the same
    /// ranges, and at random poses the same place for every joint's body.
    #[test]
    fn g1_from_mjcf_is_g1_from_urdf() {
        let m = parse(include_str!("../../../robots/unitree_g1/g1_29dof_rev_1_0.xml")).unwrap();
        let u = super::super::urdf::parse(include_str!("../../../robots/unitree_g1/g1_29dof_rev_1_0.urdf")).unwrap();
        let names = |r: &Robot| r.joints.iter().map(|j| j.name.clone()).collect::<Vec<_>>();
        assert_eq!(names(&m), names(&u));
        for (a, b) in m.joints.iter().zip(&u.joints) {
            assert!((a.lower - b.lower).abs() < 1e-5 && (a.upper - b.upper).abs() < 1e-5, "{a:?} {b:?}");
        }
        let (mut pm, mut pu) = (vec![Transform::IDENTITY; m.bodies.len()], vec![Transform::IDENTITY; u.bodies.len()]);
        let root = Transform::from_xyz_rpy([0.1, -0.2, 0.8], [0.1, 0.2, 0.3]);
        let mut worst = 0.0f64;
        for k in 0..5 {
            let q: Vec<f64> = u
                .joints
                .iter()
                .enumerate()
                .map(|(i, j)| {
                    let t = ((i * 7 + k * 13) % 11) as f64 / 10.0;
                    j.lower + (j.upper - j.lower) * t
                })
                .collect();
            forward(&m.bodies, &root, &q, &mut pm).unwrap();
            forward(&u.bodies, &root, &q, &mut pu).unwrap();
            for j in &u.joints {
                let (a, b) = (pu[j.body].t, pm[m.joints.iter().find(|x| x.name == j.name).unwrap().body].t);
                worst = worst.max(((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt());
            }
        }
        assert!(worst < 1e-4, "joint origins differ by {worst} m");
    }

    #[test]
    fn what_is_not_read_is_refused_by_name() {
        let e = |t: &str| parse(t).unwrap_err().0;
        assert_eq!(e("<robot/>"), "the top element is <robot>, not <mujoco>");
        assert!(
            e(r#"<mujoco><default><joint damping="1"/></default><worldbody/></mujoco>"#).contains("default classes")
        );
        assert_eq!(e("<mujoco><worldbody/></mujoco>"), "<worldbody> holds 0 bodies; a robot has one base");
        let axis = r#"<mujoco><worldbody><body name="a"><freejoint/><body name="b"><joint name="j" axis="0 0 0" range="-1 1"/></body></body></worldbody></mujoco>"#;
        assert_eq!(e(axis), "joint `j`: its axis is zero");
        let range = axis.replace(r#"axis="0 0 0" range="-1 1""#, r#"range="1 -1""#);
        assert_eq!(e(&range), "joint `j`: range `1 -1` is not two finite numbers, lower first");
    }
}
