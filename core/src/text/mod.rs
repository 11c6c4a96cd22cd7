//! The text front end: the transformer text encoders (BERT as in all-MiniLM-L6-v2, CLIP's
//! text tower) over one implementation.

pub mod encoder;

pub use encoder::{TextArch, TextEncoder, TextEncoderConfig};
