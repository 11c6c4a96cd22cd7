//! Audio files to the model's conditioning: decode (WAV, FLAC, OGG/Vorbis, MP3 through
//! symphonia; any rate, channel count and sample type) to mono f32, resample to the model's
//! rate, and take the log-mel frames of `mofusion_core::audio`.

use mofusion_core::audio::{LogMel, MelConfig};
use std::fmt;
use std::path::Path;
use symphonia::core::audio::SampleBuffer;
use symphonia::core::codecs::{DecoderOptions, CODEC_TYPE_NULL};
use symphonia::core::errors::Error as SymphoniaError;
use symphonia::core::formats::FormatOptions;
use symphonia::core::io::MediaSourceStream;
use symphonia::core::meta::MetadataOptions;
use symphonia::core::probe::Hint;

/// Decoded audio: mono (the channels averaged), f32 in [−1, 1].
#[derive(Clone, Debug, PartialEq)]
pub struct Audio {
    pub sample_rate: u32,
    /// Channels of the source.
    pub channels: usize,
    pub samples: Vec<f32>,
}

#[derive(Debug, Clone, PartialEq)]
pub enum AudioError {
    Io(String),
    /// The container or codec is not one this build decodes.
    Unsupported(String),
    /// The file is damaged.
    Corrupt(String),
    /// The file decodes to no samples.
    Empty,
    NonFinite {
        index: usize,
    },
    /// Longer than [`MAX_SECONDS`].
    TooLong {
        seconds: f64,
    },
    Mel(mofusion_core::Error),
}

