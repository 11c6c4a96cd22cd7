//! The opt-in real-data suite: with `MOFUSION_SHARED_DATA` set (`.ci/run` sets it to
//! `../shared/data`), real music from `shared/data/audio/` is decoded and turned into log-mel
//! frames; a missing file is a failure. Unset, these tests check nothing and say so.

use mofusion_core::audio::MelConfig;
use mofusion_runtime::io::audio::{decode_file, log_mel};
use std::path::PathBuf;

fn shared(name: &str) -> Option<PathBuf> {
    let dir = std::env::var("MOFUSION_SHARED_DATA").ok()?;
    let path = PathBuf::from(dir).join(name);
    assert!(path.exists(), "MOFUSION_SHARED_DATA is set but {} is missing", path.display());
    Some(path)
}

/// Positive changes of log-mel energy from frame to frame (spectral flux), per frame.
fn flux(mel: &[f32]) -> Vec<f32> {
    let frames: Vec<&[f32]> = mel.chunks_exact(80).collect();
    let mut out = vec![0.0];
    for w in frames.windows(2) {
        out.push(w[1].iter().zip(w[0]).map(|(b, a)| (b - a).max(0.0)).sum());
    }
    out
}

#[test]
fn real_music_decodes_and_its_onsets_fall_on_the_annotated_beats() {
    let Some(path) = shared("audio/madmom-sample.wav") else {
        println!("MOFUSION_SHARED_DATA not set: real-data suite skipped");
        return;
    };
    let audio = decode_file(&path).unwrap();
    assert_eq!((audio.sample_rate, audio.channels), (44100, 1));
    let (mel, frames) = log_mel(&audio, MelConfig::MOFUSION).unwrap();
    assert!(mel.iter().all(|v| v.is_finite()));
    let seconds = audio.samples.len() as f64 / 44100.0;
    assert_eq!(frames, 1 + (seconds * 16000.0).ceil() as usize / 512);
    // the annotated beats (madmom-sample.beats) carry ten times the flux of the median frame
    let beats = std::fs::read_to_string(shared("audio/madmom-sample.beats").unwrap()).unwrap();
    let f = flux(&mel);
    let mut sorted = f.clone();
    sorted.sort_by(f32::total_cmp);
    let median = sorted[sorted.len() / 2];
    for line in beats.lines().filter(|l| !l.trim().is_empty() && !l.starts_with('#')) {
        let t: f64 = line.split_whitespace().next().unwrap().parse().unwrap();
        let frame = (t * 31.25).round() as usize;
        let near = f[frame.saturating_sub(2)..(frame + 3).min(f.len())].iter().cloned().fold(0.0f32, f32::max);
        println!("beat at {t:.3} s: flux {near:.1} (median {median:.1})");
        // measured 14–27× the median (a plain energy tracker would not reach this)
        assert!(near > 10.0 * median, "beat at {t} s: flux {near} vs median {median}");
    }
}

#[test]
fn eight_bit_11khz_music_decodes_to_the_right_length() {
    let Some(path) = shared("audio/pygame-house_lo.wav") else {
        println!("MOFUSION_SHARED_DATA not set: real-data suite skipped");
        return;
    };
    let audio = decode_file(&path).unwrap();
    assert_eq!(audio.sample_rate, 11025);
    let seconds = audio.samples.len() as f64 / 11025.0;
    assert!((seconds - 7.1).abs() < 0.1, "{seconds} s");
    assert!(audio.samples.iter().all(|s| s.abs() <= 1.0));
    let (mel, frames) = log_mel(&audio, MelConfig::MOFUSION).unwrap();
    assert!(mel.iter().all(|v| v.is_finite()) && frames > 200);
}

/// The project's beat tracker on the annotated madmom sample, through the runtime's own
/// front end: F-measure at ±70 ms. librosa's `beat_track` scores the same 0.444 on it (both
/// lock to ~117 BPM, the annotation says 87.5; `export/python/beats_reference.py --wav`).
#[test]
fn the_beat_tracker_finds_the_annotated_beats_of_real_music() {
    use mofusion_runtime::eval::beats;
    let Some(path) = shared("audio/madmom-sample.wav") else {
        println!("MOFUSION_SHARED_DATA not set: real-data suite skipped");
        return;
    };
    let (mel, _) = log_mel(&decode_file(&path).unwrap(), MelConfig::MOFUSION).unwrap();
    let (found, bpm) = beats::music_beats(&mel, 80);
    let text = std::fs::read_to_string(shared("audio/madmom-sample.beats").unwrap()).unwrap();
    let reference: Vec<f64> = text
        .lines()
        .filter(|l| !l.starts_with('#'))
        .filter_map(|l| l.split_whitespace().next()?.parse().ok())
        .collect();
    let f = beats::f_measure(&found, &reference, 0.07);
    println!("tempo {bpm:.1} BPM, beats {found:?}; F-measure {f:.3} against {reference:?}");
    assert_eq!(reference.len(), 4);
    assert!((f - 0.444).abs() < 0.001, "F-measure {f}");
}
