//! The text front end: tokenisers and the transformer text encoders (BERT as in
//! all-MiniLM-L6-v2, CLIP's text tower) over one implementation.

pub mod bpe;
pub mod encoder;
mod unicode_tables;
pub mod wordpiece;

pub use bpe::{Bpe, BpeEncoded, Merges};
pub use encoder::{TextArch, TextEncoder, TextEncoderConfig};
pub use wordpiece::{Encoded, Vocab, WordPiece};
