//! What a request must be before its first window runs: its condition for this model, its
//! known parts for its length.

use super::request::refuse;
use super::{Condition, GenerateError, Generator, KnownMotion, Request, MAX_POSITION_M};
use mofusion_core::Conditioning;

impl Generator<'_> {
    pub(super) fn check_condition(&self, req: &Request, frames: usize) -> Result<(), GenerateError> {
        let cfg = self.model.core_config();
        match (cfg.conditioning.kind, req.condition) {
            (Conditioning::None, Condition::None) => Ok(()),
            (Conditioning::Audio, Condition::Audio { mel, tokens }) => {
                let need = cfg.tokens_covering(frames);
                if mel.len() != tokens * cfg.conditioning.input_dim {
                    return refuse(
                        "condition",
                        format!("{} mel values for {tokens} frames of {} bands", mel.len(), cfg.conditioning.input_dim),
                    );
                }
                if tokens < need {
                    return refuse(
                        "condition",
                        // the rate is named: a model reading more frames a second than the
                        // music has is told apart from music that is too short
                        format!(
                            "{tokens} mel frames of music cover {:.2} s at the model's {} frames a second; \
                             {frames} frames of motion ({:.2} s) need {need}",
                            tokens as f64 / cfg.conditioning.tokens_per_second,
                            cfg.conditioning.tokens_per_second,
                            frames as f64 / cfg.fps
                        ),
                    );
                }
                Ok(())
            }
            (Conditioning::Text, Condition::Text { .. }) => Ok(()),
            (kind, _) => refuse("condition", format!("this model takes a condition of kind `{}`", kind.as_str())),
        }
    }

    /// The request's known parts in metres (unknown entries zero), for the whole motion; a
    /// refused request changes nothing (a stream under way keeps its own).
    pub(super) fn prepare_known(&mut self, req: &Request, frames: usize, joints: usize) -> Result<(), GenerateError> {
        if let Some(k) = req.known {
            check_known(&k, frames, joints)?;
        }
        let c = 3 * joints;
        self.motion_pos.clear();
        self.motion_pos.resize(frames * c, 0.0);
        self.motion_joints.clear();
        self.motion_joints.resize(frames * joints, false);
        let Some(k) = req.known else { return Ok(()) };
        self.motion_joints.copy_from_slice(k.mask);
        // unknown entries may hold anything: keep the known ones only
        for ((p, &v), i) in self.motion_pos.iter_mut().zip(k.positions).zip(0..) {
            *p = if k.mask[i / 3] { v } else { 0.0 };
        }
        Ok(())
    }
}

/// Whether `k` fits a motion of `frames` × `joints` and holds only finite, bounded positions
/// where its mask is set.
fn check_known(k: &KnownMotion, frames: usize, joints: usize) -> Result<(), GenerateError> {
    let c = 3 * joints;
    if k.mask.len() != frames * joints {
        return refuse(
            "known.mask",
            format!("{} values; the motion [{frames} frames, {joints} joints] needs {}", k.mask.len(), frames * joints),
        );
    }
    if k.positions.len() != frames * c {
        return refuse(
            "known.positions",
            format!("{} values; the motion [{frames}, {joints}, 3] needs {}", k.positions.len(), frames * c),
        );
    }
    for (i, &m) in k.mask.iter().enumerate() {
        if m && k.positions[3 * i..3 * i + 3].iter().any(|v| !v.is_finite()) {
            return refuse(
                "known.positions",
                format!("NaN or infinity at frame {}, joint {}, which the mask marks known", i / joints, i % joints),
            );
        }
        if m && k.positions[3 * i..3 * i + 3].iter().any(|v| v.abs() > MAX_POSITION_M) {
            return refuse(
                "known.positions",
                format!(
                    "a coordinate beyond ±{MAX_POSITION_M:e} m at frame {}, joint {}: not a motion",
                    i / joints,
                    i % joints
                ),
            );
        }
    }
    Ok(())
}
