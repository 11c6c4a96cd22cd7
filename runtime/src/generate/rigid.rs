//! Rigid bones on a generated motion (`mofusion_core::motion::rigid_bones`): every bone at the
//! model skeleton's rest length — the lengths a `.bvh` output is built on.

use super::Motion;
use crate::model::config::Skeleton;

/// Move `m`'s joints so that every bone has `skeleton`'s rest length, keeping its direction.
/// Fails for a model file without rest offsets (made before they were stored).
pub fn rigid_bones(m: &mut Motion, skeleton: &Skeleton) -> Result<(), String> {
    if skeleton.offsets.len() != m.joints {
        return Err(format!(
            "rigid bones: the model's skeleton has {} rest offsets for {} joints (re-export the model to store them)",
            skeleton.offsets.len(),
            m.joints
        ));
    }
    mofusion_core::motion::rigid_bones(&mut m.positions, m.joints, &skeleton.parents, &skeleton.offsets)
        .map_err(|e| format!("rigid bones: {e}"))
}
