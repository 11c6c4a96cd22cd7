//! `mofusion retarget`: a motion → a robot's joint trajectory at its control rate.

use super::Failure;
use clap::Args;
use mofusion::generate::lock_feet;
use mofusion::io::{motion as motion_io, npy};
use mofusion::robot::{planted, retarget, Mapping, RetargetOptions, Robot};
use mofusion::{Model, Motion};
use std::path::{Path, PathBuf};

#[derive(Args, Debug)]
#[command(
    after_help = "Examples:\n  mofusion retarget walk.npy --robot g1 -o walk-g1.csv\n  mofusion retarget walk.npy --robot h1 -o walk-h1.json --rate 100\n  mofusion retarget walk.bvh --robot my_robot.urdf --map my_robot.map.json -o walk.npy --qpos"
)]
pub struct RetargetArgs {
    /// A motion: float32 `.npy` [frames, joints, 3] (what `generate` writes; its
    /// `NAME.contacts.npy` beside it is used when present) or a `.bvh` with the model's joints.
    pub motion: PathBuf,
    /// The robot: `g1` or `h1` (Unitree's, built in), a URDF file or an MJCF `.xml`.
    #[arg(long)]
    pub robot: String,
    /// The mapping of the model's joints to the robot's bodies (JSON, docs/ROBOTS.md); built in
    /// for g1 and h1.
    #[arg(long)]
    pub map: Option<PathBuf>,
    /// `.csv`, `.npy` (float32 [frames, columns]) or `.json`; columns named in docs/ROBOTS.md.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Control frames per second.
    #[arg(long, default_value_t = 50.0)]
    pub rate: f64,
    /// Write MuJoCo's `qpos` (root position, quaternion w x y z, joints) without the time column.
    #[arg(long)]
    pub qpos: bool,
    /// Do not lock the feet at their contacts before retargeting.
    #[arg(long)]
    pub no_foot_lock: bool,
    /// The model whose skeleton the motion has (default: the shipped model).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Also draw the robot's links: an HTML viewer (`.html`) or an animated GIF (`.gif`).
    #[arg(long)]
    pub view: Option<PathBuf>,
    /// Also write the IK's targets per frame (JSON: bodies, points, positions, weights), to run
    /// another solver on the same problem (`export/python/robot_peer.py`).
    #[arg(long)]
    pub targets: Option<PathBuf>,
    /// Units of a BVH motion: auto, m or cm.
    #[arg(long, value_parser = super::units, default_value = "auto")]
    pub bvh_units: mofusion::io::bvh::Units,
}

/// The robot of `--robot` and its mapping (`--map`, or the built-in one).
pub fn robot_and_mapping(robot: &str, map: Option<&Path>) -> Result<(Robot, Mapping), Failure> {
    let robot = Robot::open(robot).map_err(|e| e.to_string())?;
    let mapping = match map {
        Some(p) => Mapping::read(p).map_err(|e| e.to_string())?,
        None => Mapping::built_in(&robot).ok_or_else(|| {
            format!("robot `{}` has no built-in mapping: give one with --map (docs/ROBOTS.md)", robot.name)
        })?,
    };
    Ok((robot, mapping))
}

/// Retarget `motion` (feet already locked or not, as the caller chose) and write the
/// trajectory to `output`; the summary line.
pub fn write_trajectory(
    robot: &Robot,
    mapping: &Mapping,
    skeleton: &mofusion::model::config::Skeleton,
    motion: &Motion,
    rate: f64,
    qpos: bool,
    output: &Path,
    view: Option<&Path>,
    targets: Option<&Path>,
) -> Result<String, Failure> {
    let planted = planted(motion, skeleton);
    let start = std::time::Instant::now();
    let options = RetargetOptions { rate };
    let t = retarget(robot, mapping, skeleton, &motion.positions, motion.fps, &planted, &options)
        .map_err(|e| e.to_string())?;
    let seconds = start.elapsed().as_secs_f64();
    t.write(output, qpos).map_err(Failure::Run)?;
    if let Some(v) = view {
        write_view(robot, &t, v)?;
    }
    if let Some(p) = targets {
        t.write_targets(p).map_err(Failure::Run)?;
    }
    let worst = t.rms.iter().fold(0.0f64, |m, &v| m.max(v));
    let mean = t.rms.iter().sum::<f64>() / t.rms.len().max(1) as f64;
    Ok(format!(
        "{}: {} frames at {} Hz of {} ({} joints), scale {:.3}; targets missed by {:.1} mm rms (worst frame \
         {:.1} mm); retargeted in {:.1} ms ({:.0} frames/s)\n",
        output.display(),
        t.frames,
        t.rate,
        t.robot,
        t.joint_names.len(),
        t.scale,
        mean * 1e3,
        worst * 1e3,
        seconds * 1e3,
        t.frames as f64 / seconds.max(1e-9)
    ))
}

