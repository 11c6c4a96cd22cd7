"""The audio model's figures for the model card: the Beat Alignment Score of its dances
against the music they were made for, against shuffled music (each motion scored on another
held-out clip's track: the baseline a music-following model must beat), and the real held-out
clips' own BAS against their synthetic tracks (beat_music.py puts the hits on the clips'
kinematic beats, so these are the ceiling of this synthetic pairing), both published variants;
plus the kinematic means.

    python export/python/audio_card.py --model models/bandai-audio-int8.safetensors \
        --music target/train/music/wav --out target/audio-card

Needs `cargo build --release`, ../shared/data and beat_music.py's held-out WAVs.
"""
import argparse
import glob
import json
import os
import subprocess
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from mofusion_ref.config import BANDAI_21  # noqa: E402
from mofusion_ref.data import load_bvh_folder  # noqa: E402

EXE = "target/release/mofusion"


def evaluate(model, motion, music):
    out = subprocess.run([EXE, "eval", "--model", model, motion, "--music", music, "--json"],
                         check=True, capture_output=True, text=True).stdout
    return json.loads(out)["mean"]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--model", required=True)
    ap.add_argument("--music", required=True, help="beat_music.py's OUT/wav")
    ap.add_argument("--data", default="../shared/data/bandai-namco-1/data")
    ap.add_argument("--out", default="target/audio-card")
    ap.add_argument("--steps", type=int, default=20)
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    wavs = sorted(glob.glob(os.path.join(a.music, "*.wav")))
    clips = {c["name"]: c for c in load_bvh_folder(a.data, BANDAI_21["names"], 30.0)}
    rows = {"made for": [], "shuffled": [], "real": []}
    kin = []
    for i, wav in enumerate(wavs):
        base = os.path.basename(wav)[:-4]
        # names are CLIP-ARRANGEMENT; arrangements may hold a dash (kick-hat, snare-pad, tom-ticks)
        clip, arrangement = base, ""
        for arr in ("kick-hat", "snare-pad", "tom-ticks", "kick"):
            if base.endswith("-" + arr):
                clip, arrangement = base[: -len(arr) - 1], arr
                break
        motion = os.path.join(a.out, f"{base}.npy")
        subprocess.run([EXE, "generate", a.model, "--music", wav, "--steps", str(a.steps), "--seed", str(i), "-q",
                        "-o", motion], check=True, capture_output=True)
        m = evaluate(a.model, motion, wav)
        rows["made for"].append((m["bas_aistpp"], m["bas_bailando"]))
        kin.append(m)
        other = wavs[(i + 4 * 3 + 1) % len(wavs)]  # another clip's track
        s = evaluate(a.model, motion, other)
        rows["shuffled"].append((s["bas_aistpp"], s["bas_bailando"]))
        real = os.path.join(a.out, f"real-{clip}.npy")
        if not os.path.exists(real):
            np.save(real, clips[clip]["positions"].astype(np.float32))
        r = evaluate(a.model, real, wav)
        rows["real"].append((r["bas_aistpp"], r["bas_bailando"]))
        print(base, rows["made for"][-1], rows["shuffled"][-1], rows["real"][-1], flush=True)
    print(f"\n{len(wavs)} held-out tracks, DDIM-{a.steps}\n")
    print("| | BAS (AIST++/FACT) | BAS (Bailando) |")
    print("|---|---|---|")
    for k in ("real", "made for", "shuffled"):
        v = np.array(rows[k])
        label = {"real": "real held-out clips vs their tracks", "made for": "generated vs the music it was made for",
                 "shuffled": "generated vs another clip's music (baseline)"}[k]
        print(f"| {label} | {v[:, 0].mean():.4f} | {v[:, 1].mean():.4f} |")
    print("\nkinematics:", {k: round(float(np.mean([m[k] for m in kin])), 3)
                            for k in ("bone_std_mm", "foot_slide_cm", "jitter_m_s3")})


if __name__ == "__main__":
    main()
