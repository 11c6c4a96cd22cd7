//! The audio front end against librosa (`export/python/dump_audio.py`): log-mel from 16 kHz
//! input within max-abs 1e-4; from 44.1 kHz and 11.025 kHz input, through our resampler
//! against librosa's own (soxr_hq), mean-abs within 1e-2 and max-abs bounded on the bins within
//! 60 dB of the peak.

use mofusion_core::audio::{resample, resampled_len, LogMel, MelConfig};
use mofusion_tests::Vectors;
use std::path::Path;

fn logmel(samples: &[f32], chunk: usize) -> Vec<f32> {
    let mut m = LogMel::new(MelConfig::MOFUSION).unwrap();
    let mut out = Vec::new();
    let mut keep = |f: &[f32]| out.extend_from_slice(f);
    for c in samples.chunks(chunk.max(1)) {
        m.push(c, &mut keep).unwrap();
    }
    m.finish(&mut keep);
    out
}

fn case(name: &str) -> Vectors {
    Vectors::read(&Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("data/audio/{name}.safetensors"))).unwrap()
}

fn diffs(a: &[f32], b: &[f32]) -> (f64, f64) {
    assert_eq!(a.len(), b.len());
    let max = a.iter().zip(b).map(|(x, y)| (x - y).abs() as f64).fold(0.0, f64::max);
    let mean = a.iter().zip(b).map(|(x, y)| (x - y).abs() as f64).sum::<f64>() / a.len() as f64;
    (max, mean)
}

#[test]
fn logmel_at_16khz_matches_librosa_within_1e4() {
    for name in ["tone440", "tones", "clicks", "noise", "silence", "chirp"] {
        let v = case(&format!("{name}-16000"));
        let whole = logmel(v.get("samples"), usize::MAX);
        let (max, mean) = diffs(&whole, v.get("logmel"));
        println!("{name:8} 16000 Hz: {} frames, max-abs {max:.2e}, mean-abs {mean:.2e}", whole.len() / 80);
        assert!(max <= 1e-4, "{name}: max-abs {max}");
        // streaming in odd chunks gives the same frames, bit for bit
        assert_eq!(logmel(v.get("samples"), 777), whole, "{name}: chunked");
    }
}

/// Max-abs of the resampled log-mel on the bins within 60 dB of the peak, per source rate:
/// measured 1.7e-2 (44.1 kHz noise) and 8.9e-2 (11.025 kHz noise, the band edge of the
/// upsampled signal), bounds about twice that.
fn loud_max_abs_bound(rate: u32) -> f64 {
    if rate > 16000 {
        3e-2
    } else {
        0.15
    }
}

#[test]
fn resampled_logmel_is_close_to_librosa() {
    for rate in [44100u32, 11025] {
        for name in ["tones", "noise", "chirp"] {
            let v = case(&format!("{name}-{rate}"));
            let x = v.get("samples");
            let mut y = vec![0.0f32; resampled_len(x.len(), rate, 16000)];
            resample(x, rate, 16000, &mut y).unwrap();
            let lm = logmel(&y, usize::MAX);
            let want = v.get("logmel");
            let (max, mean) = diffs(&lm, want);
            // the bins that carry energy: within 60 dB (ln 10⁶) of the clip's loudest bin
            let peak = want.iter().cloned().fold(f32::MIN, f32::max);
            let floor = peak - 1e6f32.ln();
            let loud = lm.iter().zip(want).filter(|(_, &w)| w >= floor).map(|(a, b)| (a - b).abs() as f64);
            let loud_max = loud.fold(0.0, f64::max);
            println!(
                "{name:8} {rate:5} Hz → 16 kHz: max-abs {max:.3e} (within 60 dB of the peak {loud_max:.3e}), mean-abs {mean:.3e}"
            );
            assert!(mean <= 1e-2, "{name} from {rate} Hz: mean-abs {mean}");
            assert!(
                loud_max <= loud_max_abs_bound(rate),
                "{name} from {rate} Hz: max-abs {loud_max} where there is energy"
            );
        }
    }
}

fn logmel_f32(samples: &[f32]) -> Vec<f32> {
    let mut m = LogMel::new_f32(MelConfig::MOFUSION).unwrap();
    let mut out = Vec::new();
    let mut keep = |f: &[f32]| out.extend_from_slice(f);
    m.push(samples, &mut keep).unwrap();
    m.finish(&mut keep);
    out
}

/// Max-abs and mean-abs of `got` against `want`, and max-abs over the bins within 60 dB of
/// the clip's loudest.
fn loud_diffs(got: &[f32], want: &[f32]) -> (f64, f64, f64) {
    let (max, mean) = diffs(got, want);
    let peak = want.iter().cloned().fold(f32::MIN, f32::max);
    let floor = peak - 1e6f32.ln();
    let loud = got.iter().zip(want).filter(|(_, &w)| w >= floor).map(|(a, b)| (a - b).abs() as f64);
    (max, mean, loud.fold(0.0, f64::max))
}

