//! A stick figure of a motion, drawn as indexed pixels and written as a GIF: the skeleton's
//! bones (left side blue, right side red, the rest black), a floor grid at the lowest joint's
//! height every 0.5 m, and the root's trail on the floor, from a camera at an azimuth and
//! elevation around the motion, one scale for every frame.

use std::borrow::Cow;

/// Palette indices.
const WHITE: u8 = 0;
const GRID: u8 = 1;
const CENTRE: u8 = 2;
const LEFT: u8 = 3;
const RIGHT: u8 = 4;
const TRAIL: u8 = 5;
const PALETTE: [u8; 18] = [255, 255, 255, 205, 205, 205, 20, 20, 20, 30, 90, 220, 220, 40, 40, 40, 170, 70];

/// How to look at the motion.
#[derive(Clone, Copy, Debug)]
pub struct Camera {
    /// Degrees around the vertical axis (0: looking along −z, the motion's front).
    pub azimuth: f64,
    /// Degrees above the horizon.
    pub elevation: f64,
    /// Pixels of each frame.
    pub width: u16,
    pub height: u16,
}

impl Default for Camera {
    fn default() -> Self {
        Camera { azimuth: 35.0, elevation: 15.0, width: 256, height: 256 }
    }
}

/// Which side a joint is on, from its name (`…_L`, `Left…`, `…_R`, `Right…`).
pub fn side(name: &str) -> u8 {
    let n = name.to_ascii_lowercase();
    if n.ends_with("_l") || n.starts_with("left") || n.ends_with(".l") {
        LEFT
    } else if n.ends_with("_r") || n.starts_with("right") || n.ends_with(".r") {
        RIGHT
    } else {
        CENTRE
    }
}

/// Pixels of a motion `[frames, joints, 3]` (metres, y up) with `parents` (−1 for the root).
pub struct Renderer<'a> {
    positions: &'a [f32],
    joints: usize,
    parents: &'a [i64],
    colours: Vec<u8>,
    cam: Camera,
    /// Projection: (u, v) = (a·x + b·z, c·y + d·x + e·z), then pixels = (u − u0)·scale.
    rot: [f64; 5],
    u0: f64,
    v1: f64,
    scale: f64,
    floor: f64,
}

impl<'a> Renderer<'a> {
    pub fn new(positions: &'a [f32], joints: usize, parents: &'a [i64], names: &[String], cam: Camera) -> Self {
        let (az, el) = (cam.azimuth.to_radians(), cam.elevation.to_radians());
        let rot = [az.cos(), -az.sin(), el.cos(), -el.sin() * az.sin(), -el.sin() * az.cos()];
        let colours = (0..joints).map(|j| names.get(j).map_or(CENTRE, |n| side(n))).collect();
        let floor = positions.chunks_exact(3).map(|p| p[1] as f64).fold(f64::INFINITY, f64::min);
        let mut r = Renderer { positions, joints, parents, colours, cam, rot, u0: 0.0, v1: 0.0, scale: 1.0, floor };
        // fit every joint of every frame, and the floor under them, with a margin
        let (mut umin, mut umax, mut vmin, mut vmax) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for p in positions.chunks_exact(3) {
            for y in [p[1] as f64, floor] {
                let (u, v) = r.project([p[0] as f64, y, p[2] as f64]);
                umin = umin.min(u);
                umax = umax.max(u);
                vmin = vmin.min(v);
                vmax = vmax.max(v);
            }
        }
        let span = (umax - umin).max(vmax - vmin).max(0.5) * 1.3;
        r.scale = cam.width.min(cam.height) as f64 / span;
        r.u0 = (umin + umax) / 2.0 - cam.width as f64 / r.scale / 2.0;
        r.v1 = (vmin + vmax) / 2.0 + cam.height as f64 / r.scale / 2.0;
        r
    }

    pub fn frames(&self) -> usize {
        self.positions.len() / (3 * self.joints.max(1))
    }

    fn project(&self, p: [f64; 3]) -> (f64, f64) {
        let [a, b, c, d, e] = self.rot;
        (a * p[0] + b * p[2], c * p[1] + d * p[0] + e * p[2])
    }

    fn pixel(&self, p: [f64; 3]) -> (f64, f64) {
        let (u, v) = self.project(p);
        ((u - self.u0) * self.scale, (self.v1 - v) * self.scale)
    }

    fn joint(&self, f: usize, j: usize) -> [f64; 3] {
        let i = (f * self.joints + j) * 3;
        [self.positions[i] as f64, self.positions[i + 1] as f64, self.positions[i + 2] as f64]
    }

    /// Frame `f` as `width × height × 3` RGB bytes.
    pub fn rgb(&self, f: usize) -> Vec<u8> {
        self.draw(f).iter().flat_map(|&i| PALETTE[i as usize * 3..i as usize * 3 + 3].iter().copied()).collect()
    }

