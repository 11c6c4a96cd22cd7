//! Foot lock on a generated motion (`mofusion_core::motion::foot_lock`): with the contacts
//! the model predicted, or — for a model without contact channels — the contacts detected on
//! the motion itself by height and speed with hysteresis (`eval::contacts`, the labels training
//! uses, planted heights the motion's own).

use super::Motion;
use crate::eval::contacts;
use crate::model::config::Skeleton;
use mofusion_core::motion::foot_lock::{chains, foot_lock, Chain};

/// Frames over which a lock is blended in before a contact and out after it.
pub const BLEND_FRAMES: usize = 5;

/// Lock `m`'s planted feet in place. The joints are the model's contact joints, else the
/// skeleton's joints named foot, toe or ankle.
pub fn lock_feet(m: &mut Motion, skeleton: &Skeleton) -> Result<(), mofusion_core::Error> {
    let (joints, frames) = (m.joints, m.frames);
    let (feet, values): (Vec<usize>, Vec<f32>) = if m.contact_joints.is_empty() {
        let rig = crate::eval::Rig::new(&skeleton.parents, &skeleton.mirror, &skeleton.names);
        let planted = contacts::planted_heights(&[&m.positions], joints, &rig.feet);
        let labels = contacts::labels(&m.positions, joints, m.fps, &rig.feet, &planted);
        (rig.feet, labels.iter().map(|&l| if l { 1.0 } else { 0.0 }).collect())
    } else {
        (m.contact_joints.clone(), m.contacts.clone())
    };
    let mut ch: Vec<Option<Chain>> = vec![None; feet.len()];
    chains(&skeleton.parents, &feet, &mut ch)?;
    let mut scratch = vec![0.0f64; frames * feet.len() * 4];
    foot_lock(&mut m.positions, joints, &values, &ch, BLEND_FRAMES, &mut scratch)
}
