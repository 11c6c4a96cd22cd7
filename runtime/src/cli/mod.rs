//! The `mofusion` subcommands: argument parsing and printing around the library.

pub mod default_model;
pub mod eval;
pub mod generate;
pub mod info;
pub mod render;
