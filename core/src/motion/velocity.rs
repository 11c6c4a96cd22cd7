//! The `root-velocity` channels of `docs/MODEL.md` ↔ absolute joint positions in metres.
//!
//! A frame is `[vx, vz, dθ, y, joint 1 (x, y, z), …, joint J−1, contact 0, …, contact K−1]`:
//! the root's step to the next frame turned into this frame's heading frame (metres a frame),
//! the heading change to the next frame (radians), the root's height, each other joint
//! relative to the root in the heading frame, and the contact channels. Decoding starts at
//! the origin facing +z and integrates the root; the reference is
//! `export/python/mofusion_ref/representation.py`.

use super::heading::Heading;
use crate::error::{check_len, Error};

/// The layout of one frame's channels.
#[derive(Clone, Copy, Debug)]
pub struct Layout {
    pub joints: usize,
    pub contacts: usize,
    /// The left and right hips whose line gives the heading.
    pub hips: [usize; 2],
}

impl Layout {
    pub fn channels(&self) -> usize {
        4 + 3 * (self.joints - 1) + self.contacts
    }

    fn contact_at(&self) -> usize {
        4 + 3 * (self.joints - 1)
    }
}

fn denorm(x: f32, mean: f32, std: f32) -> f64 {
    x as f64 * std as f64 + mean as f64
}

/// `x` `[frames, C]` normalised → `positions` `[frames, J, 3]` (metres) and `contacts`
/// `[frames, K]` (the contact channels de-normalised: near 1 planted, near 0 not). The first
/// frame's root is at (0, y, 0) facing +z.
pub fn decode(
    l: &Layout,
    x: &[f32],
    mean: &[f32],
    std: &[f32],
    positions: &mut [f32],
    contacts: &mut [f32],
) -> Result<(), Error> {
    let c = l.channels();
    check_len("stats.mean", c, mean.len())?;
    check_len("stats.std", c, std.len())?;
    let frames = x.len() / c;
    check_len("motion", frames * c, x.len())?;
    check_len("positions", frames * 3 * l.joints, positions.len())?;
    check_len("contacts", frames * l.contacts, contacts.len())?;
    let (mut theta, mut rx, mut rz) = (0.0f64, 0.0f64, 0.0f64);
    for f in 0..frames {
        let d = |ch: usize| denorm(x[f * c + ch], mean[ch], std[ch]);
        let (cos, sin) = (libm::cos(theta), libm::sin(theta));
        let y = d(3);
        let p = &mut positions[f * 3 * l.joints..(f + 1) * 3 * l.joints];
        p[0] = rx as f32;
        p[1] = y as f32;
        p[2] = rz as f32;
        for j in 1..l.joints {
            let b = 4 + 3 * (j - 1);
            let (lx, ly, lz) = (d(b), d(b + 1), d(b + 2));
            p[3 * j] = (cos * lx + sin * lz + rx) as f32;
            p[3 * j + 1] = (ly + y) as f32;
            p[3 * j + 2] = (-sin * lx + cos * lz + rz) as f32;
        }
        for k in 0..l.contacts {
            contacts[f * l.contacts + k] = d(l.contact_at() + k) as f32;
        }
        let (vx, vz) = (d(0), d(1));
        rx += cos * vx + sin * vz;
        rz += -sin * vx + cos * vz;
        theta += d(2);
    }
    Ok(())
}

/// The angle `a` in (−π, π].
fn wrap(a: f64) -> f64 {
    let tau = 2.0 * core::f64::consts::PI;
    let w = a - tau * libm::floor((a + core::f64::consts::PI) / tau);
    if w <= -core::f64::consts::PI {
        w + tau
    } else {
        w
    }
}

