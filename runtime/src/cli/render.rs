//! `mofusion render`: a motion to an animated GIF (or a still strip of frames), an mp4 (with
//! ffmpeg) or a self-contained HTML viewer.

use super::Failure;
use clap::Args;
use mofusion::io::{atomic as fsutil, motion as motion_io};
use mofusion::render::gif::gif;
use mofusion::render::{Camera, Renderer};
use mofusion::Model;
use std::path::PathBuf;

/// Example: `mofusion render walk.npy -o walk.gif` (the default model's skeleton), or
/// `mofusion render walk.npy -o strip.gif --strip 6` for a still strip of 6 frames.
#[derive(Args, Debug)]
#[command(
    after_help = "Examples:\n  mofusion render walk.npy -o walk.gif\n  mofusion render walk.npy -o strip.gif --strip 6 --azimuth 70\n  mofusion render walk.bvh -o walk.html\n  mofusion render walk.npy -o walk.mp4   (needs ffmpeg on the PATH)"
)]
pub struct RenderArgs {
    /// A motion: float32 `.npy` [frames, joints, 3], metres, y up (what `generate` writes), or
    /// a `.bvh` with the model's joint names.
    motion: PathBuf,
    /// Units of a BVH motion: auto (cm when bones are longer than 2 units), m or cm.
    #[arg(long, value_parser = super::units, default_value = "auto")]
    bvh_units: mofusion::io::bvh::Units,
    /// The file to write: `.gif` (animated, or a strip), `.mp4` (needs ffmpeg on the PATH) or
    /// `.html` (a viewer: play, pause, scrub, orbit, speed; no network).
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
    let ext = a.output.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
    if !["gif", "mp4", "html"].contains(&ext.as_str()) {
        return Err(format!("{}: the output must be a .gif, .mp4 or .html", a.output.display()).into());
    }
    if let Some(dir) = a.output.parent().filter(|d| !d.as_os_str().is_empty() && !d.is_dir()) {
        return Err(format!("{}: the folder {} does not exist", a.output.display(), dir.display()).into());
    }
    if ext == "mp4" && mofusion::render::video::ffmpeg().is_none() {
        return Err("an .mp4 needs ffmpeg on the PATH, and there is none (write .gif or .html instead)".into());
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
    let fps = model.core_config().fps;
    if ext == "mp4" {
        mofusion::render::video::mp4(&r, fps, &a.output).map_err(Failure::Run)?;
        let bytes = std::fs::metadata(&a.output).map_or(0, |m| m.len());
        return Ok(format!("{}: {frames} frames of {joints} joints, {bytes} bytes\n", a.output.display()));
    }
    let bytes = if ext == "html" {
        mofusion::render::viewer::html(&positions, joints, &skeleton.parents, &skeleton.names, fps).into_bytes()
    } else {
        gif(&r, fps, a.strip).map_err(|e| Failure::Run(format!("GIF encoding: {e}")))?
    };
    fsutil::write_atomic(&a.output, &bytes)
        .map_err(|e| Failure::Run(format!("cannot write {}: {e}", a.output.display())))?;
    Ok(format!("{}: {} frames of {} joints, {} bytes\n", a.output.display(), frames, joints, bytes.len()))
}
