//! URDF (ROS's robot description) → a [`Robot`]: links become bodies, joints the moving or
//! fixed links between them. Read with `roxmltree` (a small, well-kept read-only XML parser
//! with no dependencies of its own: URDF needs elements and attributes, nothing more, and the
//! tree it builds is bounded by the file, which is capped before it is read).
//!
//! What is read: `<link name>`, `<joint name type>` with `<parent link>`, `<child link>`,
//! `<origin xyz rpy>`, `<axis xyz>`, `<limit lower upper velocity>`. Visuals, collisions,
//! inertials and `<mimic>` are ignored (a mimic joint is retargeted as an independent one). A
//! `floating` joint from an undeclared link (`world`) is dropped: its child is the base.

use super::description::{Joint, Robot, RobotError, MAX_LINKS};
use mofusion_core::robot::transform::{norm, scale, Vec3};
use mofusion_core::robot::{Body, JointKind, Transform};
use std::collections::HashMap;

/// Parse URDF text.
pub fn parse(text: &str) -> Result<Robot, RobotError> {
    let doc = super::description::xml(text)?;
    let root = super::description::top(&doc, "robot")?;
    let name = root.attribute("name").unwrap_or("robot").to_string();
    let (links, index) = link_names(&root)?;
    let parent_of = parent_joints(&root, &links, &index)?;
    let order = tree_order(&links, &parent_of)?;
    let (bodies, joints) = bodies_and_joints(&order, &parent_of);
    mofusion_core::robot::kinematics::check_tree(&bodies, joints.len()).map_err(|e| match e {
        mofusion_core::Error::Request { reason, .. } => RobotError::new(reason.to_string()),
        e => RobotError::new(e.to_string()),
    })?;
    Ok(Robot { name, body_names: order.iter().map(|&l| links[l].to_string()).collect(), bodies, joints })
}

/// The links' names in file order and each one's index.
fn link_names<'d>(root: &roxmltree::Node<'d, 'd>) -> Result<(Vec<&'d str>, HashMap<&'d str, usize>), RobotError> {
    let mut links: Vec<&str> = Vec::new();
    let mut index: HashMap<&str, usize> = HashMap::new();
    for link in root.children().filter(|n| n.has_tag_name("link")) {
        let n = link.attribute("name").ok_or_else(|| RobotError::new("a <link> has no name".into()))?;
        if index.insert(n, links.len()).is_some() {
            return Err(RobotError::new(format!("link `{n}` is declared twice")));
        }
        links.push(n);
        if links.len() > MAX_LINKS {
            return Err(RobotError::new(format!("more than {MAX_LINKS} links")));
        }
    }
    if links.is_empty() {
        return Err(RobotError::new("no <link>".into()));
    }
    Ok((links, index))
}

/// Each link's parent link and the joint that carries it (None: a base), every joint checked.
fn parent_joints(
    root: &roxmltree::Node,
    links: &[&str],
    index: &HashMap<&str, usize>,
) -> Result<Vec<Option<(usize, Parsed)>>, RobotError> {
    let mut parent_of: Vec<Option<(usize, Parsed)>> = (0..links.len()).map(|_| None).collect();
    let mut joints_seen = 0;
    for (order, joint) in root.children().filter(|n| n.has_tag_name("joint")).enumerate() {
        joints_seen += 1;
        if joints_seen > MAX_LINKS {
            return Err(RobotError::new(format!("more than {MAX_LINKS} joints")));
        }
        let jname = joint.attribute("name").ok_or_else(|| RobotError::new("a <joint> has no name".into()))?;
        let what = |reason: String| RobotError::new(format!("joint `{jname}`: {reason}"));
        let link_of = |tag: &str| -> Result<&str, RobotError> {
            joint
                .children()
                .find(|n| n.has_tag_name(tag))
                .and_then(|n| n.attribute("link"))
                .ok_or_else(|| what(format!("no <{tag} link=…>")))
        };
        let (parent, child) = (link_of("parent")?, link_of("child")?);
        let kind = joint.attribute("type").ok_or_else(|| what("no type".into()))?;
        if kind == "floating" && !index.contains_key(parent) {
            continue;
        }
        let p = *index.get(parent).ok_or_else(|| what(format!("its parent link `{parent}` is not declared")))?;
        let c = *index.get(child).ok_or_else(|| what(format!("its child link `{child}` is not declared")))?;
        if p == c {
            return Err(what(format!("link `{parent}` is its own parent")));
        }
        let parsed = parse_joint(jname, kind, &joint, order).map_err(what)?;
        if parent_of[c].is_some() {
            return Err(RobotError::new(format!("link `{child}` has two parent joints (a robot is a tree)")));
        }
        parent_of[c] = Some((p, parsed));
    }
    Ok(parent_of)
}

