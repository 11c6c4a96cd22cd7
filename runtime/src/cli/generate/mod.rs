//! `mofusion generate`: one request from the command line to a motion file.

mod condition;
mod samples;

use super::Failure;
use clap::Args;
use condition::{condition, known_parts, length, music_of};
use mofusion::io::npy;
use mofusion::{Generator, GeneratorOptions, KnownMotion, Model, Request, Threaded};
use mofusion_core::{Method, Spacing};
use samples::{samples_in_parallel, Samples};
use std::path::PathBuf;
use std::time::Instant;

/// `--spacing`: the names of [`Spacing::as_str`].
fn spacing(name: &str) -> Result<Spacing, String> {
    Spacing::parse(name).ok_or_else(|| {
        let names: Vec<&str> = Spacing::ALL.iter().map(|s| s.as_str()).collect();
        format!("`{name}` is not one of {}", names.join(", "))
    })
}

#[derive(Args, Debug)]
#[command(
    allow_negative_numbers = true,
    after_help = "Examples:\n  mofusion generate --prompt \"a person walks happily\" --seconds 4 --steps 20 -o walk.npy\n  mofusion generate --prompt \"a person bows sadly\" --seconds 3 -o bow.bvh\n  mofusion generate MODEL --music song.mp3 --guidance 2.5 -o dance.json\n  mofusion generate --known walk.npy --forecast 30 --seconds 4 -o continued.csv"
)]
pub struct GenerateArgs {
    /// A model file (default: the shipped model, `models/bandai-text-int8.safetensors`).
    model: Option<String>,
    /// Where to write the motion, metres, y up, by extension: `.npy` (float32 [frames, joints,
    /// 3]), `.json`, `.csv` (frame, joint, x, y, z) or `.bvh` (rotations solved from the
    /// positions on the model's rest skeleton). A model with contact channels also writes
    /// NAME.contacts.npy beside it (float32 [frames, contact joints]; above 0.5: planted).
    #[arg(short, long)]
    output: PathBuf,
    /// Length in seconds (at the model's fps).
    #[arg(long, conflicts_with = "frames")]
    seconds: Option<f64>,
    /// Length in frames.
    #[arg(long)]
    frames: Option<usize>,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// DDIM steps (ignored with --ddpm; default: the model file's recommended sampler, else 20).
    #[arg(long)]
    steps: Option<u32>,
    /// DDIM η: 0 deterministic, 1 DDPM-like (default: the model's recommendation, else 0).
    #[arg(long)]
    eta: Option<f32>,
    /// DDIM timestep spacing: linspace, leading or trailing.
    #[arg(long, value_parser = spacing, default_value = "trailing")]
    spacing: Spacing,
    /// Ancestral DDPM over all T steps instead of DDIM.
    #[arg(long)]
    ddpm: bool,
    /// Hold each foot still where it is planted (the model's predicted contacts, else contacts
    /// detected on the motion), by IK on the leg blended over 5 frames. On by default for
    /// `.bvh`; `--foot-lock` turns it on for the other formats.
    #[arg(long, conflicts_with = "no_foot_lock")]
    foot_lock: bool,
    /// Write the motion as the model made it, feet unlocked (also for `.bvh`).
    #[arg(long)]
    no_foot_lock: bool,
    /// Give every bone the skeleton's rest length, keeping its direction (the model predicts
    /// joints one by one, so its bones stretch by millimetres to centimetres). Before the foot
    /// lock. A `.bvh` is rigid by construction; this makes `.npy` and `.json` positions so.
    #[arg(long)]
    rigid: bool,
    /// Classifier-free guidance weight (default: the model's recommendation, else 1: none; 1
    /// without a condition).
    #[arg(long)]
    guidance: Option<f32>,
    /// Conditioning features, float32 `.npy` [tokens, features]: log-mel frames for an audio
    /// model, text-encoder token features for a text model.
    #[arg(long, conflicts_with = "music")]
    condition: Option<PathBuf>,
    /// A prompt of the model file's prompt bank (`mofusion-export prompt-bank`), for a text model.
    #[arg(long, conflicts_with_all = ["condition", "text"])]
    prompt: Option<String>,
    /// Text to encode on the device with --text-encoder, for a text model.
    #[arg(long, requires = "text_encoder", conflicts_with = "condition")]
    text: Option<String>,
    /// A text-encoder file (`mofusion-export text-encoder … --vocab`).
    #[arg(long)]
    text_encoder: Option<PathBuf>,
    /// Music for an audio model (WAV, FLAC, OGG/Vorbis, MP3): decoded, resampled and turned
    /// into log-mel frames on the device. Without a length, the motion lasts as long as it.
    #[arg(long)]
    music: Option<PathBuf>,
    /// Known motion, float32 `.npy` [frames, joints, 3] in metres or a `.bvh` with the model's
    /// joint names, with --forecast, --keyframes or --joints saying which parts are held.
    #[arg(long)]
    known: Option<PathBuf>,
    /// Hold the first N frames of --known (forecasting from a seed motion).
    #[arg(long, requires = "known")]
    forecast: Option<usize>,
    /// Hold these frames of --known (in-betweening), e.g. 0,60,119.
    #[arg(long, requires = "known", value_delimiter = ',')]
    keyframes: Vec<usize>,
    /// Hold these joints of --known in every frame (include the root, joint 0).
    #[arg(long, requires = "known", value_delimiter = ',')]
    joints: Vec<usize>,
    /// Units of a BVH --known: auto (cm when bones are longer than 2 units), m or cm.
    #[arg(long, value_parser = super::units, default_value = "auto")]
    bvh_units: mofusion::io::bvh::Units,
    /// A `.bvh` output with rotations only (rest bone lengths; the file then gives the
    /// positions back only to within the motion's bone-length variation).
    #[arg(long)]
    bvh_rigid: bool,
    /// Threads (default: MOFUSION_THREADS, else one per core).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=256))]
    threads: Option<u32>,
    /// Print nothing on stderr.
    #[arg(long, short)]
    quiet: bool,
    /// Print the summary (frames, seconds of motion, wall time, real-time factor) as JSON.
    #[arg(long)]
    json: bool,
    /// K motions from seeds seed … seed+K−1: one `.npy` of [K, frames, joints, 3], or
    /// NAME-0.ext … NAME-(K−1).ext for .json and .csv.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=10_000))]
    samples: u32,
    /// Retarget to a robot (`g1`, `h1` or a URDF) and write its joint trajectory to -o
    /// (`.csv`, `.npy`, `.json`; as `mofusion retarget`, feet locked unless --no-foot-lock).
    #[arg(long)]
    robot: Option<String>,
    /// The mapping of the model's joints to the robot's bodies (built in for g1 and h1).
    #[arg(long, requires = "robot")]
    robot_map: Option<PathBuf>,
    /// The robot's control rate, frames per second.
    #[arg(long, requires = "robot", default_value_t = 50.0)]
    rate: f64,
}

