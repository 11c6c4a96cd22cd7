"""The model card's table (models/README.md "What it makes"): for the held-out clips'
sentences (train.py `held_out`: both datasets' split, as training made it), K samples of 4 s
each with the shipped int8 model and its f32 twin at DDIM S = 5, 10, 20, 50 and DDPM-1000 (and
DDIM-20 with the feet locked, as BVH and robot output have them), scored by `mofusion eval`
against the held-out real clips cut into 4 s windows (a start every 1/3 s): FID_k, FID_g,
Diversity, Multimodality, the kinematic means and the worst sample's bone-length std and depth
below the floor; the real windows' own row, with the FID of one half of the clips against the
other (the floor).

    python export/python/card_metrics.py --int8 models/bandai-text-int8.safetensors \
        --f32 target/ship/bandai-text-f32-bank.safetensors --out target/card

Needs `cargo build --release` and ../shared/data; writes only under --out (the real windows are
derived from CC BY-NC data and stay out of the repository).
"""
import argparse
import json
import os
import subprocess
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from mofusion_ref.bandai_text import sentences  # noqa: E402
from mofusion_ref.config import BANDAI_21  # noqa: E402
from mofusion_ref.data import load_bvh_folder  # noqa: E402
from train import held_out  # noqa: E402

EXE = "target/release/mofusion"
FRAMES = 120
STRIDE = 10  # frames between the starts of real windows


def held_clips(data):
    """The held-out clips of the comma-separated folders `data`."""
    clips = [c for d in data.split(",") for c in load_bvh_folder(d, BANDAI_21["names"], 30.0)]
    names = held_out(clips)
    return [c for c in clips if c["name"] in names]


def real_windows(clips, out):
    halves = [os.path.join(out, "real-a"), os.path.join(out, "real-b")]
    for d in [os.path.join(out, "real")] + halves:
        os.makedirs(d, exist_ok=True)
    n = 0
    for k, c in enumerate(sorted(clips, key=lambda c: c["name"])):
        p = c["positions"].astype(np.float32)
        for s in range(0, max(len(p) - FRAMES, 0) + 1, STRIDE):
            w = p[s:s + FRAMES]
            if len(w) < FRAMES:
                continue
            name = f"{c['name']}-{s:04d}.npy"
            np.save(os.path.join(out, "real", name), w)
            np.save(os.path.join(halves[k % 2], name), w)
            n += 1
    return n


def evaluate(model, motions, reference):
    out = subprocess.run([EXE, "eval", "--model", model, motions, "--reference", reference, "--json"],
                         check=True, capture_output=True, text=True).stdout
    return json.loads(out)


