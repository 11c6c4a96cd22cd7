//! Beats of music and of motion, and the Beat Alignment Score in its two published variants;
//! `export/python/beats_reference.py` states the same definitions in numpy/scipy and
//! `tests/tests/eval.rs` holds the two together.
//!
//! - Music beats from log-mel frames (the runtime's front end, [`RATE`] frames/s): onset
//!   strength (the mean over bands of the positive rise of the power in dB, floored 80 dB below
//!   its peak), the tempo maximising the onset autocorrelation under a log-normal prior around
//!   120 BPM (σ one octave, 30–300 BPM), then Ellis's dynamic programme (librosa's
//!   `beat_track`, tightness 100).
//! - Motion beats: local minima of the mean joint speed smoothed by a Gaussian of σ = 5 frames
//!   (Bailando's `calc_db`).
//! - BAS, σ = 3 frames: AIST++/FACT's (mean over motion beats of exp(−d²/2σ²), d to the
//!   nearest music beat) and Bailando's (mean over music beats, d to the nearest motion beat).

/// Mel frames per second of the front end (16 kHz, hop 512).
pub const RATE: f64 = 31.25;
/// σ of the motion-speed smoothing, frames.
pub const MOTION_SIGMA: f64 = 5.0;
/// σ of the Beat Alignment Score, motion frames.
pub const BAS_SIGMA: f64 = 3.0;

/// Onset strength `[frames]` of log-mel frames `mel` `[frames, bands]` (natural log of power).
pub fn onset_envelope(mel: &[f32], bands: usize) -> Vec<f64> {
    let k = 10.0 / std::f64::consts::LN_10;
    let peak = mel.iter().fold(f64::NEG_INFINITY, |m, &v| m.max(k * v as f64));
    let db = |v: f32| (k * v as f64).max(peak - 80.0);
    let frames = mel.len() / bands.max(1);
    let mut o = vec![0.0; frames];
    for t in 1..frames {
        let (a, b) = (&mel[(t - 1) * bands..t * bands], &mel[t * bands..(t + 1) * bands]);
        o[t] = a.iter().zip(b).map(|(&x, &y)| (db(y) - db(x)).max(0.0)).sum::<f64>() / bands as f64;
    }
    o
}

/// The tempo (BPM) of onset envelope `o` at `rate` frames/s.
pub fn tempo(o: &[f64], rate: f64) -> f64 {
    let n = o.len();
    let mean = o.iter().sum::<f64>() / n.max(1) as f64;
    let c: Vec<f64> = o.iter().map(|v| v - mean).collect();
    let (mut best, mut bpm_best) = (f64::NEG_INFINITY, 120.0);
    for lag in 1..n {
        let bpm = 60.0 * rate / lag as f64;
        if bpm > 300.0 {
            continue;
        }
        if bpm < 30.0 {
            break;
        }
        let ac = (0..n - lag).map(|t| c[t] * c[t + lag]).sum::<f64>() / (n - lag) as f64;
        let score = ac * (-0.5 * (bpm / 120.0).log2().powi(2)).exp();
        if score > best {
            (best, bpm_best) = (score, bpm);
        }
    }
    bpm_best
}

/// Beat times (s) of onset envelope `o` at tempo `bpm` by dynamic programming.
pub fn track(o: &[f64], bpm: f64, rate: f64) -> Vec<f64> {
    const TIGHTNESS: f64 = 100.0;
    let n = o.len();
    let period = 60.0 * rate / bpm;
    let mean = o.iter().sum::<f64>() / n.max(1) as f64;
    let sd = (o.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n.max(1) as f64).sqrt();
    let on: Vec<f64> = o.iter().map(|v| if sd > 0.0 { v / sd } else { *v }).collect();
    let r = period.round() as isize;
    let local: Vec<f64> = (0..n as isize)
        .map(|t| {
            (-r..=r)
                .filter(|k| (0..n as isize).contains(&(t + k)))
                .map(|k| on[(t + k) as usize] * (-0.5 * (k as f64 * 32.0 / period).powi(2)).exp())
                .sum()
        })
        .collect();
    let (lo_off, hi_off) = ((2.0 * period).round() as isize, (period / 2.0).round() as isize);
    let mut cum = vec![0.0; n];
    let mut back = vec![-1isize; n];
    for t in 0..n as isize {
        let (lo, hi) = ((t - lo_off).max(0), t - hi_off);
        let (mut best, mut arg) = (f64::NEG_INFINITY, -1);
        for tau in lo..=hi {
            let s = cum[tau as usize] - TIGHTNESS * ((t - tau) as f64 / period).ln().powi(2);
            if s > best {
                (best, arg) = (s, tau);
            }
        }
        cum[t as usize] = local[t as usize] + if arg >= 0 { best } else { 0.0 };
        back[t as usize] = arg;
    }
    let peaks: Vec<usize> = (1..n.saturating_sub(1)).filter(|&t| cum[t] > cum[t - 1] && cum[t] >= cum[t + 1]).collect();
    if peaks.is_empty() {
        return vec![];
    }
    let mut values: Vec<f64> = peaks.iter().map(|&t| cum[t]).collect();
    values.sort_by(|a, b| a.total_cmp(b));
    let m = values.len();
    let median = if m % 2 == 1 { values[m / 2] } else { 0.5 * (values[m / 2 - 1] + values[m / 2]) };
    let mut t = *peaks.iter().rev().find(|&&p| cum[p] >= 0.5 * median).unwrap_or(&peaks[0]) as isize;
    let mut beats = vec![];
    while t >= 0 {
        beats.push(t as usize);
        t = back[t as usize];
    }
    beats.reverse();
    let thr = 0.5 * (beats.iter().map(|&b| local[b].powi(2)).sum::<f64>() / beats.len() as f64).sqrt();
    let start = beats.iter().position(|&b| local[b] >= thr).unwrap_or(beats.len());
    let end = beats.iter().rposition(|&b| local[b] >= thr).map_or(start, |e| e + 1);
    beats[start..end.max(start)].iter().map(|&b| b as f64 / rate).collect()
}