pub fn run(a: GenerateArgs) -> Result<String, Failure> {
    let path = match &a.model {
        Some(m) => PathBuf::from(m),
        None => super::default_model::find()?,
    };
    mofusion::io::motion::check_output(&a.output)?;
    let model = Model::load(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    let fps = model.core_config().fps;
    let music = music_of(&a, &model)?;
    let frames = length(&a, music.as_ref(), fps)?;
    let advice = model.config.sampler();
    let mut req = Request::new(frames);
    req.seed = a.seed;
    req.guidance = a.guidance.unwrap_or(advice.guidance);
    let (steps, eta) = (a.steps.unwrap_or(advice.steps), a.eta.unwrap_or(advice.eta));
    req.method = if a.ddpm { Method::Ddpm } else { Method::Ddim { steps, eta, spacing: a.spacing } };
    let file = a.condition.as_ref().map(|p| npy::read(p)).transpose().map_err(|e| e.to_string())?;
    let mut computed = vec![];
    req.condition = condition(&a, &model, music.as_ref(), file.as_ref(), &mut computed, &mut req.guidance)?;
    let joints = model.core_config().joints();
    let skeleton = &model.config.file.skeleton;
    let (known, mask) = known_parts(&a, skeleton, fps, frames, joints)?.unzip();
    if let (Some(positions), Some(mask)) = (&known, &mask) {
        req.known = Some(KnownMotion { positions, mask });
    }
    // memory for this request, not for the model's longest window: a motion shorter than the
    // window is one window of its own (padded) length either way, so the bits are the same
    let multiple = model.core_config().frame_multiple();
    let window = (frames < model.config.file.window_frames).then(|| frames.div_ceil(multiple) * multiple);
    let options = GeneratorOptions { guidance: req.guidance != 1.0, window_frames: window, ..Default::default() };
    let threads;
    let compute: &Threaded = match a.threads {
        Some(n) => {
            threads = Threaded::new(n as usize);
            &threads
        }
        None => Threaded::global(),
    };
    let mut generator = Generator::new(&model, compute, options).map_err(|e| e.to_string())?;
    let k = a.samples as usize;
    let is_bvh = a.output.extension().is_some_and(|e| e.eq_ignore_ascii_case("bvh"));
    let robot = match &a.robot {
        Some(r) if k > 1 || is_bvh => {
            return Err(format!("--robot {r}: one motion, written as .csv, .npy or .json").into());
        }
        Some(r) => Some(super::retarget::robot_and_mapping(r, a.robot_map.as_deref())?),
        None => None,
    };
    let lock = a.foot_lock || ((is_bvh || robot.is_some()) && !a.no_foot_lock);
    let mut out = Samples { a: &a, skeleton, lock, k, all: Vec::new(), all_contacts: Vec::new(), last: None };
    let start = Instant::now();
    let mut bar = super::progress::Bar::new(!a.quiet);
    let lanes = compute.threads().min(k);
    if lanes > 1 {
        // samples side by side, one per thread, each on a one-thread generator: the same
        // bits as one after another (results never depend on the thread count)
        let results = samples_in_parallel(&model, compute, options, &req, a.seed, k, lanes, &mut bar);
        for (i, m) in results.into_iter().enumerate() {
            let m = m.inspect_err(|_| bar.finish())?;
            out.keep(i, m)?;
        }
    } else {
        for i in 0..k {
            req.seed = a.seed.wrapping_add(i as u64);
            bar.sample(i, k);
            let m = generator.generate_with(&req, &mut |p| bar.update(p)).map_err(|e| {
                bar.finish();
                e.to_string()
            })?;
            out.keep(i, m)?;
        }
    }
    bar.finish();
    let seconds = start.elapsed().as_secs_f64();
    let motion = out.finish(robot.as_ref())?;
    Ok(format!("{}{}", summary(&a, &motion.0, k, fps, seconds), motion.1))
}

/// What `generate` prints: the output, its length and the real-time factor (or as JSON).
fn summary(a: &GenerateArgs, motion: &mofusion::Motion, k: usize, fps: f64, seconds: f64) -> String {
    let motion_seconds = k as f64 * motion.frames as f64 / fps;
    let rtf = motion_seconds / seconds.max(1e-9);
    if a.json {
        let summary = serde_json::json!({
            "output": a.output.display().to_string(),
            "samples": a.samples,
            "frames": motion.frames,
            "joints": motion.joints,
            "fps": fps,
            "seconds_of_motion": motion_seconds,
            "wall_seconds": seconds,
            "real_time_factor": rtf,
        });
        return format!("{summary}\n");
    }
    let samples = if k > 1 { format!("{k} samples × ") } else { String::new() };
    format!(
        "{}: {samples}{} frames ({motion_seconds:.2} s at {fps} fps), {} joints, in {seconds:.2} s ({rtf:.1}× real time)\n",
        a.output.display(),
        motion.frames,
        motion.joints,
    )
}
