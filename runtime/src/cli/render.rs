//! `mofusion render`: a motion `.npy` to an animated GIF (or a still strip of frames).

use super::Failure;
use clap::Args;
use mofusion_runtime::render::{gif, Camera, Renderer};
use mofusion_runtime::{fsutil, motion_io, Model};
use std::path::PathBuf;

/// Example: `mofusion render walk.npy -o walk.gif` (the default model's skeleton), or
/// `mofusion render walk.npy -o strip.gif --strip 6` for a still strip of 6 frames.
#[derive(Args, Debug)]
#[command(
    after_help = "Examples:\n  mofusion render walk.npy -o walk.gif\n  mofusion render walk.npy -o strip.gif --strip 6 --azimuth 70"
)]
pub struct RenderArgs {
    /// A motion: float32 `.npy` [frames, joints, 3], metres, y up (what `generate` writes), or
    /// a `.bvh` with the model's joint names.
    motion: PathBuf,
    /// Units of a BVH motion: auto (cm when bones are longer than 2 units), m or cm.
    #[arg(long, value_parser = super::units, default_value = "auto")]
    bvh_units: mofusion_runtime::bvh::Units,
    /// The GIF to write.
    #[arg(short, long)]
    output: PathBuf,
    /// The model whose skeleton (bones, left and right) the motion has (default: the shipped model).
    #[arg(long)]
    model: Option<PathBuf>,
    /// Degrees around the vertical axis (0: from the front).
    #[arg(long, default_value_t = 35.0)]
    azimuth: f64,
    /// Degrees above the horizon.
    #[arg(long, default_value_t = 15.0)]
    elevation: f64,
    /// Pixels of each frame (square).
    #[arg(long, default_value_t = 256)]
    size: u16,
    /// A still image of this many evenly spaced frames side by side instead of an animation.
    #[arg(long, default_value_t = 0)]
    strip: usize,
}

pub fn run(a: RenderArgs) -> Result<String, Failure> {
    let ext = a.output.extension().and_then(|e| e.to_str()).unwrap_or("");
    if !ext.eq_ignore_ascii_case("gif") {
        return Err(format!("{}: the output must be a .gif", a.output.display()).into());
    }
    if !(16..=2048).contains(&a.size) || a.strip > 32 {
        return Err("--size must be in 16..=2048 and --strip at most 32".into());
    }
    let model_path = match &a.model {
        Some(m) => m.clone(),
        None => super::default_model::find()?,
    };
    let model = Model::load(&model_path).map_err(|e| format!("{}: {e}", model_path.display()))?;
    let skeleton = &model.config.file.skeleton;
    let joints = skeleton.parents.len();
    let positions = motion_io::read(&a.motion, skeleton, model.core_config().fps, a.bvh_units)?;
    let frames = positions.len() / (joints * 3);
    let cam = Camera { azimuth: a.azimuth, elevation: a.elevation, width: a.size, height: a.size };
    let r = Renderer::new(&positions, joints, &skeleton.parents, &skeleton.names, cam);
    let bytes = gif(&r, model.core_config().fps, a.strip).map_err(|e| Failure::Run(format!("GIF encoding: {e}")))?;
    fsutil::write_atomic(&a.output, &bytes)
        .map_err(|e| Failure::Run(format!("cannot write {}: {e}", a.output.display())))?;
    Ok(format!("{}: {} frames of {} joints, {} bytes\n", a.output.display(), frames, joints, bytes.len()))
}
