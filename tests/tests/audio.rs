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
