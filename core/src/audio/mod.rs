//! The audio front end of `docs/MODEL.md`: resampling to 16 kHz and a streaming log-mel
//! spectrogram matching `librosa.feature.melspectrogram` (Slaney mel scale and norm).

pub mod fft;
#[cfg(feature = "f32-fft")]
pub mod fft32;
pub mod mel;
pub mod resample;

pub use mel::{LogMel, MelConfig};
pub use resample::{resample, resampled_len};
