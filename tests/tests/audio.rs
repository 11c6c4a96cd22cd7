//! The audio front end against librosa (`export/python/dump_audio.py`): log-mel from 16 kHz
//! input within max-abs 1e-4; from 44.1 kHz and 11.025 kHz input, through our resampler
//! against librosa's own (soxr_hq), mean-abs within 1e-2 (max-abs reported).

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

#[test]
fn resampled_logmel_is_close_to_librosa() {
    for rate in [44100u32, 11025] {
        for name in ["tones", "noise", "chirp"] {
            let v = case(&format!("{name}-{rate}"));
            let x = v.get("samples");
            let mut y = vec![0.0f32; resampled_len(x.len(), rate, 16000)];
            resample(x, rate, 16000, &mut y).unwrap();
            let lm = logmel(&y, usize::MAX);
            let (max, mean) = diffs(&lm, v.get("logmel"));
            println!("{name:8} {rate:5} Hz → 16 kHz: max-abs {max:.3e}, mean-abs {mean:.3e}");
            assert!(mean <= 1e-2, "{name} from {rate} Hz: mean-abs {mean}");
        }
    }
}