/// The links breadth first from the one base, children in file order: a tree or an error
/// naming the cycle or the second base.
fn tree_order(links: &[&str], parent_of: &[Option<(usize, Parsed)>]) -> Result<Vec<usize>, RobotError> {
    let roots: Vec<usize> = (0..links.len()).filter(|&i| parent_of[i].is_none()).collect();
    let base = match roots.as_slice() {
        [b] => *b,
        [] => return Err(RobotError::new("every link has a parent: the joints form a cycle".into())),
        many => {
            let names: Vec<&str> = many.iter().take(4).map(|&i| links[i]).collect();
            return Err(RobotError::new(format!(
                "{} links have no parent ({}…): a robot has one base",
                many.len(),
                names.join(", ")
            )));
        }
    };
    // breadth first from the base, children in file order
    let mut children: Vec<Vec<usize>> = vec![Vec::new(); links.len()];
    for (c, entry) in parent_of.iter().enumerate() {
        if let Some((p, _)) = entry {
            children[*p].push(c);
        }
    }
    let mut order = vec![base];
    let mut at = 0;
    while at < order.len() {
        order.extend(children[order[at]].iter().copied());
        at += 1;
    }
    if order.len() < links.len() {
        let lost = (0..links.len()).find(|i| !order.contains(i)).unwrap_or(0);
        return Err(RobotError::new(format!(
            "link `{}` is not connected to the base `{}` (a cycle)",
            links[lost], links[base]
        )));
    }
    Ok(order)
}

/// The bodies in tree order and the moving joints, numbered in file order as MuJoCo and ROS
/// list them.
fn bodies_and_joints(order: &[usize], parent_of: &[Option<(usize, Parsed)>]) -> (Vec<Body>, Vec<Joint>) {
    let mut body_of = vec![0usize; parent_of.len()];
    for (b, &l) in order.iter().enumerate() {
        body_of[l] = b;
    }
    let mut moving: Vec<(usize, usize)> = Vec::new(); // (file order, body)
    let mut bodies = Vec::with_capacity(order.len());
    for (b, &l) in order.iter().enumerate() {
        bodies.push(match &parent_of[l] {
            None => Body {
                parent: None,
                origin: Transform::IDENTITY,
                kind: JointKind::Fixed,
                axis: [1.0, 0.0, 0.0],
                dof: 0,
            },
            Some((p, j)) => {
                if j.kind != JointKind::Fixed {
                    moving.push((j.order, b));
                }
                Body { parent: Some(body_of[*p]), origin: j.origin, kind: j.kind, axis: j.axis, dof: 0 }
            }
        });
    }
    moving.sort();
    let mut joints = Vec::with_capacity(moving.len());
    for (dof, &(_, b)) in moving.iter().enumerate() {
        bodies[b].dof = dof;
        let (_, j) = parent_of[order[b]].as_ref().expect("a moving body has a joint");
        joints.push(Joint { name: j.name.clone(), body: b, lower: j.lower, upper: j.upper, velocity: j.velocity });
    }
    (bodies, joints)
}

struct Parsed {
    name: String,
    order: usize,
    kind: JointKind,
    origin: Transform,
    axis: Vec3,
    lower: f64,
    upper: f64,
    velocity: f64,
}

