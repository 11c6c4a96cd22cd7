//! Pictures of a motion: a GIF or strip of a stick figure (`gif`), a self-contained HTML
//! viewer (`viewer`) and mp4 through ffmpeg where it is installed (`video`).

pub mod gif;
pub mod video;
pub mod viewer;

pub use gif::{side, Camera, Renderer};