/// Music beat times (s) of log-mel frames `mel` `[frames, bands]`, and the tempo (BPM).
pub fn music_beats(mel: &[f32], bands: usize) -> (Vec<f64>, f64) {
    let o = onset_envelope(mel, bands);
    let bpm = tempo(&o, RATE);
    (track(&o, bpm, RATE), bpm)
}

/// scipy's `gaussian_filter1d(x, sigma, mode="reflect", truncate=4.0)`.
fn gaussian(x: &[f64], sigma: f64) -> Vec<f64> {
    let r = (4.0 * sigma + 0.5) as isize;
    let w: Vec<f64> = (-r..=r).map(|k| (-0.5 * (k as f64 / sigma).powi(2)).exp()).collect();
    let total: f64 = w.iter().sum();
    let n = x.len() as isize;
    let reflect = |mut i: isize| {
        // (d c b a | a b c d | d c b a), repeated
        let period = 2 * n;
        i = i.rem_euclid(period);
        if i >= n {
            period - 1 - i
        } else {
            i
        }
    };
    (0..n).map(|t| (-r..=r).map(|k| w[(k + r) as usize] * x[reflect(t + k) as usize]).sum::<f64>() / total).collect()
}

/// Motion beats (frames) of positions `[frames, joints, 3]`.
pub fn motion_beats(p: &[f32], joints: usize) -> Vec<f64> {
    let frames = p.len() / (3 * joints);
    if frames < 4 {
        return vec![];
    }
    let speed: Vec<f64> = (1..frames)
        .map(|f| {
            (0..joints)
                .map(|j| {
                    let (a, b) = ((f * joints + j) * 3, ((f - 1) * joints + j) * 3);
                    (0..3).map(|x| (p[a + x] as f64 - p[b + x] as f64).powi(2)).sum::<f64>().sqrt()
                })
                .sum::<f64>()
                / joints as f64
        })
        .collect();
    let s = gaussian(&speed, MOTION_SIGMA);
    (1..s.len() - 1).filter(|&i| s[i] < s[i - 1] && s[i] < s[i + 1]).map(|i| i as f64).collect()
}

fn align(from: &[f64], to: &[f64]) -> f64 {
    if from.is_empty() || to.is_empty() {
        return 0.0;
    }
    let score = |x: f64| {
        let d2 = to.iter().map(|y| (x - y).powi(2)).fold(f64::INFINITY, f64::min);
        (-d2 / (2.0 * BAS_SIGMA * BAS_SIGMA)).exp()
    };
    from.iter().map(|&x| score(x)).sum::<f64>() / from.len() as f64
}

/// AIST++/FACT's BAS: per motion beat (frames), the nearest music beat (frames).
pub fn bas_fact(motion: &[f64], music: &[f64]) -> f64 {
    align(motion, music)
}

/// Bailando's BAS: per music beat (frames), the nearest motion beat.
pub fn bas_bailando(motion: &[f64], music: &[f64]) -> f64 {
    align(music, motion)
}

/// The F-measure of `estimated` beat times against `reference` ones, each reference matched
/// at most once within ±`window` s.
pub fn f_measure(estimated: &[f64], reference: &[f64], window: f64) -> f64 {
    if estimated.is_empty() || reference.is_empty() {
        return 0.0;
    }
    let mut used = vec![false; reference.len()];
    let mut tp = 0;
    for e in estimated {
        let mut order: Vec<usize> = (0..reference.len()).collect();
        order.sort_by(|&a, &b| (reference[a] - e).abs().total_cmp(&(reference[b] - e).abs()));
        if let Some(&i) = order.iter().take_while(|&&i| (reference[i] - e).abs() <= window).find(|&&i| !used[i]) {
            used[i] = true;
            tp += 1;
        }
    }
    if tp == 0 {
        return 0.0;
    }
    let (p, r) = (tp as f64 / estimated.len() as f64, tp as f64 / reference.len() as f64);
    2.0 * p * r / (p + r)
}
