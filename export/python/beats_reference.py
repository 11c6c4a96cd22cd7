"""Reference implementation of `mofusion eval --music` (runtime/src/eval/beats.rs), numpy +
scipy, from the published definitions:

- music beats: onset strength (the mean over mel bands of the positive frame-to-frame rise of
  the log-mel power in dB, floored 80 dB below its peak), the tempo that maximises the onset
  autocorrelation weighted by a log-normal prior around 120 BPM (σ one octave, 30–300 BPM),
  then Ellis's (2007) dynamic programme (librosa's `beat_track`): the local score is the onset
  envelope smoothed by a Gaussian of σ = period/32, each beat's predecessor the best of
  cum[τ] − 100·ln²((t − τ)/period) over τ ∈ [t − 2·period, t − period/2], the last beat the
  last local maximum of cum above half their median, beats whose local score is below half the
  RMS at the beats trimmed from the ends;
- motion beats: the local minima of the mean joint speed, Gaussian-smoothed with σ = 5 frames
  (scipy's `gaussian_filter1d`, reflect mode, truncate 4), as Bailando's `calc_db`;
- Beat Alignment Score, σ = 3 frames at the motion's frame rate: AIST++/FACT's (the mean over
  motion beats of exp(−d²/2σ²), d the distance to the nearest music beat) and Bailando's (the
  mean over music beats, d to the nearest motion beat).

    python export/python/beats_reference.py --vectors tests/data/eval
    python export/python/beats_reference.py --wav ../shared/data/audio/madmom-sample.wav --beats ../shared/data/audio/madmom-sample.beats
"""
import argparse
import json
import os

import numpy as np
from scipy.ndimage import gaussian_filter1d

RATE = 31.25  # mel frames per second: 16 kHz, hop 512


def onset_envelope(mel_ln):
    """mel_ln [frames, bands] natural-log power -> [frames]."""
    db = 10.0 / np.log(10.0) * np.asarray(mel_ln, np.float64)
    db = np.maximum(db, db.max() - 80.0)
    o = np.zeros(db.shape[0])
    o[1:] = np.maximum(0.0, db[1:] - db[:-1]).mean(1)
    return o


def tempo(o, rate=RATE):
    c = o - o.mean()
    best, bpm_best = -np.inf, 120.0
    T = len(o)
    for lag in range(1, T):
        bpm = 60.0 * rate / lag
        if bpm > 300:
            continue
        if bpm < 30:
            break
        ac = (c[:-lag] * c[lag:]).sum() / (T - lag)
        score = ac * np.exp(-0.5 * np.log2(bpm / 120.0) ** 2)
        if score > best:
            best, bpm_best = score, bpm
    return bpm_best


def track(o, bpm, rate=RATE, tightness=100.0):
    period = 60.0 * rate / bpm
    sd = o.std()
    on = o / sd if sd > 0 else o
    r = int(round(period))
    k = np.arange(-r, r + 1)
    win = np.exp(-0.5 * (k * 32.0 / period) ** 2)
    T = len(o)
    local = np.array([sum(on[t + kk] * w for kk, w in zip(k, win) if 0 <= t + kk < T) for t in range(T)])
    cum, back = np.zeros(T), -np.ones(T, int)
    lo_off, hi_off = int(round(2 * period)), int(round(period / 2))
    for t in range(T):
        lo, hi = max(t - lo_off, 0), t - hi_off
        best, arg = -np.inf, -1
        for tau in range(lo, hi + 1):
            s = cum[tau] - tightness * np.log((t - tau) / period) ** 2
            if s > best:
                best, arg = s, tau
        cum[t] = local[t] + (best if arg >= 0 else 0.0)
        back[t] = arg
    peaks = [t for t in range(1, T - 1) if cum[t] > cum[t - 1] and cum[t] >= cum[t + 1]]
    if not peaks:
        return np.zeros(0)
    thr = 0.5 * np.median(cum[peaks])
    t = [p for p in peaks if cum[p] >= thr][-1]
    beats = []
    while t >= 0:
        beats.append(t)
        t = back[t]
    beats = beats[::-1]
    thr = 0.5 * np.sqrt(np.mean(local[beats] ** 2))
    while beats and local[beats[0]] < thr:
        beats.pop(0)
    while beats and local[beats[-1]] < thr:
        beats.pop()
    return np.array(beats, float) / rate


