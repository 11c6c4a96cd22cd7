"""Reference log-mel spectrograms from librosa, for the runtime's audio front end.

    python export/python/dump_audio.py --out tests/data/audio

Each case file holds `samples` (float32 at `rate`) and `logmel` [frames, 80]:
ln(max(librosa.feature.melspectrogram(y16, sr=16000, n_fft=2048, hop_length=512, n_mels=80,
fmin=0, fmax=8000), 1e-10)), librosa's defaults for the rest, computed in float64 from the
float32 samples. For rates other than 16 kHz, y16 = librosa.resample(y, orig_sr=rate,
target_sr=16000) (librosa's default resampler, soxr_hq).
"""
import argparse
import json
import os

import librosa
import numpy as np
import torch
from safetensors.torch import save_file

SR = 16000


def logmel(y64):
    m = librosa.feature.melspectrogram(y=y64, sr=SR, n_fft=2048, hop_length=512, n_mels=80, fmin=0.0, fmax=8000.0)
    return np.log(np.maximum(m, 1e-10)).T  # [frames, 80]


def signals(rate, seconds=1.5, seed=0):
    n = int(rate * seconds)
    t = np.arange(n) / rate
    rng = np.random.default_rng(seed)
    clicks = np.zeros(n)
    clicks[:: int(rate * 0.25)] = 0.9
    return {
        "tone440": 0.5 * np.sin(2 * np.pi * 440.0 * t),
        "tones": 0.3 * np.sin(2 * np.pi * 261.6 * t) + 0.2 * np.sin(2 * np.pi * 3000.0 * t),
        "clicks": clicks,
        "noise": 0.1 * rng.standard_normal(n),
        "silence": np.zeros(n),
        "chirp": 0.4 * np.sin(2 * np.pi * (100.0 * t + 2000.0 * t * t)),
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    cases = []
    for rate in [16000, 44100, 11025]:
        for name, y in signals(rate).items():
            if rate != SR and name not in ("tones", "noise", "chirp"):
                continue
            y32 = y.astype(np.float32)
            y64 = y32.astype(np.float64)
            y16 = y64 if rate == SR else librosa.resample(y64, orig_sr=rate, target_sr=SR)
            lm = logmel(y16)
            case = f"{name}-{rate}"
            save_file(
                {"samples": torch.from_numpy(y32.copy()), "logmel": torch.from_numpy(lm.astype(np.float32).copy())},
                os.path.join(args.out, f"{case}.safetensors"),
                metadata={"case": json.dumps({"rate": rate, "frames": int(lm.shape[0])})},
            )
            cases.append(case)
            print(f"{case}: {len(y32)} samples at {rate} Hz -> {lm.shape[0]} frames")


if __name__ == "__main__":
    main()