/// Known parts in metres → normalised channels and their mask. `positions` `[frames, J, 3]`
/// and `joint_mask` `[frames, J]` say which joints are known where; `x` and `mask`
/// `[frames, C]` receive the channels that follow from them (the others zero and unmasked):
/// a frame's heading needs its root and both hips; its step and heading change need its
/// heading and the next frame's; its height needs its root; a joint needs itself and the
/// frame's heading. Contact channels are never known from positions.
pub fn encode(
    l: &Layout,
    positions: &[f32],
    joint_mask: &[bool],
    mean: &[f32],
    std: &[f32],
    x: &mut [f32],
    mask: &mut [bool],
) -> Result<(), Error> {
    let (c, j3) = (l.channels(), 3 * l.joints);
    check_len("stats.mean", c, mean.len())?;
    check_len("stats.std", c, std.len())?;
    let frames = joint_mask.len() / l.joints;
    check_len("known mask", frames * l.joints, joint_mask.len())?;
    check_len("known positions", frames * j3, positions.len())?;
    check_len("channels", frames * c, x.len())?;
    check_len("channel mask", frames * c, mask.len())?;
    x.fill(0.0);
    mask.fill(false);
    let [lh, rh] = l.hips;
    let heading = |f: usize| -> Option<Heading> {
        let m = &joint_mask[f * l.joints..(f + 1) * l.joints];
        (m[0] && m[lh] && m[rh]).then(|| Heading::of(&positions[f * j3..(f + 1) * j3], lh, rh))
    };
    let mut set = |f: usize, ch: usize, v: f64| {
        x[f * c + ch] = ((v - mean[ch] as f64) / std[ch] as f64) as f32;
        mask[f * c + ch] = true;
    };
    for f in 0..frames {
        let p = &positions[f * j3..(f + 1) * j3];
        if joint_mask[f * l.joints] {
            set(f, 3, p[1] as f64);
        }
        let Some(h) = heading(f) else { continue };
        let (cos, sin) = (libm::cos(h.angle), libm::sin(h.angle));
        for j in 1..l.joints {
            if joint_mask[f * l.joints + j] {
                let (dx, dy, dz) =
                    (p[3 * j] as f64 - h.x, p[3 * j + 1] as f64 - p[1] as f64, p[3 * j + 2] as f64 - h.z);
                let b = 4 + 3 * (j - 1);
                set(f, b, cos * dx - sin * dz);
                set(f, b + 1, dy);
                set(f, b + 2, sin * dx + cos * dz);
            }
        }
        if let Some(next) = (f + 1 < frames).then(|| heading(f + 1)).flatten() {
            let (dx, dz) = (next.x - h.x, next.z - h.z);
            set(f, 0, cos * dx - sin * dz);
            set(f, 1, sin * dx + cos * dz);
            set(f, 2, wrap(next.angle - h.angle));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Three joints: a root, a left hip at +x of a right hip (facing +z when unturned).
    const L: Layout = Layout { joints: 3, contacts: 1, hips: [1, 2] };

    fn frame(root: [f32; 3], angle: f64) -> [f32; 9] {
        // hips ±0.1 m across, turned by `angle` about y (facing (sin, 0, cos))
        let (c, s) = (libm::cos(angle) as f32, libm::sin(angle) as f32);
        let (ax, az) = (0.1 * c, -0.1 * s);
        [root[0], root[1], root[2], root[0] + ax, root[1], root[2] + az, root[0] - ax, root[1], root[2] - az]
    }

    #[test]
    fn a_walk_that_turns_decodes_as_it_was_encoded_from_the_origin() {
        // a root that steps 5 cm forward and 2 cm to its left a frame while turning 0.1 rad a
        // frame, from a heading just short of π (so the heading crosses ±π)
        let mut p = [0.0f32; 5 * 9];
        let (mut x, mut z, mut a) = (0.0f64, 0.0f64, 0.0f64);
        for f in 0..5 {
            let h = 3.0 + a;
            p[f * 9..(f + 1) * 9].copy_from_slice(&frame([x as f32, 0.9, z as f32], h));
            // forward (sin h, cos h), left (cos h, −sin h): the direction of the left hip
            x += 0.05 * libm::sin(h) + 0.02 * libm::cos(h);
            z += 0.05 * libm::cos(h) - 0.02 * libm::sin(h);
            a += 0.1;
        }
        let (mean, std) = ([0.0f32; 11], [1.0f32; 11]);
        let (mut ch, mut mask) = ([0.0f32; 55], [false; 55]);
        encode(&L, &p, &[true; 15], &mean, &std, &mut ch, &mut mask).unwrap();
        // every frame: a 5 cm step ahead, 2 cm to the left (+x in the heading frame), a
        // 0.1 rad turn, also where the heading crosses π; the last frame has no step
        for f in 0..4 {
            let s = &ch[f * 11..f * 11 + 3];
            assert!((s[0] - 0.02).abs() < 1e-6 && (s[1] - 0.05).abs() < 1e-6 && (s[2] - 0.1).abs() < 1e-6, "{s:?}");
        }
        assert_eq!(&mask[44..48], &[false, false, false, true]);
        assert!(!mask[10], "contacts are never known from positions");
        // the last frame's step is unknown: give it any value, it leads out of the window
        let mut back = [0.0f32; 45];
        let mut contacts = [0.0f32; 5];
        decode(&L, &ch, &mean, &std, &mut back, &mut contacts).unwrap();
        // decoded from the origin facing +z: the input moved there by its first frame's heading
        let h = Heading::of(&p[..9], 1, 2);
        let mut local = p;
        h.to_local(&mut local);
        for (a, b) in back.iter().zip(&local) {
            assert!((a - b).abs() < 1e-5, "{back:?}\n{local:?}");
        }
    }

    #[test]
    fn a_joint_without_its_frames_heading_is_unknown() {
        let p = frame([1.0, 0.9, 2.0], 0.5);
        let (mut ch, mut mask) = ([0.0f32; 11], [false; 11]);
        // the right hip unknown: only the height follows
        encode(&L, &p, &[true, true, false], &[0.0; 11], &[1.0; 11], &mut ch, &mut mask).unwrap();
        assert_eq!(mask, [false, false, false, true, false, false, false, false, false, false, false]);
        assert_eq!(ch[3], 0.9);
    }

    #[test]
    fn angles_wrap_into_the_half_open_circle() {
        let pi = core::f64::consts::PI;
        assert!((wrap(2.0 * pi - 0.1) + 0.1).abs() < 1e-12);
        assert!((wrap(-pi) - pi).abs() < 1e-12);
        assert!((wrap(0.3) - 0.3).abs() < 1e-15);
    }
}
