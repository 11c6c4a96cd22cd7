"""Synthetic music for the Bandai clips, paired by construction: percussive tracks whose hits
fall on each clip's own kinematic beats (the local minima of its smoothed mean joint speed, as
the Beat Alignment Score defines motion beats). No paired music and dance exists in
`../shared/data`; AIST++ is the real training set for the music path. Four arrangements give
several timbres and tempi per clip:

  kick        a kick drum on every beat
  kick-hat    the kick, and a hi-hat halfway between beats (twice the tempo)
  snare-pad   a snare on every beat over a sustained two-tone pad
  tom-ticks   a tom on every beat and two soft ticks at its thirds (three times the tempo)

Rendered at 16 kHz (the front end's rate), log-mel through librosa with docs/MODEL.md's
settings (the same numbers as the runtime's front end, `tests/tests/audio.rs`).

    python export/python/beat_music.py --data ../shared/data/bandai-namco-1/data --out target/train/music

Writes OUT/music-features.safetensors (`prompt_bank.i`: [mel frames, 80] of entry i),
OUT/music-features.json (the entry names, `CLIP#ARRANGEMENT`), OUT/beats.json (each clip's
motion beats, frames) and OUT/wav/CLIP-ARRANGEMENT.wav for the held-out clips (what `mofusion
generate --music` and `mofusion eval --music` are run on).
"""
import argparse
import json
import os
import sys
import wave

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from mofusion_ref.config import BANDAI_21  # noqa: E402
from mofusion_ref.data import load_bvh_folder  # noqa: E402

SR = 16000
FPS = 30.0
ARRANGEMENTS = ["kick", "kick-hat", "snare-pad", "tom-ticks"]


def motion_beats(p, sigma=5.0):
    """Frames of the local minima of the Gaussian-smoothed (σ frames) mean joint speed."""
    from scipy.ndimage import gaussian_filter1d
    from scipy.signal import argrelextrema

    speed = np.linalg.norm(p[1:] - p[:-1], axis=-1).mean(1)
    return argrelextrema(gaussian_filter1d(speed, sigma), np.less)[0]


def hit(kind, rng):
    t = np.arange(int(0.25 * SR)) / SR
    if kind == "kick":
        f = 50 + 90 * np.exp(-t * 30)
        return np.sin(2 * np.pi * np.cumsum(f) / SR) * np.exp(-t * 12)
    if kind == "hat":
        n = rng.normal(0, 1, t.size)
        n = np.diff(n, prepend=0)  # a crude high-pass
        return 0.35 * n * np.exp(-t * 60)
    if kind == "snare":
        return (0.6 * rng.normal(0, 1, t.size) + 0.5 * np.sin(2 * np.pi * 185 * t)) * np.exp(-t * 22)
    if kind == "tom":
        f = 110 + 60 * np.exp(-t * 20)
        return np.sin(2 * np.pi * np.cumsum(f) / SR) * np.exp(-t * 9)
    if kind == "tick":
        return 0.25 * np.sin(2 * np.pi * 2400 * t) * np.exp(-t * 90)
    raise ValueError(kind)


def render(beats, frames, arrangement, rng):
    """Audio [samples] float64 for a clip of `frames` frames with hits at `beats` (frames)."""
    y = np.zeros(int(np.ceil(frames / FPS * SR)) + SR // 4)
    times = beats / FPS

    def add(kind, at, gain=1.0):
        h = hit(kind, rng) * gain
        i = int(round(at * SR))
        if 0 <= i < y.size:
            n = min(h.size, y.size - i)
            y[i:i + n] += h[:n]

    main = {"kick": "kick", "kick-hat": "kick", "snare-pad": "snare", "tom-ticks": "tom"}[arrangement]
    for b in times:
        add(main, b, rng.uniform(0.8, 1.0))
    mids = list(zip(times[:-1], times[1:]))
    if arrangement == "kick-hat":
        for a, b in mids:
            add("hat", (a + b) / 2)
    if arrangement == "tom-ticks":
        for a, b in mids:
            add("tick", a + (b - a) / 3)
            add("tick", a + 2 * (b - a) / 3)
    if arrangement == "snare-pad":
        t = np.arange(y.size) / SR
        y += 0.08 * (np.sin(2 * np.pi * 220 * t) + np.sin(2 * np.pi * 330 * t))
    y = y[: int(np.ceil(frames / FPS * SR))]
    return 0.9 * y / max(np.abs(y).max(), 1e-9)


def logmel(y):
    import librosa

    m = librosa.feature.melspectrogram(y=y, sr=SR, n_fft=2048, hop_length=512, n_mels=80, fmin=0.0, fmax=8000.0)
    return np.log(np.maximum(m, 1e-10))


def write_wav(path, y):
    with wave.open(path, "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(SR)
        w.writeframes((np.clip(y, -1, 1) * 32767).astype("<i2").tobytes())


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    from safetensors.numpy import save_file
    from train import HELD_OUT

    os.makedirs(os.path.join(a.out, "wav"), exist_ok=True)
    rng = np.random.default_rng(a.seed)
    clips = load_bvh_folder(a.data, BANDAI_21["names"], FPS)
    names, tensors, beats = [], {}, {}
    for c in clips:
        p = c["positions"]
        b = motion_beats(p)
        beats[c["name"]] = b.tolist()
        for arr in ARRANGEMENTS:
            y = render(b, len(p), arr, rng)
            tensors[f"prompt_bank.{len(names)}"] = logmel(y).T.astype(np.float32).copy()
            names.append(f"{c['name']}#{arr}")
            if c["name"] in HELD_OUT:
                write_wav(os.path.join(a.out, "wav", f"{c['name']}-{arr}.wav"), y)
    save_file(tensors, os.path.join(a.out, "music-features.safetensors"))
    with open(os.path.join(a.out, "music-features.json"), "w") as f:
        json.dump(names, f)
    with open(os.path.join(a.out, "beats.json"), "w") as f:
        json.dump(beats, f)
    per = [len(v) / (len(c["positions"]) / FPS) for v, c in zip(beats.values(), clips)]
    print(f"{len(clips)} clips × {len(ARRANGEMENTS)} arrangements; motion beats {np.mean(per):.2f}/s")


if __name__ == "__main__":
    main()
