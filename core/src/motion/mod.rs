//! The motion channels of `docs/MODEL.md` ↔ absolute joint positions `[frames, J, 3]` in
//! metres, for each representation a model may be trained on (`Config::representation`).

pub mod foot_lock;
mod heading;
mod positions;
mod rigid;
mod velocity;

pub use heading::Heading;
pub use positions::{channel_mask, from_positions, to_positions};
pub use rigid::rigid_bones;
pub use velocity::Layout;

use crate::config::{Config, RepresentationKind};
use crate::error::{check_len, Error};

/// The `root-velocity` layout of `cfg`, or `None` for `root-positions`.
pub fn velocity_layout(cfg: &Config) -> Option<Layout> {
    let r = &cfg.representation;
    match (r.kind, r.hips) {
        (RepresentationKind::RootVelocity, Some(hips)) => {
            Some(Layout { joints: cfg.joints(), contacts: r.contacts.len(), hips })
        }
        _ => None,
    }
}

/// Normalised channels `x` `[frames, C]` → `positions` `[frames, J, 3]` metres and the
/// contact channels `contacts` `[frames, K]` (empty for a model without them). A
/// `root-velocity` motion starts at the origin facing +z.
pub fn decode(
    cfg: &Config,
    x: &[f32],
    mean: &[f32],
    std: &[f32],
    positions: &mut [f32],
    contacts: &mut [f32],
) -> Result<(), Error> {
    match velocity_layout(cfg) {
        Some(l) => velocity::decode(&l, x, mean, std, positions, contacts),
        None => {
            check_len("contacts", 0, contacts.len())?;
            to_positions(x, mean, std, positions)
        }
    }
}

/// Known positions (`[frames, J, 3]` metres, `joint_mask` `[frames, J]`) → normalised
/// channels `x` and their mask `[frames, C]`: what a model's channels know from them.
pub fn encode(
    cfg: &Config,
    positions: &[f32],
    joint_mask: &[bool],
    mean: &[f32],
    std: &[f32],
    x: &mut [f32],
    mask: &mut [bool],
) -> Result<(), Error> {
    match velocity_layout(cfg) {
        Some(l) => velocity::encode(&l, positions, joint_mask, mean, std, x, mask),
        None => {
            channel_mask(joint_mask, cfg.joints(), mask)?;
            from_positions(positions, mean, std, x)?;
            for (v, &m) in x.iter_mut().zip(mask.iter()) {
                if !m {
                    *v = 0.0;
                }
            }
            Ok(())
        }
    }
}
