//! Retargeting a stream chunk by chunk, as a controller receives it: the chunks' frames are
//! resampled to the control rate across chunk boundaries, contacts are detected as they come,
//! and each control frame is solved from the last. Allocates nothing per chunk: every buffer
//! is sized when the stream is made, for chunks of at most `max_chunk_frames`.
//!
//! Contacts are the ones `mofusion eval` detects (height above the planted height and speed,
//! with hysteresis), with two differences a stream forces: the planted heights are those of
//! the first chunk, and the last frame of each chunk takes its speed from the frame before it
//! (the next is not there yet).

use super::description::{Robot, RobotError};
use super::mapping::Mapping;
use super::retarget::Retargeter;
use crate::eval::contacts::{
    percentile, ENTER_HEIGHT_M, ENTER_SPEED_M_S, LEAVE_HEIGHT_M, LEAVE_SPEED_M_S, PLANTED_PERCENTILE,
};
use crate::model::config::Skeleton;

/// A frame of a robot trajectory as the stream writes it: root position (3), unit quaternion
/// `w x y z` (4), then the joints.
pub const ROOT_VALUES: usize = 7;

pub struct RobotStream {
    retargeter: Retargeter,
    joints: usize,
    robot_joints: usize,
    fps: f64,
    rate: f64,
    max_chunk_frames: usize,
    feet: Vec<usize>,
    /// Which of `feet` are the mapping's ankles.
    ankle_feet: Vec<usize>,
    planted_heights: Vec<f64>,
    have_heights: bool,
    state: Vec<bool>,
    /// The last source frame seen and its index (for interpolation and speed across chunks).
    last: Vec<f32>,
    last_index: Option<usize>,
    next_out: u64,
    human: Vec<f32>,
    contact: Vec<bool>,
    /// Per source frame of the chunk and foot: planted.
    labels: Vec<bool>,
    scratch: Vec<f64>,
}

impl RobotStream {
    pub fn new(
        robot: &Robot,
        mapping: &Mapping,
        skeleton: &Skeleton,
        fps: f64,
        rate: f64,
        max_chunk_frames: usize,
    ) -> Result<RobotStream, RobotError> {
        if !(rate.is_finite() && (1.0..=1000.0).contains(&rate)) {
            return Err(RobotError::new(format!("rate {rate} Hz must be in 1..=1000")));
        }
        if !(fps.is_finite() && fps > 0.0) || max_chunk_frames == 0 {
            return Err(RobotError::new(format!("a stream of {max_chunk_frames}-frame chunks at {fps} fps")));
        }
        let rig = crate::eval::Rig::new(&skeleton.parents, &skeleton.mirror, &skeleton.names);
        let joints = skeleton.names.len();
        let feet = rig.feet.clone();
        // the ankle's planted height is set from the first chunk (see `chunk`)
        let retargeter = Retargeter::new(robot, mapping, skeleton, 0.0)?;
        let ankle_feet = retargeter.ankles().iter().filter_map(|a| feet.iter().position(|f| f == a)).collect();
        Ok(RobotStream {
            retargeter,
            joints,
            robot_joints: robot.joints.len(),
            fps,
            rate,
            max_chunk_frames,
            planted_heights: vec![0.0; feet.len()],
            have_heights: false,
            state: vec![false; feet.len()],
            labels: vec![false; max_chunk_frames * feet.len()],
            feet,
            ankle_feet,
            last: vec![0.0; joints * 3],
            last_index: None,
            next_out: 0,
            human: vec![0.0; joints * 3],
            contact: vec![false; joints],
            scratch: Vec::with_capacity(max_chunk_frames),
        })
    }

    /// Values per control frame: [`ROOT_VALUES`] + the robot's joints.
    pub fn frame_values(&self) -> usize {
        ROOT_VALUES + self.robot_joints
    }

    /// The most control frames one chunk can give.
    pub fn max_out_frames(&self) -> usize {
        (self.max_chunk_frames as f64 * self.rate / self.fps).ceil() as usize + 1
    }