impl fmt::Display for AudioError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            AudioError::Io(e) => write!(f, "{e}"),
            AudioError::Unsupported(e) => write!(f, "unsupported audio (WAV, FLAC, OGG/Vorbis and MP3 are read): {e}"),
            AudioError::Corrupt(e) => write!(f, "corrupted audio: {e}"),
            AudioError::Empty => write!(f, "the audio has no samples"),
            AudioError::NonFinite { index } => write!(f, "the audio holds a NaN or infinite sample at {index}"),
            AudioError::TooLong { seconds } => {
                write!(f, "the audio lasts {seconds:.0} s or more; at most {MAX_SECONDS:.0} s are decoded")
            }
            AudioError::Mel(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for AudioError {}

fn classify(e: SymphoniaError) -> AudioError {
    match e {
        SymphoniaError::Unsupported(what) => AudioError::Unsupported(what.to_string()),
        SymphoniaError::IoError(e) => AudioError::Corrupt(format!("the stream ends early ({e})")),
        other => AudioError::Corrupt(other.to_string()),
    }
}

/// Decode a file; its extension is a hint to the format probe.
pub fn decode_file(path: &Path) -> Result<Audio, AudioError> {
    let bytes = crate::read::read_capped(path, crate::read::MAX_AUDIO_BYTES)
        .map_err(|e| AudioError::Io(format!("cannot read {}: {e}", path.display())))?;
    decode(bytes, path.extension().and_then(|e| e.to_str()))
}

/// The sample rates decoded, Hz: anything else is refused before decoding (a file declaring
/// 1 Hz once made the resampler ask for 32 GB).
pub const MIN_SAMPLE_RATE: u32 = 4_000;
pub const MAX_SAMPLE_RATE: u32 = 192_000;
/// The longest audio decoded, seconds (the generator's longest motion), checked against the
/// declared length before decoding and against the samples while decoding.
pub const MAX_SECONDS: f64 = 600.0;

fn check_rate(rate: u32) -> Result<(), AudioError> {
    if (MIN_SAMPLE_RATE..=MAX_SAMPLE_RATE).contains(&rate) {
        Ok(())
    } else {
        Err(AudioError::Unsupported(format!(
            "sample rate {rate} Hz: this build decodes {MIN_SAMPLE_RATE} to {MAX_SAMPLE_RATE} Hz"
        )))
    }
}

/// A WAV file's declared sample rate, read before the decoder sees it (symphonia panics on 0).
fn wav_rate(bytes: &[u8]) -> Option<u32> {
    if bytes.len() < 12 || &bytes[..4] != b"RIFF" || &bytes[8..12] != b"WAVE" {
        return None;
    }
    let mut at = 12usize;
    while at + 8 <= bytes.len() {
        let size = u32::from_le_bytes([bytes[at + 4], bytes[at + 5], bytes[at + 6], bytes[at + 7]]) as usize;
        if &bytes[at..at + 4] == b"fmt " && at + 16 <= bytes.len() {
            return Some(u32::from_le_bytes([bytes[at + 12], bytes[at + 13], bytes[at + 14], bytes[at + 15]]));
        }
        at = at.checked_add(8 + size + (size & 1))?;
    }
    None
}

/// Decode the bytes of an audio file: at most [`MAX_SECONDS`], sample rates in
/// [`MIN_SAMPLE_RATE`]..=[`MAX_SAMPLE_RATE`]; a decoder that fails on a hostile file is an
/// error, not a crash.
pub fn decode(bytes: Vec<u8>, extension: Option<&str>) -> Result<Audio, AudioError> {
    if bytes.is_empty() {
        return Err(AudioError::Empty);
    }
    if let Some(rate) = wav_rate(&bytes) {
        check_rate(rate)?;
    }
    std::panic::catch_unwind(move || decode_checked(bytes, extension))
        .unwrap_or_else(|_| Err(AudioError::Corrupt("the decoder failed on this file (damaged or malformed)".into())))
}

fn decode_checked(bytes: Vec<u8>, extension: Option<&str>) -> Result<Audio, AudioError> {
    let mss = MediaSourceStream::new(Box::new(std::io::Cursor::new(bytes)), Default::default());
    let mut hint = Hint::new();
    if let Some(ext) = extension {
        hint.with_extension(ext);
    }
    let probed = symphonia::default::get_probe()
        // gapless: packets say how many decoded frames are encoder delay or padding (MP3's
        // LAME tag, Vorbis's last granule position) and the decoders cut them, as librosa does
        .format(&hint, mss, &FormatOptions { enable_gapless: true, ..Default::default() }, &MetadataOptions::default())
        .map_err(classify)?;
    let mut format = probed.format;
    let track = format
        .tracks()
        .iter()
        .find(|t| t.codec_params.codec != CODEC_TYPE_NULL)
        .ok_or_else(|| AudioError::Unsupported("no audio track".into()))?;
    let track_id = track.id;
    let declared = track.codec_params.n_frames;
    let mut sample_rate = track.codec_params.sample_rate.unwrap_or(0);
    if sample_rate != 0 {
        check_rate(sample_rate)?;
        if let Some(n) = declared {
            let seconds = n as f64 / sample_rate as f64;
            if seconds > MAX_SECONDS {
                return Err(AudioError::TooLong { seconds });
            }
        }
    }
    let mut decoder =
        symphonia::default::get_codecs().make(&track.codec_params, &DecoderOptions::default()).map_err(classify)?;
    let mut samples = Vec::new();
    let mut channels = 0usize;
    loop {
        let packet = match format.next_packet() {
            Ok(p) => p,
            Err(SymphoniaError::IoError(e)) if e.kind() == std::io::ErrorKind::UnexpectedEof => break,
            Err(SymphoniaError::ResetRequired) => break,
            Err(e) => return Err(classify(e)),
        };
        if packet.track_id() != track_id {
            continue;
        }
        let decoded = match decoder.decode(&packet) {
            Ok(d) => d,
            Err(SymphoniaError::DecodeError(e)) => return Err(AudioError::Corrupt(e.to_string())),
            Err(e) => return Err(classify(e)),
        };
        let spec = *decoded.spec();
        sample_rate = spec.rate;
        check_rate(sample_rate)?;
        channels = spec.channels.count();
        if samples.len() as f64 > MAX_SECONDS * sample_rate as f64 {
            return Err(AudioError::TooLong { seconds: samples.len() as f64 / sample_rate as f64 });
        }
        let mut buf = SampleBuffer::<f32>::new(decoded.capacity() as u64, spec);
        buf.copy_interleaved_ref(decoded);
        // (the decoder has already cut the packet's trim_start / trim_end frames)
        for frame in buf.samples().chunks_exact(channels.max(1)) {
            samples.push(frame.iter().sum::<f32>() / channels as f32);
        }
    }
    finish(&mut samples, declared, sample_rate)?;
    Ok(Audio { sample_rate, channels, samples })
}

/// The decoded mono samples cut to (and checked against) the length the file declares, then
/// checked: some samples, all finite, a sample rate.
fn finish(samples: &mut Vec<f32>, declared: Option<u64>, sample_rate: u32) -> Result<(), AudioError> {
    if let Some(n) = declared.filter(|&n| n > 0) {
        // a stream that decodes past its declared length (Vorbis's last page past its final
        // granule position) ends where it says
        if samples.len() as u64 > n {
            samples.truncate(n as usize);
        }
        if (samples.len() as u64) < n {
            return Err(AudioError::Corrupt(format!(
                "the file declares {n} samples per channel, only {} are there (truncated or damaged?)",
                samples.len()
            )));
        }
    }
    if samples.is_empty() {
        return Err(AudioError::Empty);
    }
    if let Some(index) = samples.iter().position(|s| !s.is_finite()) {
        return Err(AudioError::NonFinite { index });
    }
    if sample_rate == 0 {
        return Err(AudioError::Corrupt("no sample rate".into()));
    }
    Ok(())
}

/// Log-mel frames `[frames, n_mels]` of `audio`, resampled to `cfg.sample_rate` first.
pub fn log_mel(audio: &Audio, cfg: MelConfig) -> Result<(Vec<f32>, usize), AudioError> {
    let resampled;
    let x = if audio.sample_rate == cfg.sample_rate {
        &audio.samples
    } else {
        resampled = crate::io::resample::resample(&audio.samples, audio.sample_rate, cfg.sample_rate)
            .map_err(AudioError::Mel)?;
        &resampled
    };
    let mut mel = Box::new(LogMel::new(cfg).map_err(AudioError::Mel)?);
    let mut out = Vec::with_capacity(cfg.frames(x.len()) * cfg.n_mels);
    let mut keep = |f: &[f32]| out.extend_from_slice(f);
    mel.push(x, &mut keep).map_err(AudioError::Mel)?;
    mel.finish(&mut keep);
    let frames = out.len() / cfg.n_mels;
    Ok((out, frames))
}