    pub fn size(&self) -> (u16, u16) {
        (self.cam.width, self.cam.height)
    }

    /// Frame `f` as `width × height` palette indices.
    pub fn draw(&self, f: usize) -> Vec<u8> {
        let (w, h) = (self.cam.width as usize, self.cam.height as usize);
        let mut img = vec![WHITE; w * h];
        let mut line = |a: (f64, f64), b: (f64, f64), colour: u8, thick: bool| {
            let steps = ((b.0 - a.0).abs().max((b.1 - a.1).abs()).ceil() as usize).clamp(1, 4 * (w + h));
            for s in 0..=steps {
                let t = s as f64 / steps as f64;
                let (x, y) = (a.0 + (b.0 - a.0) * t, a.1 + (b.1 - a.1) * t);
                let r = if thick { 1 } else { 0 };
                for dy in -r..=r {
                    for dx in -r..=r {
                        let (px, py) = (x.round() as i64 + dx, y.round() as i64 + dy);
                        if px >= 0 && py >= 0 && (px as usize) < w && (py as usize) < h {
                            img[py as usize * w + px as usize] = colour;
                        }
                    }
                }
            }
        };
        // floor grid every 0.5 m around the root's path
        let roots: Vec<[f64; 3]> = (0..self.frames()).map(|g| self.joint(g, 0)).collect();
        let (mut x0, mut x1, mut z0, mut z1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for r in &roots {
            x0 = x0.min(r[0]);
            x1 = x1.max(r[0]);
            z0 = z0.min(r[2]);
            z1 = z1.max(r[2]);
        }
        let grid = |v: f64| (v / 0.5).floor() * 0.5;
        let (gx0, gx1, gz0, gz1) = (grid(x0 - 1.0), grid(x1 + 1.5), grid(z0 - 1.0), grid(z1 + 1.5));
        let y = self.floor;
        let mut x = gx0;
        while x <= gx1 + 1e-9 {
            line(self.pixel([x, y, gz0]), self.pixel([x, y, gz1]), GRID, false);
            x += 0.5;
        }
        let mut z = gz0;
        while z <= gz1 + 1e-9 {
            line(self.pixel([gx0, y, z]), self.pixel([gx1, y, z]), GRID, false);
            z += 0.5;
        }
        // the root's trail on the floor so far
        for g in 1..=f.min(roots.len().saturating_sub(1)) {
            let (a, b) = (roots[g - 1], roots[g]);
            line(self.pixel([a[0], y, a[2]]), self.pixel([b[0], y, b[2]]), TRAIL, false);
        }
        // bones, the centre first so that the sides stay visible
        for pass in [CENTRE, LEFT, RIGHT] {
            for j in 1..self.joints {
                let p = self.parents[j];
                if p < 0 || self.colours[j] != pass {
                    continue;
                }
                line(self.pixel(self.joint(f, p as usize)), self.pixel(self.joint(f, j)), pass, true);
            }
        }
        img
    }
}

/// The motion as an animated GIF at up to 15 frames per second (every frame's bones over the
/// same floor); `strip` > 0 makes one still image of that many evenly spaced frames side by
/// side instead.
pub fn gif(r: &Renderer, fps: f64, strip: usize) -> Result<Vec<u8>, gif::EncodingError> {
    let (w, h) = (r.cam.width, r.cam.height);
    let mut out = Vec::new();
    let frames = r.frames();
    if strip > 0 {
        let n = strip.min(frames.max(1));
        let sw = w as usize * n;
        let mut img = vec![WHITE; sw * h as usize];
        for k in 0..n {
            let f = if n == 1 { 0 } else { k * (frames - 1) / (n - 1) };
            let one = r.draw(f);
            for row in 0..h as usize {
                let dst = row * sw + k * w as usize;
                img[dst..dst + w as usize].copy_from_slice(&one[row * w as usize..(row + 1) * w as usize]);
            }
        }
        let mut enc = gif::Encoder::new(&mut out, sw as u16, h, &PALETTE)?;
        let frame = gif::Frame { width: sw as u16, height: h, buffer: Cow::Owned(img), ..Default::default() };
        enc.write_frame(&frame)?;
        drop(enc);
        return Ok(out);
    }
    let step = ((fps / 15.0).ceil() as usize).max(1);
    let delay = ((100.0 * step as f64 / fps).round() as u16).max(2);
    {
        let mut enc = gif::Encoder::new(&mut out, w, h, &PALETTE)?;
        enc.set_repeat(gif::Repeat::Infinite)?;
        for f in (0..frames).step_by(step) {
            let frame = gif::Frame { width: w, height: h, delay, buffer: Cow::Owned(r.draw(f)), ..Default::default() };
            enc.write_frame(&frame)?;
        }
    }
    Ok(out)
}