fn parse_joint(name: &str, kind: &str, joint: &roxmltree::Node, order: usize) -> Result<Parsed, String> {
    let kind = match kind {
        "fixed" => JointKind::Fixed,
        "revolute" | "continuous" => JointKind::Revolute,
        "prismatic" => JointKind::Prismatic,
        other => {
            return Err(format!(
                "type `{other}` is not one a retargeter moves (fixed, revolute, continuous, prismatic)"
            ))
        }
    };
    let child = |tag: &str| joint.children().find(|n| n.has_tag_name(tag));
    let origin = match child("origin") {
        None => Transform::IDENTITY,
        Some(o) => {
            Transform::from_xyz_rpy(vec3(o.attribute("xyz"), "origin xyz")?, vec3(o.attribute("rpy"), "origin rpy")?)
        }
    };
    let axis = match child("axis") {
        None => [1.0, 0.0, 0.0],
        Some(a) => vec3(a.attribute("xyz"), "axis xyz")?,
    };
    let length = norm(&axis);
    if kind != JointKind::Fixed && length < 1e-9 {
        return Err("its axis is zero".into());
    }
    let axis = if length > 0.0 { scale(&axis, 1.0 / length) } else { axis };
    let limit = child("limit");
    let number = |attr: &str| -> Result<Option<f64>, String> {
        match limit.and_then(|l| l.attribute(attr)) {
            None => Ok(None),
            Some(s) => match s.trim().parse::<f64>() {
                Ok(v) if v.is_finite() => Ok(Some(v)),
                _ => Err(format!("limit {attr} `{s}` is not a finite number")),
            },
        }
    };
    let (lower, upper, velocity) = (number("lower")?, number("upper")?, number("velocity")?);
    let (lower, upper) = match (kind, lower, upper) {
        (JointKind::Fixed, ..) => (0.0, 0.0),
        _ if joint.attribute("type") == Some("continuous") => (f64::NEG_INFINITY, f64::INFINITY),
        (_, Some(l), Some(u)) => (l, u),
        _ => return Err("a revolute or prismatic joint needs <limit lower upper>".into()),
    };
    if lower > upper {
        return Err(format!("limit lower {lower} is above upper {upper}"));
    }
    let velocity = match (kind, velocity) {
        (JointKind::Fixed, _) => 0.0,
        (_, Some(v)) if v > 0.0 => v,
        (_, Some(v)) => return Err(format!("limit velocity {v} must be above 0")),
        (_, None) => return Err("no <limit velocity> (the retargeter keeps every joint within it)".into()),
    };
    Ok(Parsed { name: name.to_string(), order, kind, origin, axis, lower, upper, velocity })
}