pub fn run(a: RetargetArgs) -> Result<String, Failure> {
    motion_io::check_output(&a.output).map_err(Failure::Input)?;
    let (robot, mapping) = robot_and_mapping(&a.robot, a.map.as_deref())?;
    let model_path = match &a.model {
        Some(m) => m.clone(),
        None => super::default_model::find()?,
    };
    let model = Model::load(&model_path).map_err(|e| format!("{}: {e}", model_path.display()))?;
    let skeleton = &model.config.file.skeleton;
    let mut motion = read_motion(&a.motion, &model, a.bvh_units)?;
    if !a.no_foot_lock {
        lock_feet(&mut motion, skeleton).map_err(|e| format!("foot lock: {e}"))?;
    }
    write_trajectory(
        &robot,
        &mapping,
        skeleton,
        &motion,
        a.rate,
        a.qpos,
        &a.output,
        a.view.as_deref(),
        a.targets.as_deref(),
    )
}

/// The robot's links as a stick figure: the HTML viewer (`.html`) or an animated GIF (`.gif`).
fn write_view(robot: &Robot, t: &mofusion::robot::Trajectory, path: &Path) -> Result<(), Failure> {
    let positions = t.body_positions(robot);
    let bodies = robot.bodies.len();
    let parents: Vec<i64> = robot.bodies.iter().map(|b| b.parent.map_or(-1, |p| p as i64)).collect();
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
    let bytes = match ext.as_str() {
        "html" => mofusion::render::viewer::html(&positions, bodies, &parents, &robot.body_names, t.rate).into_bytes(),
        "gif" => {
            let cam = mofusion::render::Camera { azimuth: 35.0, elevation: 15.0, width: 256, height: 256 };
            let r = mofusion::render::Renderer::new(&positions, bodies, &parents, &robot.body_names, cam);
            mofusion::render::gif::gif(&r, t.rate, 0).map_err(|e| Failure::Run(format!("GIF encoding: {e}")))?
        }
        _ => return Err(format!("--view {}: an .html viewer or a .gif", path.display()).into()),
    };
    mofusion::io::atomic::write_atomic(path, &bytes).map_err(|e| Failure::Run(format!("{}: {e}", path.display())))
}

/// The motion and, for an `.npy` with `NAME.contacts.npy` beside it, the model's contacts.
fn read_motion(path: &Path, model: &Model, units: mofusion::io::bvh::Units) -> Result<Motion, Failure> {
    let skeleton = &model.config.file.skeleton;
    let fps = model.core_config().fps;
    let joints = skeleton.names.len();
    let positions = motion_io::read(path, skeleton, fps, units)?;
    let frames = positions.len() / (3 * joints);
    let contact_joints: Vec<usize> = model.core_config().representation.contacts.iter().copied().collect();
    let side = motion_io::contacts_path(path);
    let (contact_joints, contacts) = if !contact_joints.is_empty() && side.is_file() {
        let (shape, c) = npy::read(&side).map_err(|e| format!("{}: {e}", side.display()))?;
        if shape != [frames, contact_joints.len()] {
            return Err(
                format!("{}: shape {shape:?}, expected [{frames}, {}]", side.display(), contact_joints.len()).into()
            );
        }
        (contact_joints, c)
    } else {
        (vec![], vec![])
    };
    Ok(Motion { fps, frames, joints, positions, contact_joints, contacts })
}
