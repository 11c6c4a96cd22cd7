//! `mofusion`: the command line of the runtime.

mod generate_cmd;

use clap::{Parser, Subcommand};
use mofusion_runtime::{info, Model};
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
    Info {
        /// A model file (.safetensors with the config in its metadata).
        model: String,
        /// Frames to plan the workspace for (default: 10 s at 30 fps, rounded up to 304).
        #[arg(long, default_value_t = 304)]
        frames: usize,
    },
    /// Generate a motion (DDIM or DDPM, guidance, seed motion, keyframes, any length).
    Generate(Box<generate_cmd::GenerateArgs>),
}

fn run(cli: Cli) -> Result<(), String> {
    match cli.command {
        Command::Info { model, frames } => {
            let m = Model::load(&model).map_err(|e| format!("{model}: {e}"))?;
            let report = info::report(&m, &model, frames).map_err(|e| e.to_string())?;
            print!("{report}");
            Ok(())
        }
        Command::Generate(args) => {
            print!("{}", generate_cmd::run(*args)?);
            Ok(())
        }
    }
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
