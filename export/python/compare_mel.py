"""Compare `mofusion mel` with librosa on any audio file (e.g. the real music of
../shared/data/audio/, which must not be committed, so its reference cannot be either):
prints the max-abs and mean-abs log-mel differences, ours through our resampler against
librosa's (soxr_hq), and, at 16 kHz input, the mel front end alone.

    python export/python/compare_mel.py ../shared/data/audio/madmom-sample.wav --mofusion target/release/mofusion
"""
import argparse
import os
import subprocess
import tempfile

import librosa
import numpy as np
import soundfile as sf


def logmel(y):
    m = librosa.feature.melspectrogram(y=y, sr=16000, n_fft=2048, hop_length=512, n_mels=80, fmin=0.0, fmax=8000.0)
    return np.log(np.maximum(m, 1e-10)).T


def ours(binary, path):
    with tempfile.TemporaryDirectory() as d:
        out = os.path.join(d, "mel.npy")
        subprocess.run([binary, "mel", path, "-o", out], check=True, capture_output=True)
        return np.load(out)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("audio")
    ap.add_argument("--mofusion", default="target/release/mofusion")
    args = ap.parse_args()
    y, sr = sf.read(args.audio, dtype="float32", always_2d=True)
    y = y.mean(axis=1).astype(np.float32).astype(np.float64)
    ref = logmel(y if sr == 16000 else librosa.resample(y, orig_sr=sr, target_sr=16000))
    mine = ours(args.mofusion, args.audio)
    d = np.abs(mine - ref)
    print(f"{os.path.basename(args.audio)} ({sr} Hz → 16 kHz): max-abs {d.max():.3e}, mean-abs {d.mean():.3e}")
    if sr != 16000:
        with tempfile.TemporaryDirectory() as tmp:
            p16 = os.path.join(tmp, "16k.wav")
            y16 = librosa.resample(y, orig_sr=sr, target_sr=16000).astype(np.float32)
            sf.write(p16, y16, 16000, subtype="FLOAT")
            d16 = np.abs(ours(args.mofusion, p16) - logmel(y16.astype(np.float64)))
            print(f"  the mel front end alone (librosa's 16 kHz samples): max-abs {d16.max():.3e}, mean-abs {d16.mean():.3e}")


if __name__ == "__main__":
    main()