    /// Retarget the chunk `positions` (`[frames, J, 3]`, the stream's frames `start..`, in
    /// order) into `out` (`[control frames, frame_values()]`); returns the control frames
    /// written.
    pub fn chunk(&mut self, start: usize, positions: &[f32], out: &mut [f64]) -> Result<usize, RobotError> {
        let w = self.joints * 3;
        let frames = positions.len() / w;
        if frames == 0 || positions.len() != frames * w || frames > self.max_chunk_frames {
            return Err(RobotError::new(format!(
                "a chunk of {} values: whole frames of {} joints, at most {} frames",
                positions.len(),
                self.joints,
                self.max_chunk_frames
            )));
        }
        if self.last_index.is_some_and(|l| start != l + 1) || (self.last_index.is_none() && start != 0) {
            return Err(RobotError::new(format!("chunk starts at frame {start}: chunks come in order from frame 0")));
        }
        let need = self.max_out_frames() * self.frame_values();
        if out.len() < need {
            return Err(RobotError::new(format!("`out` holds {} values; a chunk may need {need}", out.len())));
        }
        if !self.have_heights {
            for (k, &j) in self.feet.iter().enumerate() {
                self.scratch.clear();
                self.scratch.extend((0..frames).map(|f| positions[(f * self.joints + j) * 3 + 1] as f64));
                self.planted_heights[k] = percentile(&mut self.scratch, PLANTED_PERCENTILE);
            }
            let mean = self.ankle_feet.iter().map(|&k| self.planted_heights[k]).sum::<f64>()
                / self.ankle_feet.len().max(1) as f64;
            self.retargeter.set_human_planted(mean);
            self.have_heights = true;
        }
        self.detect(start, positions, frames);
        // control frames whose time falls inside this chunk (after the last frame before it)
        let end = start + frames - 1;
        let dt = 1.0 / self.rate;
        let mut written = 0;
        loop {
            let t = self.next_out as f64 * self.fps / self.rate;
            if t > end as f64 + 1e-9 {
                break;
            }
            let i0 = t.floor() as usize;
            let a = t - i0 as f64;
            let frame = |i: usize| -> &[f32] {
                if i < start {
                    &self.last
                } else {
                    &positions[(i - start) * w..(i - start + 1) * w]
                }
            };
            let (p0, p1) = (frame(i0), frame((i0 + 1).min(end)));
            for (h, (&x, &y)) in self.human.iter_mut().zip(p0.iter().zip(p1)) {
                *h = (x as f64 * (1.0 - a) + y as f64 * a) as f32;
            }
            let src = (t.round() as usize).clamp(start.min(i0), end);
            self.contact.fill(false);
            if src >= start {
                for (k, &j) in self.feet.iter().enumerate() {
                    self.contact[j] = self.labels[(src - start) * self.feet.len() + k];
                }
            } else {
                for (k, &j) in self.feet.iter().enumerate() {
                    self.contact[j] = self.state[k];
                }
            }
            let (root, q, _) = self.retargeter.frame(&self.human, &self.contact, dt)?;
            let row = &mut out[written * (ROOT_VALUES + q.len())..(written + 1) * (ROOT_VALUES + q.len())];
            let quat = mofusion_core::robot::transform::quaternion(&root.r);
            row[..3].copy_from_slice(&root.t);
            row[3..7].copy_from_slice(&quat);
            row[7..].copy_from_slice(q);
            written += 1;
            self.next_out += 1;
        }
        self.last.copy_from_slice(&positions[(frames - 1) * w..]);
        self.last_index = Some(end);
        Ok(written)
    }

    /// The chunk's contact labels, continuing each foot's hysteresis from the last chunk.
    fn detect(&mut self, start: usize, p: &[f32], frames: usize) {
        let j3 = self.joints * 3;
        let at = |f: isize, j: usize| -> [f64; 3] {
            let src: &[f32] = if f < 0 { &self.last } else { &p[f as usize * j3..(f as usize + 1) * j3] };
            [src[j * 3] as f64, src[j * 3 + 1] as f64, src[j * 3 + 2] as f64]
        };
        let first = start == 0;
        for (k, &j) in self.feet.iter().enumerate() {
            let mut state = self.state[k];
            for f in 0..frames {
                let a = if f == 0 && first { 0 } else { f as isize - 1 };
                let b = if f + 1 < frames { f as isize + 1 } else { f as isize };
                let (pa, pb) = (at(a, j), at(b, j));
                let span = (b - a).max(1) as f64;
                let speed = ((pb[0] - pa[0]).powi(2) + (pb[2] - pa[2]).powi(2)).sqrt() / span * self.fps;
                let h = at(f as isize, j)[1] - self.planted_heights[k];
                let enter = h < ENTER_HEIGHT_M && speed < ENTER_SPEED_M_S;
                let leave = h > LEAVE_HEIGHT_M || speed > LEAVE_SPEED_M_S;
                state = if f == 0 && first {
                    enter
                } else if state {
                    !leave
                } else {
                    enter
                };
                self.labels[f * self.feet.len() + k] = state;
            }
            self.state[k] = state;
        }
    }
}
