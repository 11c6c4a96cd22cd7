//! A frame's place and facing on the ground, and the moves between a window's own frame
//! (starting at the origin facing +z, as training sees windows) and the world's.

/// Where a frame stands on the ground: the root's (x, z) and the heading angle (radians) of
/// its facing direction, left-hip × up, measured from +z towards +x. Training moves every
/// window to start at the origin facing +z (`export/python/mofusion_ref/data.py canonical`);
/// the generator does the same to the known frames of a window and undoes it after.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Heading {
    pub x: f64,
    pub z: f64,
    pub angle: f64,
}

impl Heading {
    /// The heading of `frame` (`[J, 3]` metres), from the hips `left` and `right`.
    pub fn of(frame: &[f32], left: usize, right: usize) -> Heading {
        let (ax, az) = (
            frame[3 * left] as f64 - frame[3 * right] as f64,
            frame[3 * left + 2] as f64 - frame[3 * right + 2] as f64,
        );
        // (ax, ay, az) × (0, 1, 0) = (−az, 0, ax)
        let angle = libm::atan2(-az, ax);
        Heading { x: frame[0] as f64, z: frame[2] as f64, angle }
    }

    /// p ← R_y(−angle)·(p − (x, 0, z)) for every joint of `positions` (`[…, 3]`): into the
    /// frame in which this heading starts at the origin facing +z.
    pub fn to_local(&self, positions: &mut [f32]) {
        let (c, s) = (libm::cos(-self.angle), libm::sin(-self.angle));
        for p in positions.chunks_exact_mut(3) {
            let (x, z) = (p[0] as f64 - self.x, p[2] as f64 - self.z);
            p[0] = (c * x + s * z) as f32;
            p[2] = (-s * x + c * z) as f32;
        }
    }

    /// The inverse of [`Heading::to_local`].
    pub fn to_world(&self, positions: &mut [f32]) {
        let (c, s) = (libm::cos(self.angle), libm::sin(self.angle));
        for p in positions.chunks_exact_mut(3) {
            let (x, z) = (p[0] as f64, p[2] as f64);
            p[0] = (c * x + s * z + self.x) as f32;
            p[2] = (-s * x + c * z + self.z) as f32;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_heading_moves_its_frame_to_the_origin_facing_z_and_back() {
        // root at (2, 1, 3); left hip at +x of the right one, rotated 90° so the body faces +x
        let frame = [2.0f32, 1.0, 3.0, 2.0, 1.0, 2.9, 2.0, 1.0, 3.1];
        let h = Heading::of(&frame, 1, 2);
        assert!((h.angle - core::f64::consts::FRAC_PI_2).abs() < 1e-6, "{h:?}");
        let mut p = frame;
        h.to_local(&mut p);
        // root at the origin (height kept), left hip now at +x: facing +z
        assert!(p[0].abs() < 1e-6 && p[2].abs() < 1e-6 && p[1] == 1.0);
        assert!(p[3] - p[6] > 0.19 && (p[5] - p[8]).abs() < 1e-6, "{p:?}");
        h.to_world(&mut p);
        for (a, b) in p.iter().zip(frame) {
            assert!((a - b).abs() < 1e-6);
        }
    }
}