def latency(a):
    """Seconds per 4 s motion of each setting: the median of 3 runs (pause other work first)."""
    prompt = "a person walks happily"
    for tag, model in (("int8", a.int8), ("f32", a.f32)):
        for name, args in [(str(s), ["--steps", str(s)]) for s in (5, 10, 20, 50)] + [("ddpm", ["--ddpm"])]:
            times = []
            for r in range(3):
                cmd = [EXE, "generate", model, "--prompt", prompt, "--frames", str(FRAMES), "--seed", str(r),
                       "--threads", str(a.threads), "--json", "-q", "-o", os.path.join(a.out, "latency.npy")] + args
                times.append(json.loads(subprocess.run(cmd, check=True, capture_output=True, text=True).stdout)["wall_seconds"])
            print(f"{tag} {'DDPM-1000' if name == 'ddpm' else 'DDIM-' + name}: {sorted(times)[1]:.3f} s", flush=True)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--int8", required=True)
    ap.add_argument("--f32", required=True)
    ap.add_argument("--data", default="../shared/data/bandai-namco-1/data,../shared/data/bandai-namco-2/data",
                    help="the training data's folders, comma-separated (the held-out split is taken from them)")
    ap.add_argument("--out", default="target/card")
    ap.add_argument("--samples", type=int, default=5)
    ap.add_argument("--ddpm-samples", type=int, default=2)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--only", nargs="*", help="just these settings, e.g. int8:ddpm f32:20")
    ap.add_argument("--latency", action="store_true",
                    help="time one 4 s motion per setting (median of 3 runs, --threads threads) and stop")
    a = ap.parse_args()
    if a.latency:
        return latency(a)
    held = held_clips(a.data)
    windows = real_windows(held, a.out)
    prompts = [sentences(c, s)[0] for c, s in sorted({(c["content"], c["style"]) for c in held})]
    rows = []
    real = evaluate(a.f32, os.path.join(a.out, "real"), os.path.join(a.out, "real"))
    floor = evaluate(a.f32, os.path.join(a.out, "real-a"), os.path.join(a.out, "real-b"))
    rows.append(("real held-out windows", {**real["mean"], "worst": real["worst"]}, {**real["set"], "fid_k": floor["set"]["fid_k"],
                                                          "fid_g": floor["set"]["fid_g"]}, None))
    settings = ([(s, ["--steps", str(s)], a.samples) for s in (5, 10, 20, 50)]
                + [("20-locked", ["--steps", "20", "--foot-lock"], a.samples), ("ddpm", ["--ddpm"], a.ddpm_samples)])
    for tag, model in (("int8", a.int8), ("f32", a.f32)):
        for name, args, k in settings:
            if a.only and f"{tag}:{name}" not in a.only:
                continue
            d = os.path.join(a.out, f"{tag}-{name}")
            os.makedirs(d, exist_ok=True)
            wall = 0.0
            for i, prompt in enumerate(prompts):
                cmd = [EXE, "generate", model, "--prompt", prompt, "--frames", str(FRAMES), "--samples", str(k),
                       "--seed", str(1000 * i), "--threads", str(a.threads), "--json", "-q",
                       "-o", os.path.join(d, f"{i:02d}.npy")] + args
                summary = json.loads(subprocess.run(cmd, check=True, capture_output=True, text=True).stdout)
                wall += summary["wall_seconds"]
            e = evaluate(model, d, os.path.join(a.out, "real"))
            label = f"{tag}, " + {"ddpm": "DDPM-1000", "20-locked": "DDIM-20, feet locked"}.get(name, f"DDIM-{name}")
            rows.append((label, {**e["mean"], "worst": e["worst"]}, e["set"], wall / (k * len(prompts))))
            print(label, json.dumps({**e["mean"], **e["set"]}), f"{wall / (k * len(prompts)):.2f} s", flush=True)
    print(f"\n{windows} real windows of {FRAMES} frames from {len(held)} held-out clips, {len(prompts)} sentences; "
          f"{a.samples} samples per sentence ({a.ddpm_samples} for DDPM), {a.threads} thread(s)\n")
    print("| | FID_k | FID_g | Diversity_k | Diversity_g | Multimodality_k | bone-length std mm (worst sample) "
          "| foot slide cm a contact step | below the floor cm (worst) | jitter m/s³ (root) | s per 4 s motion |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for label, m, s, sec in rows:
        mm = f"{s['multimodality_k']:.2f}" if "multimodality_k" in s else "–"
        t = f"{sec:.2f}" if sec is not None else ""
        print(f"| {label} | {s['fid_k']:.2f} | {s['fid_g']:.2f} | {s['diversity_k']:.2f} | {s['diversity_g']:.2f} | {mm} | "
              f"{m['bone_std_mm']:.2f} ({m['worst']['bone_std_mm']:.2f}) | {'–' if m['foot_slide_cm'] is None else format(m['foot_slide_cm'], '.2f')} | "
              f"{m['worst']['below_floor_cm']:.2f} | {m['jitter_m_s3']:.0f} ({m['jitter_root_m_s3']:.0f}) | {t} |")


if __name__ == "__main__":
    sys.exit(main())
