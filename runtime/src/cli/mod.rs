//! The `mofusion` subcommands: argument parsing and printing around the library.

pub mod bench;
pub mod default_model;
pub mod eval;
pub mod generate;
pub mod info;
pub mod progress;
pub mod render;
pub mod retarget;

/// `--bvh-units`: auto, m or cm.
pub fn units(name: &str) -> Result<mofusion::io::bvh::Units, String> {
    use mofusion::io::bvh::Units;
    match name {
        "auto" => Ok(Units::Auto),
        "m" => Ok(Units::Metres),
        "cm" => Ok(Units::Centimetres),
        _ => Err(format!("`{name}` is not one of auto, m, cm")),
    }
}

/// Why a command failed, for its exit code: bad usage or input (2, as clap's own usage
/// errors), or a run that failed on good input (1: an output that cannot be written).
#[derive(Debug)]
pub enum Failure {
    Input(String),
    Run(String),
}

impl From<String> for Failure {
    fn from(s: String) -> Failure {
        Failure::Input(s)
    }
}

impl From<&str> for Failure {
    fn from(s: &str) -> Failure {
        Failure::Input(s.to_string())
    }
}

impl Failure {
    pub fn code(&self) -> u8 {
        match self {
            Failure::Input(_) => 2,
            Failure::Run(_) => 1,
        }
    }
    pub fn message(&self) -> &str {
        match self {
            Failure::Input(s) | Failure::Run(s) => s,
        }
    }
}
