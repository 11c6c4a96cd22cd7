//! Decoding audio files of every supported format and sample type
//! (`export/python/make_audio_files.py`: a 0.5 s 440 Hz tone at amplitude 0.5), and the
//! broken ones.

use mofusion_core::audio::MelConfig;
use mofusion_runtime::io::audio::{decode_file, log_mel, AudioError};
use std::path::{Path, PathBuf};

fn file(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("data/audio-files").join(name)
}

/// The mel band holding most energy, averaged over frames.
fn loudest_band(mel: &[f32]) -> usize {
    let mut sums = [0.0f64; 80];
    for f in mel.chunks_exact(80) {
        for (s, &v) in sums.iter_mut().zip(f) {
            *s += v as f64;
        }
    }
    (0..80).max_by(|&a, &b| sums[a].total_cmp(&sums[b])).unwrap()
}

#[test]
fn every_format_decodes_to_the_tone() {
    // the 440 Hz band of the 80-band Slaney scale over 0–8 kHz
    let band_440 = {
        let (mel, _) = log_mel(&decode_file(&file("tone-16k-pcm16.wav")).unwrap(), MelConfig::MOFUSION).unwrap();
        loudest_band(&mel)
    };
    assert_eq!(band_440, 11);
    for (name, rate, channels, lossless) in [
        ("tone-16k-pcm16.wav", 16000, 1, true),
        ("tone-11k-pcm8.wav", 11025, 1, true),
        ("tone-48k-pcm24-stereo.wav", 48000, 2, true),
        ("tone-22k-pcm32.wav", 22050, 1, true),
        ("tone-44k-float.wav", 44100, 1, true),
        ("tone-44k.flac", 44100, 1, true),
        ("tone-44k.ogg", 44100, 2, false),
        ("tone-44k.mp3", 44100, 1, false),
    ] {
        let a = decode_file(&file(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!((a.sample_rate, a.channels), (rate, channels), "{name}");
        let expected = rate as usize / 2;
        let len = a.samples.len();
        assert!(
            len.abs_diff(expected) <= if lossless { 0 } else { 2400 },
            "{name}: {len} samples, expected {expected}"
        );
        if lossless {
            // stereo files hold (y, y/2): the mono mix is 0.75·y
            let amp = if channels == 2 { 0.375 } else { 0.5 };
            let step = if name.contains("pcm8") { 1.0 / 64.0 } else { 1e-4 };
            for (i, &s) in a.samples.iter().enumerate().step_by(97) {
                let want = amp * (2.0 * std::f64::consts::PI * 440.0 * i as f64 / rate as f64).sin();
                assert!((s as f64 - want).abs() <= step, "{name} sample {i}: {s} vs {want}");
            }
        }
        let (mel, frames) = log_mel(&a, MelConfig::MOFUSION).unwrap();
        assert_eq!(frames, MelConfig::MOFUSION.frames(mofusion_core::audio::resampled_len(len, rate, 16000)));
        assert_eq!(loudest_band(&mel), band_440, "{name}");
    }
}

#[test]
fn broken_and_unsupported_audio_is_refused() {
    assert_eq!(decode_file(&file("empty.wav")), Err(AudioError::Empty));
    assert_eq!(decode_file(&file("nan-float.wav")), Err(AudioError::NonFinite { index: 100 }));
    let e = decode_file(&file("tone.aiff")).unwrap_err();
    assert!(matches!(e, AudioError::Unsupported(_)), "{e}");
    let e = decode_file(&file("truncated.wav")).unwrap_err();
    assert_eq!(
        e.to_string(),
        "corrupted audio: the file declares 8000 samples per channel, only 78 are there (truncated or damaged?)"
    );
    for name in ["corrupt.flac", "truncated-header.wav"] {
        let e = decode_file(&file(name)).unwrap_err();
        println!("{name}: {e}");
        assert!(matches!(e, AudioError::Corrupt(_) | AudioError::Unsupported(_)), "{name}: {e}");
    }
    assert!(decode_file(&file("missing.wav")).unwrap_err().to_string().starts_with("cannot read"));
}

#[test]
fn silence_gives_the_floor_not_nan() {
    let a = decode_file(&file("silence-16k.wav")).unwrap();
    let (mel, frames) = log_mel(&a, MelConfig::MOFUSION).unwrap();
    assert_eq!(frames, 16);
    assert!(mel.iter().all(|&v| v == (1e-10f64).ln() as f32));
}

/// Sample counts and timing as librosa reads them (`export/python/make_audio_files.py` prints
/// librosa's): LAME's encoder delay and padding trimmed (its tag), Vorbis cut at the last
/// granule position, MS-ADPCM decoded. The first click is at sample 4410 of the source.
#[test]
fn encoded_files_decode_to_librosa_s_samples_and_timing() {
    for (name, samples, click) in [
        ("click.wav", 22050, 4410),
        ("click-lame.mp3", 22050, 4410),
        ("click.ogg", 22050, 4410),
        ("click-adpcm.wav", 22396, 4415),
    ] {
        let a = decode_file(&file(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!((a.sample_rate, a.channels), (44100, 1), "{name}");
        assert_eq!(a.samples.len(), samples, "{name}: sample count");
        let peak = a.samples[..8000]
            .iter()
            .enumerate()
            .max_by(|x, y| x.1.abs().total_cmp(&y.1.abs()))
            .map(|(i, _)| i)
            .unwrap();
        assert!(peak.abs_diff(click) <= 2, "{name}: first click at {peak}, librosa {click}");
    }
}

/// A 16-bit mono PCM WAV declaring `rate` Hz with `samples` samples.
fn wav(rate: u32, samples: usize) -> Vec<u8> {
    let data = 2 * samples as u32;
    let mut w = b"RIFF".to_vec();
    w.extend_from_slice(&(36 + data).to_le_bytes());
    w.extend_from_slice(b"WAVEfmt ");
    w.extend_from_slice(&16u32.to_le_bytes()); // fmt chunk size
    w.extend_from_slice(&1u16.to_le_bytes()); // PCM
    w.extend_from_slice(&1u16.to_le_bytes()); // mono
    w.extend_from_slice(&rate.to_le_bytes());
    w.extend_from_slice(&rate.saturating_mul(2).to_le_bytes());
    w.extend_from_slice(&2u16.to_le_bytes());
    w.extend_from_slice(&16u16.to_le_bytes());
    w.extend_from_slice(b"data");
    w.extend_from_slice(&data.to_le_bytes());
    w.resize(w.len() + 2 * samples, 0);
    w
}

/// Hostile rates and lengths are refused before any decoding or resampling (a 0 Hz WAV
/// panicked inside symphonia; 1 Hz made the resampler ask for 32 GB; a 20-minute file was
/// decoded, resampled and turned into mel before the 10-minute cap).
#[test]
fn rates_and_lengths_are_bounded_before_decoding() {
    use mofusion_runtime::io::audio::decode;
    let started = std::time::Instant::now();
    for (rate, want) in [
        (0, "sample rate 0 Hz"),
        (1, "sample rate 1 Hz"),
        (3_999, "sample rate 3999 Hz"),
        (400_000, "sample rate 400000 Hz"),
    ] {
        let e = decode(wav(rate, 500_000), Some("wav")).unwrap_err();
        assert!(matches!(e, AudioError::Unsupported(_)), "{rate} Hz: {e}");
        assert!(e.to_string().contains(want), "{rate} Hz: {e}");
    }
    let e = decode(wav(4_000, 20 * 60 * 4_000), Some("wav")).unwrap_err();
    assert!(matches!(e, AudioError::TooLong { .. }), "{e}");
    assert_eq!(e.to_string(), "the audio lasts 1200 s or more; at most 600 s are decoded");
    assert!(started.elapsed().as_secs_f64() < 5.0, "refusing took {:?}", started.elapsed());
    // the bounds themselves decode
    assert_eq!(decode(wav(4_000, 4_000), Some("wav")).unwrap().samples.len(), 4_000);
}

/// Found by `fuzz/` (the `audio` target): an MS-ADPCM WAV whose nibble expansion overflows an
/// integer inside symphonia (a panic where overflow checks are on, as in tests and the fuzz
/// build; a wrap in release). Either way: an error, not a crash.
#[test]
fn the_fuzzer_s_adpcm_overflow_is_an_error() {
    // the second: found by the 280 s run of 2026-12-13, a multiplication overflowing in the
    // same decoder
    for name in ["fuzz-adpcm-overflow.wav", "fuzz-adpcm-multiply.wav"] {
        let e = decode_file(&file(name)).unwrap_err();
        let m = e.to_string();
        assert!(m.contains("adpcm") || m.contains("the decoder failed on this file"), "{name}: {m}");
    }
}
