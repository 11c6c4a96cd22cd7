//! `mofusion`: the command line of the runtime.

mod cli;

use clap::{Parser, Subcommand};
use cli::{bench, eval, generate, info, render, retarget, Failure};
use mofusion::Model;
use std::process::ExitCode;

#[derive(Parser)]
#[command(name = "mofusion", version, about = "MoFusion motion diffusion on CPU")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Print a model file's config, parameter count, weight types, size and workspace.
    #[command(after_help = "Examples:\n  mofusion info models/bandai-text-int8.safetensors --frames 300\n  \
                      mofusion info models/bandai-text-int8.safetensors --plan --frames 120   # a firmware's workspace")]
    Info {
        /// A model file (.safetensors with the config in its metadata).
        model: String,
        /// Frames to plan the workspace for (default: 10 s at 30 fps, rounded up to 304).
        #[arg(long, default_value_t = 304)]
        frames: usize,
        /// Print only the sampling workspace for --frames, as numbers and a Rust constant a
        /// firmware build can paste (`static mut WORKSPACE: [f32; N]`).
        #[arg(long)]
        plan: bool,
        /// With --plan: reserve classifier-free guidance's second pass.
        #[arg(long, requires = "plan")]
        guidance: bool,
    },
    /// The log-mel frames the audio front end gives for a music file, as float32 `.npy`
    /// [frames, bands] (MODEL.md's settings, or a model file's with --model).
    #[command(after_help = "Example: mofusion mel song.mp3 -o song-mel.npy")]
    Mel {
        audio: std::path::PathBuf,
        #[arg(short, long)]
        output: std::path::PathBuf,
        #[arg(long)]
        model: Option<String>,
    },
    /// Generate a motion (DDIM or DDPM, guidance, seed motion, keyframes, any length).
    Generate(Box<generate::GenerateArgs>),
    /// Draw a motion as a stick figure: an animated GIF (or a still strip), an mp4, an HTML viewer.
    Render(render::RenderArgs),
    /// How fast a model runs here: step p50/p95, whole generations, real-time factor.
    Bench(bench::BenchArgs),
    /// What a motion looks like: bone-length std, asymmetry, foot slide per contact step, jitter
    /// of the root and the limbs, speed, lean, hand and foot lift; BAS; FID against real motion.
    Eval(eval::EvalArgs),
    /// A motion → a robot's joint trajectory (URDF; G1 and H1 built in) at its control rate.
    Retarget(Box<retarget::RetargetArgs>),
}

fn run(cli: Cli) -> Result<(), Failure> {
    match cli.command {
        Command::Info { model, frames, plan, guidance } => {
            let m = Model::load(&model).map_err(|e| format!("{model}: {e}"))?;
            let report = if plan { info::plan(&m, &model, frames, guidance) } else { info::report(&m, &model, frames) }
                .map_err(|e| e.to_string())?;
            print!("{report}");
            Ok(())
        }
        Command::Mel { audio, output, model } => {
            let cfg = match model {
                Some(m) => {
                    let m = Model::load(&m).map_err(|e| format!("{m}: {e}"))?;
                    m.core_config().audio
                }
                None => mofusion_core::audio::MelConfig::MOFUSION,
            };
            let a = mofusion::io::audio::decode_file(&audio).map_err(|e| format!("{}: {e}", audio.display()))?;
            let (mel, frames) =
                mofusion::io::audio::log_mel(&a, cfg).map_err(|e| format!("{}: {e}", audio.display()))?;
            mofusion::io::npy::write(&output, &[frames, cfg.n_mels], &mel)
                .map_err(|e| Failure::Run(format!("cannot write {}: {e}", output.display())))?;
            println!(
                "{}: {frames} frames × {} bands from {:.2} s at {} Hz ({} channels)",
                output.display(),
                cfg.n_mels,
                a.samples.len() as f64 / a.sample_rate as f64,
                a.sample_rate,
                a.channels
            );
            Ok(())
        }
        Command::Generate(args) => {
            print!("{}", generate::run(*args)?);
            Ok(())
        }
        Command::Render(args) => {
            print!("{}", render::run(args)?);
            Ok(())
        }
        Command::Bench(args) => {
            print!("{}", bench::run(args)?);
            Ok(())
        }
        Command::Eval(args) => {
            print!("{}", eval::run(args)?);
            Ok(())
        }
        Command::Retarget(args) => {
            print!("{}", retarget::run(*args)?);
            Ok(())
        }
    }
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", e.message());
            ExitCode::from(e.code())
        }
    }
}