/// The f32 front end (feature `f32-fft`: microfft, f32 window, bands and log) on the same
/// 16 kHz cases as the f64 path: its error against librosa, stated in docs/FIRMWARE.md next to the
/// f64 path's. The weak bands of pure tones (far below the peak) are where f32 rounding
/// shows; within 60 dB of the peak it stays close.
#[test]
fn the_f32_front_end_against_librosa() {
    let (mut worst_loud, mut worst_mean, mut worst) = (0.0f64, 0.0f64, 0.0f64);
    for name in ["tone440", "tones", "clicks", "noise", "silence", "chirp"] {
        let v = case(&format!("{name}-16000"));
        let got = logmel_f32(v.get("samples"));
        let (max, mean, loud) = loud_diffs(&got, v.get("logmel"));
        println!("f32 {name:8} 16000 Hz: max-abs {max:.2e}, within 60 dB of the peak {loud:.2e}, mean-abs {mean:.2e}");
        worst_loud = worst_loud.max(loud);
        worst_mean = worst_mean.max(mean);
        worst = worst.max(max);
    }
    println!("f32 front end: worst max-abs {worst:.2e}, within 60 dB {worst_loud:.2e}, mean-abs {worst_mean:.2e}");
    assert!(worst <= F32_MAX_BOUND, "max-abs: {worst}");
    assert!(worst_loud <= F32_LOUD_BOUND, "within 60 dB of the peak: {worst_loud}");
    assert!(worst_mean <= F32_MEAN_BOUND, "mean-abs: {worst_mean}");
}

/// Bounds of the f32 front end, about twice what was measured: max-abs 4.8e-2 (the weak
/// bands of two pure tones), 2.9e-5 within 60 dB of the peak (the chirp), mean-abs 7.7e-4
/// (the f64 path: 1.9e-6 everywhere).
const F32_MAX_BOUND: f64 = 0.1;
const F32_LOUD_BOUND: f64 = 6e-5;
const F32_MEAN_BOUND: f64 = 1.5e-3;

/// The f32 front end's effect on a dance of the trained music model: the same 6 s click
/// track, seed and sampler through the f64 and the f32 log-mel, MPJPE between the motions.
#[test]
fn the_f32_front_end_moves_a_dance_by_little() {
    use mofusion_core::{Method, Spacing};
    use mofusion_runtime::{Condition, Generator, GeneratorOptions, Model, Request, Threaded};
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/bandai-audio-int8.safetensors");
    let model = Model::load(&path).unwrap();
    // 120 BPM clicks over a low tone, 16 kHz
    let music: Vec<f32> = (0..16_000 * 6)
        .map(|i| {
            let t = i as f32 / 16_000.0;
            let click = if t % 0.5 < 0.01 { 0.7 * (2.0 * std::f32::consts::PI * 2000.0 * t).sin() } else { 0.0 };
            0.2 * (2.0 * std::f32::consts::PI * 110.0 * t).sin() + click
        })
        .collect();
    let (m64, m32) = (logmel(&music, usize::MAX), logmel_f32(&music));
    let mut g = Generator::new(&model, Threaded::global(), GeneratorOptions::default()).unwrap();
    let dance = |mel: &[f32], g: &mut Generator| {
        let mut req = Request::new(150);
        req.seed = 4;
        req.method = Method::Ddim { steps: 20, eta: 0.0, spacing: Spacing::Trailing };
        req.condition = Condition::Audio { mel, tokens: mel.len() / 80 };
        g.generate(&req).unwrap()
    };
    let (a, b) = (dance(&m64, &mut g), dance(&m32, &mut g));
    let joints = a.frames * a.joints;
    let mpjpe = (0..joints)
        .map(|i| {
            let d: f32 = (0..3).map(|k| (a.positions[3 * i + k] - b.positions[3 * i + k]).powi(2)).sum();
            d.sqrt() as f64
        })
        .sum::<f64>()
        / joints as f64;
    let (max, _) = diffs(&m64, &m32);
    println!("f32 vs f64 front end: log-mel max-abs {max:.2e}; the dance's MPJPE {:.3} mm", mpjpe * 1e3);
    // measured 0.015 mm (log-mel max-abs 2.8e-2 between the two front ends)
    assert!(mpjpe <= MPJPE_BOUND_M, "MPJPE {mpjpe} m");
}

/// The f32 front end's dance against the f64 one's, metres: measured 0.015 mm, bound 0.1 mm.
const MPJPE_BOUND_M: f64 = 1e-4;
