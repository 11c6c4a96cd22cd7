//! `mofusion-export`: the bridge from PyTorch checkpoints to model files. This first
//! version lists what a config implies; conversion and quantisation build on it.

use clap::{Parser, Subcommand};
use mofusion_export::spec_report;
use std::process::ExitCode;

#[derive(Parser)]
#[command(name = "mofusion-export", version, about = "Convert and check MoFusion models")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// List every tensor (name and shape) a model config implies, in load order.
    Spec {
        /// A config JSON file (the `config` entry of a model file's metadata).
        config: String,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Spec { config } => std::fs::read_to_string(&config)
            .map_err(|e| format!("cannot read {config}: {e}"))
            .and_then(|json| spec_report(&json).map_err(|e| format!("{config}: {e}"))),
    };
    match result {
        Ok(text) => {
            print!("{text}");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
