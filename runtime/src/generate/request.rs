//! What a user asks the [`super::Generator`] for, and what comes back.

use mofusion_core::{Method, Spacing};
use std::fmt;

/// The condition of one request.
#[derive(Clone, Copy, Debug)]
pub enum Condition<'a> {
    None,
    /// Log-mel frames `[tokens, n_mels]` of music starting with the motion's first frame;
    /// they must last at least as long as the motion.
    Audio {
        mel: &'a [f32],
        tokens: usize,
    },
    /// Text-encoder token features `[tokens, input_dim]`; `mask` marks real tokens (true)
    /// and padding (false).
    Text {
        features: &'a [f32],
        tokens: usize,
        mask: Option<&'a [bool]>,
    },
}

/// Known parts of the motion (paper §4.3): absolute joint positions in metres and which
/// joints of which frames they fix. Unknown entries of `positions` are ignored (NaN is fine
/// there).
#[derive(Clone, Copy, Debug)]
pub struct KnownMotion<'a> {
    /// `[frames, joints, 3]`, metres
    pub positions: &'a [f32],
    /// `[frames, joints]`
    pub mask: &'a [bool],
}

impl KnownMotion<'_> {
    /// Forecasting from a seed motion: every joint of the first `seed_frames` frames.
    pub fn forecast_mask(frames: usize, joints: usize, seed_frames: usize) -> Vec<bool> {
        (0..frames * joints).map(|i| i / joints < seed_frames).collect()
    }

    /// In-betweening: every joint of the given keyframes.
    pub fn inbetween_mask(frames: usize, joints: usize, keyframes: &[usize]) -> Vec<bool> {
        (0..frames * joints).map(|i| keyframes.contains(&(i / joints))).collect()
    }

    /// Some joints for all frames (e.g. the lower body). Include the root (joint 0): the other
    /// joints are stored relative to it and are only held where it is.
    pub fn joint_mask(frames: usize, joints: usize, known: &[usize]) -> Vec<bool> {
        (0..frames * joints).map(|i| known.contains(&(i % joints))).collect()
    }
}

#[derive(Clone, Copy, Debug)]
pub struct Request<'a> {
    /// Seeds the portable RNG: the same seed and request give the same bits.
    pub seed: u64,
    /// Output frames, any positive number (padded to the U-Net's multiple and cropped;
    /// longer than the window: overlapping windows).
    pub frames: usize,
    pub method: Method,
    /// Classifier-free guidance weight w (1: conditional pass only).
    pub guidance: f32,
    pub condition: Condition<'a>,
    pub known: Option<KnownMotion<'a>>,
}

impl<'a> Request<'a> {
    /// `frames` frames, seed 0, DDIM with 50 trailing steps and η = 0, no guidance, no
    /// condition, nothing known.
    pub fn new(frames: usize) -> Request<'a> {
        Request {
            seed: 0,
            frames,
            method: Method::Ddim { steps: 50, eta: 0.0, spacing: Spacing::Trailing },
            guidance: 1.0,
            condition: Condition::None,
            known: None,
        }
    }

    /// The frames of `seconds` at `fps`, rounded to the nearest frame.
    pub fn frames_for(seconds: f64, fps: f64) -> usize {
        (seconds * fps).round().max(0.0) as usize
    }
}

/// A generated motion: absolute joint positions in metres, y up.
#[derive(Clone, Debug, PartialEq)]
pub struct Motion {
    pub fps: f64,
    pub frames: usize,
    pub joints: usize,
    /// `[frames, joints, 3]`
    pub positions: Vec<f32>,
    /// The joints whose floor contact the model predicts (none for models without contact
    /// channels), and per frame their contact values `[frames, contact_joints.len()]`: near 1
    /// planted, near 0 not.
    pub contact_joints: Vec<usize>,
    pub contacts: Vec<f32>,
}

impl Motion {
    /// The position of `joint` at `frame`.
    pub fn at(&self, frame: usize, joint: usize) -> [f32; 3] {
        let i = (frame * self.joints + joint) * 3;
        [self.positions[i], self.positions[i + 1], self.positions[i + 2]]
    }
}

#[derive(Debug, Clone, PartialEq)]
pub enum GenerateError {
    /// Refused by the core (steps, η, NaN in the conditioning, a buffer of the wrong length…).
    Core(mofusion_core::Error),
    /// Refused by the generator before sampling.
    Request { field: &'static str, reason: String },
}

impl fmt::Display for GenerateError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            GenerateError::Core(e) => write!(f, "{e}"),
            GenerateError::Request { field, reason } => write!(f, "request `{field}`: {reason}"),
        }
    }
}

impl std::error::Error for GenerateError {}

impl From<mofusion_core::Error> for GenerateError {
    fn from(e: mofusion_core::Error) -> Self {
        GenerateError::Core(e)
    }
}

pub(crate) fn refuse<T>(field: &'static str, reason: impl Into<String>) -> Result<T, GenerateError> {
    Err(GenerateError::Request { field, reason: reason.into() })
}
