//! BVH text → [`Bvh`], every size bounded before it is used.

use super::{Bvh, BvhError, Channel, MAX_JOINTS, MAX_VALUES};

fn syntax(s: impl Into<String>) -> BvhError {
    BvhError::Syntax(s.into())
}

fn number(tok: Option<&str>, what: &str) -> Result<f64, BvhError> {
    let t = tok.ok_or_else(|| syntax(format!("the file ends inside {what}")))?;
    let v: f64 = t.parse().map_err(|_| syntax(format!("{what}: {t:?} is not a number")))?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(syntax(format!("{what}: {t} is not finite")))
    }
}

fn channels(joint: &str, names: &[&str]) -> Result<Vec<Channel>, BvhError> {
    let bad = |reason: String| BvhError::Channels { joint: joint.to_string(), reason };
    if names.len() > 6 {
        return Err(bad(format!("{} channels (at most 6)", names.len())));
    }
    let mut out: Vec<Channel> = Vec::with_capacity(names.len());
    for n in names {
        let axis = match n.as_bytes().first() {
            Some(b'X') => 0,
            Some(b'Y') => 1,
            Some(b'Z') => 2,
            _ => return Err(bad(format!("unknown channel {n:?}"))),
        };
        let c = match &n[1..] {
            "position" => Channel::Position(axis),
            "rotation" => Channel::Rotation(axis),
            _ => return Err(bad(format!("unknown channel {n:?}"))),
        };
        if out.contains(&c) {
            return Err(bad(format!("{n} twice")));
        }
        out.push(c);
    }
    Ok(out)
}

/// Parse a BVH file's text.
pub fn parse(text: &str) -> Result<Bvh, BvhError> {
    let mut t = text.split_ascii_whitespace();
    if t.next() != Some("HIERARCHY") {
        return Err(syntax("it does not start with HIERARCHY"));
    }
    let mut b = Bvh {
        names: vec![],
        parents: vec![],
        offsets: vec![],
        channels: vec![],
        end_sites: vec![],
        frame_time: 0.0,
        frames: 0,
        motion: vec![],
    };
    hierarchy(&mut t, &mut b)?;
    let (frame_time, frames, motion) = motion_values(t, b.width())?;
    b.frame_time = frame_time;
    b.frames = frames;
    b.motion = motion;
    Ok(b)
}

/// The joints of HIERARCHY into `b`: names, parents, offsets, channels and end sites.
fn hierarchy<'t>(t: &mut impl Iterator<Item = &'t str>, b: &mut Bvh) -> Result<(), BvhError> {
    // the stack holds the open joints; None for an End Site
    let mut stack: Vec<Option<usize>> = vec![];
    loop {
        let tok = t.next().ok_or_else(|| syntax("the file ends inside HIERARCHY"))?;
        match tok {
            "ROOT" | "JOINT" => {
                if (tok == "ROOT") != b.names.is_empty() || (tok == "JOINT" && stack.is_empty()) {
                    return Err(syntax(format!("{tok} where it cannot be (one ROOT, then JOINTs inside it)")));
                }
                if b.names.len() == MAX_JOINTS {
                    return Err(BvhError::Limit(format!("more than {MAX_JOINTS} joints")));
                }
                let name = t.next().ok_or_else(|| syntax("a joint without a name"))?;
                let parent = match stack.last() {
                    Some(Some(p)) => *p as i64,
                    Some(None) => return Err(syntax(format!("joint {name} inside an End Site"))),
                    None => -1,
                };
                b.names.push(name.to_string());
                b.parents.push(parent);
                b.offsets.push([0.0; 3]);
                b.channels.push(vec![]);
                b.end_sites.push(None);
                if t.next() != Some("{") {
                    return Err(syntax(format!("joint {name} is not followed by {{")));
                }
                stack.push(Some(b.names.len() - 1));
            }
            "End" => {
                if t.next() != Some("Site") || t.next() != Some("{") {
                    return Err(syntax("End not followed by Site {"));
                }
                stack.push(None);
            }
            "OFFSET" => {
                let xyz = [number(t.next(), "OFFSET")?, number(t.next(), "OFFSET")?, number(t.next(), "OFFSET")?];
                match stack.last() {
                    Some(Some(j)) => b.offsets[*j] = xyz,
                    Some(None) => {
                        if let Some(Some(j)) = stack.iter().rev().nth(1) {
                            b.end_sites[*j] = Some(xyz);
                        }
                    }
                    None => return Err(syntax("OFFSET outside a joint")),
                }
            }
            "CHANNELS" => {
                let Some(Some(j)) = stack.last().copied() else { return Err(syntax("CHANNELS outside a joint")) };
                let n = number(t.next(), "CHANNELS")?;
                if !(0.0..=6.0).contains(&n) || n.fract() != 0.0 {
                    return Err(BvhError::Channels { joint: b.names[j].clone(), reason: format!("{n} channels") });
                }
                let names: Vec<&str> = (0..n as usize).filter_map(|_| t.next()).collect();
                if names.len() < n as usize {
                    return Err(syntax("the file ends inside CHANNELS"));
                }
                b.channels[j] = channels(&b.names[j], &names)?;
            }
            "}" => {
                stack.pop().ok_or_else(|| syntax("an unmatched }"))?;
                if stack.is_empty() {
                    break;
                }
            }
            other => return Err(syntax(format!("unexpected {other:?} in HIERARCHY"))),
        }
    }
    Ok(())
}

/// MOTION: the frame time, the frame count and every value (`width` a frame), each bounded.
fn motion_values<'t>(mut t: impl Iterator<Item = &'t str>, width: usize) -> Result<(f64, usize, Vec<f64>), BvhError> {
    if t.next() != Some("MOTION") || t.next() != Some("Frames:") {
        return Err(syntax("no MOTION / Frames: after the hierarchy"));
    }
    let frames = number(t.next(), "Frames:")?;
    if t.next() != Some("Frame") || t.next() != Some("Time:") {
        return Err(syntax("no Frame Time: after Frames:"));
    }
    let frame_time = number(t.next(), "Frame Time:")?;
    if frame_time <= 0.0 || frame_time > 10.0 {
        return Err(BvhError::Limit(format!("Frame Time {frame_time} s is not in (0, 10]")));
    }
    if frames < 0.0 || frames.fract() != 0.0 || frames > MAX_VALUES as f64 {
        return Err(BvhError::Limit(format!("Frames: {frames} is not a count up to {MAX_VALUES}")));
    }
    let frames = frames as usize;
    let mut motion = Vec::new();
    for tok in t {
        if motion.len() == MAX_VALUES {
            return Err(BvhError::Limit(format!("more than {MAX_VALUES} motion values")));
        }
        motion.push(number(Some(tok), "MOTION")?);
    }
    if motion.len() != frames * width {
        return Err(BvhError::Values { got: motion.len(), frames, width });
    }
    Ok((frame_time, frames, motion))
}