fn vec3(text: Option<&str>, what: &str) -> Result<Vec3, String> {
    let Some(text) = text else { return Ok([0.0; 3]) };
    let values: Vec<&str> = text.split_whitespace().collect();
    if values.len() != 3 {
        return Err(format!("{what} `{text}` is not three numbers"));
    }
    let mut out = [0.0; 3];
    for (o, s) in out.iter_mut().zip(&values) {
        *o = s
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite() && v.abs() <= 1e6)
            .ok_or_else(|| format!("{what} `{text}` is not three finite numbers (|v| ≤ 1e6)"))?;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    const TWO_LINKS: &str = r#"<robot name="arm">
      <link name="base"/><link name="upper"/>
      <joint name="shoulder" type="revolute"><parent link="base"/><child link="upper"/>
        <origin xyz="0 0 0.5" rpy="0 0 0"/><axis xyz="0 1 0"/>
        <limit lower="-1" upper="1" velocity="3"/></joint>
    </robot>"#;

    fn error(text: &str) -> String {
        parse(text).unwrap_err().0
    }

    #[test]
    fn reads_a_two_link_arm() {
        let r = parse(TWO_LINKS).unwrap();
        assert_eq!(r.name, "arm");
        assert_eq!(r.body_names, ["base", "upper"]);
        assert_eq!(r.joints, [Joint { name: "shoulder".into(), body: 1, lower: -1.0, upper: 1.0, velocity: 3.0 }]);
        assert_eq!(r.bodies[1].origin.t, [0.0, 0.0, 0.5]);
        assert_eq!(r.bodies[1].axis, [0.0, 1.0, 0.0]);
    }

    #[test]
    fn the_shipped_robots_read() {
        let g1 = parse(include_str!("../../../robots/unitree_g1/g1_29dof_rev_1_0.urdf")).unwrap();
        assert_eq!((g1.joints.len(), g1.body_names[0].as_str()), (29, "pelvis"));
        assert_eq!(g1.joints[0].name, "left_hip_pitch_joint");
        let h1 = parse(include_str!("../../../robots/unitree_h1/h1.urdf")).unwrap();
        assert_eq!(h1.joints.len(), 19);
    }

    /// The crafted set of SECURITY.md: each bad file gets an error that names the problem.
    #[test]
    fn bad_robot_files_are_refused_by_name() {
        let missing_child = TWO_LINKS.replace(r#"<child link="upper"/>"#, "");
        assert_eq!(error(&missing_child), "joint `shoulder`: no <child link=…>");
        let unknown = TWO_LINKS.replace(r#"<child link="upper"/>"#, r#"<child link="forearm"/>"#);
        assert_eq!(error(&unknown), "joint `shoulder`: its child link `forearm` is not declared");
        let cycle = TWO_LINKS.replace(
            "</robot>",
            r#"<joint name="back" type="fixed"><parent link="upper"/><child link="base"/></joint></robot>"#,
        );
        assert_eq!(error(&cycle), "every link has a parent: the joints form a cycle");
        let zero_axis = TWO_LINKS.replace(r#"<axis xyz="0 1 0"/>"#, r#"<axis xyz="0 0 0"/>"#);
        assert_eq!(error(&zero_axis), "joint `shoulder`: its axis is zero");
        let nan = TWO_LINKS.replace(r#"lower="-1""#, r#"lower="NaN""#);
        assert_eq!(error(&nan), "joint `shoulder`: limit lower `NaN` is not a finite number");
        let crossed = TWO_LINKS.replace(r#"lower="-1" upper="1""#, r#"lower="1" upper="-1""#);
        assert_eq!(error(&crossed), "joint `shoulder`: limit lower 1 is above upper -1");
        let no_velocity = TWO_LINKS.replace(r#" velocity="3""#, "");
        assert!(error(&no_velocity).contains("no <limit velocity>"), "{}", error(&no_velocity));
        let links: String = (0..10_000).map(|i| format!(r#"<link name="l{i}"/>"#)).collect();
        assert_eq!(error(&format!(r#"<robot name="r">{links}</robot>"#)), "more than 1024 links");
        let two_parents = TWO_LINKS.replace(
            "</robot>",
            r#"<link name="x"/><joint name="j2" type="fixed"><parent link="x"/><child link="upper"/></joint></robot>"#,
        );
        assert_eq!(error(&two_parents), "link `upper` has two parent joints (a robot is a tree)");
        assert!(error("<robot").starts_with("not XML"), "{}", error("<robot"));
        assert_eq!(error("<model/>"), "the top element is <model>, not <robot>");
        let bad_xyz = TWO_LINKS.replace(r#"xyz="0 0 0.5""#, r#"xyz="0 0""#);
        assert_eq!(error(&bad_xyz), "joint `shoulder`: origin xyz `0 0` is not three numbers");
        let planar = TWO_LINKS.replace(r#"type="revolute""#, r#"type="planar""#);
        assert!(error(&planar).contains("type `planar`"), "{}", error(&planar));
        let deep: String = (0..40)
            .map(|i| {
                format!(
                    r#"<link name="l{}"/><joint name="j{i}" type="fixed"><parent link="l{i}"/><child link="l{}"/></joint>"#,
                    i + 1,
                    i + 1
                )
            })
            .collect();
        assert_eq!(
            error(&format!(r#"<robot name="r"><link name="l0"/>{deep}</robot>"#)),
            "a chain is deeper than 32 bodies"
        );
    }

    /// A stand-in for the fuzz target where libFuzzer is not at hand: 3,000 seeded mutations
    /// of G1's URDF (bytes changed, cut, repeated) each parse or are refused with a message,
    /// never a panic.
    #[test]
    fn mutated_robot_files_parse_or_are_refused_never_panic() {
        let base = include_str!("../../../robots/unitree_g1/g1_29dof_rev_1_0.urdf").as_bytes();
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        let (mut parsed, mut refused) = (0, 0);
        for _ in 0..3000 {
            let mut b = base.to_vec();
            for _ in 0..1 + next() % 4 {
                let at = (next() % b.len() as u64) as usize;
                match next() % 3 {
                    0 => b[at] = b"<>/=\"0.-e9 x"[(next() % 12) as usize],
                    1 => b.truncate(at.max(1)),
                    _ => {
                        let end = (at + (next() % 200) as usize).min(b.len());
                        let piece = b[at..end].to_vec();
                        b.splice(at..at, piece);
                    }
                }
            }
            let Ok(text) = std::str::from_utf8(&b) else { continue };
            match parse(text) {
                Ok(r) => {
                    assert!(r.bodies.len() <= MAX_LINKS);
                    parsed += 1;
                }
                Err(e) => {
                    assert!(!e.0.is_empty());
                    refused += 1;
                }
            }
        }
        assert!(parsed > 0 && refused > 1000, "{parsed} parsed, {refused} refused");
    }
}