def motion_beats(p, sigma=5.0):
    p = np.asarray(p, np.float64)
    speed = np.linalg.norm(p[1:] - p[:-1], axis=-1).mean(1)
    s = gaussian_filter1d(speed, sigma, mode="reflect", truncate=4.0)
    return np.array([i for i in range(1, len(s) - 1) if s[i] < s[i - 1] and s[i] < s[i + 1]], float)


def bas_fact(motion, music, sigma=3.0):
    if len(motion) == 0 or len(music) == 0:
        return 0.0
    return float(np.mean([np.exp(-np.min((music - m) ** 2) / (2 * sigma ** 2)) for m in motion]))


def bas_bailando(motion, music, sigma=3.0):
    if len(motion) == 0 or len(music) == 0:
        return 0.0
    return float(np.mean([np.exp(-np.min((motion - b) ** 2) / (2 * sigma ** 2)) for b in music]))


def f_measure(est, ref, window=0.07):
    if len(est) == 0 or len(ref) == 0:
        return 0.0
    used, tp = set(), 0
    for e in est:
        d = np.abs(ref - e)
        for i in np.argsort(d):
            if d[i] > window:
                break
            if i not in used:
                used.add(i)
                tp += 1
                break
    p, r = tp / len(est), tp / len(ref)
    return 0.0 if tp == 0 else 2 * p * r / (p + r)


def logmel_file(path):
    import librosa

    y, _ = librosa.load(path, sr=16000)
    m = librosa.feature.melspectrogram(y=y.astype(np.float64), sr=16000, n_fft=2048, hop_length=512, n_mels=80,
                                       fmin=0.0, fmax=8000.0)
    return np.log(np.maximum(m, 1e-10)).T


def write_vectors(out):
    from safetensors.numpy import save_file

    import sys
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from beat_music import logmel, render
    from metrics_reference import synthetic_motion

    rng = np.random.default_rng(3)
    # music: a kick-hat track at 100 BPM for 8 s, as the front end sees it
    beats_frames = np.arange(0, 8 * 30, 18.0)
    mel = np.ascontiguousarray(logmel(render(beats_frames, 240, "kick-hat", rng)).T, dtype=np.float32)
    o = onset_envelope(mel)
    bpm = tempo(o)
    music = track(o, bpm)
    motion = synthetic_motion(rng, 120)
    mb = motion_beats(motion)
    music_frames = music * 30.0
    case = {"bpm": bpm, "music_beats": music.tolist(), "motion_beats": mb.tolist(),
            "bas_fact": bas_fact(mb, music_frames), "bas_bailando": bas_bailando(mb, music_frames)}
    save_file({"mel": mel, "onset": o.astype(np.float32), "motion": motion},
              os.path.join(out, "beats.safetensors"), metadata={"case": json.dumps(case)})
    print(case)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--vectors")
    ap.add_argument("--wav")
    ap.add_argument("--beats")
    a = ap.parse_args()
    if a.vectors:
        write_vectors(a.vectors)
    if a.wav:
        o = onset_envelope(logmel_file(a.wav))
        bpm = tempo(o)
        est = track(o, bpm)
        print(f"tempo {bpm:.1f} BPM, beats {np.round(est, 3).tolist()}")
        if a.beats:
            ref = np.loadtxt(a.beats, comments="#")
            ref = ref[:, 0] if ref.ndim > 1 else ref
            print(f"F-measure (±70 ms) {f_measure(est, ref):.3f} against {len(ref)} annotated beats")


if __name__ == "__main__":
    main()
