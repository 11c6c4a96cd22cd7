"""Sample a training run's best checkpoint for every held-out sentence and score the motion
with motion_metrics.py against the held-out real clips: what the representation ablation and
the model-size choice are decided by.

    python export/python/sample_eval.py RUN_DIR [RUN_DIR …] --data D1,D2 \
        --features target/train/text-features.safetensors --samples 3 --steps 20

Batched DDIM (η 0, trailing spacing, as the runtime's default) in float32 PyTorch, one 4 s
window a sample, seeds 0 … samples−1 per sentence; guidance 1 unless --guidance. Prints, per
run, the mean and the worst over sentences of each figure, then per content the signature
against the real clips' (mean and range over clips).
"""
import argparse
import json
import os
import sys

import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import motion_metrics as mm  # noqa: E402
from mofusion_ref import MoFusionUNet  # noqa: E402
from mofusion_ref.bandai_text import sentences  # noqa: E402
from mofusion_ref.config import BANDAI_21  # noqa: E402
from mofusion_ref.data import load_bvh_folder  # noqa: E402
from mofusion_ref.prediction import x0_and_eps  # noqa: E402
from train import Kinematics, held_out, load_features  # noqa: E402


def ddim(model, cfg, n, frames, steps, ctx, mask, guidance, gen):
    d = cfg["diffusion"]
    betas = torch.linspace(d["beta_start"], d["beta_end"], d["steps"], dtype=torch.float64)
    abar = torch.cumprod(1 - betas, 0)
    T = d["steps"]
    ts = [int(t) for t in np.round(np.arange(T, 0, -T / steps)) - 1]
    x = torch.randn(n, frames, cfg["channels"], generator=gen)
    for i, t in enumerate(ts):
        a_t = abar[t].float()
        a_p = abar[ts[i + 1]].float() if i + 1 < len(ts) else torch.tensor(1.0)
        tt = torch.full((n,), float(t), dtype=torch.float64)
        with torch.no_grad():
            out = model(x, tt, ctx, mask)
            if guidance != 1.0:
                out_u = model(x, tt, torch.zeros_like(ctx), mask)
                out = out_u + guidance * (out - out_u)
        x0, e = x0_and_eps(d["prediction"], out, x, a_t)
        x = a_p.sqrt() * x0 + (1 - a_p).sqrt() * e
    return x


def summarise(name, per_sentence):
    keys = ["slide_cm", "root_jitter", "limb_jitter", "bone_std_mm", "bone_error_mm", "below_floor_cm"]
    print(f"\n{name}")
    for k in keys:
        # a sentence whose samples took no contact step has no slide (NaN): left out, and counted
        have = {s: f[k] for s, f in per_sentence.items() if not np.isnan(f[k])}
        v = np.array(list(have.values()))
        worst = max(have, key=have.get)
        none = len(per_sentence) - len(have)
        print(f"  {k:15s} mean {v.mean():8.2f}   worst {v.max():8.2f}  ({worst})" + (f"  [{none} without any]" if none else ""))


# one real pose: the rig's bone lengths (the same in every clip), set from the held-out clips
REST = None


def score(motions):
    """motions: list of [frames, J, 3] → mean figures."""
    slides = [s for p in motions for s in mm.foot_slide_cm(p)]
    jit = [mm.jitter(p) for p in motions]
    return {"slide_cm": float(np.mean(slides)) if slides else float("nan"),
            "steps": len(slides) / len(motions),
            "root_jitter": float(np.mean([j[0] for j in jit])),
            "limb_jitter": float(np.mean([j[1] for j in jit])),
            "bone_std_mm": float(np.max([mm.bone_std_mm(p) for p in motions])),
            "bone_error_mm": float(np.max([mm.bone_error_mm(p, REST) for p in motions])),
            "below_floor_cm": float(np.max([mm.below_floor_cm(p) for p in motions])),
            "sig": {k: float(np.mean([mm.signature(p)[k] for p in motions])) for k in ("speed", "lean", "hand_lift", "foot_lift")}}


def main():
    p = argparse.ArgumentParser()
    p.add_argument("runs", nargs="+")
    p.add_argument("--data", required=True)
    p.add_argument("--features", required=True)
    p.add_argument("--samples", type=int, default=3)
    p.add_argument("--steps", type=int, default=20)
    p.add_argument("--frames", type=int, default=120)
    p.add_argument("--guidance", type=float, default=1.0)
    p.add_argument("--threads", type=int, default=1)
    a = p.parse_args()
    torch.set_num_threads(a.threads)
    clips = [c for f in a.data.split(",") for c in load_bvh_folder(f, BANDAI_21["names"], 30.0)]
    names = held_out(clips)
    held = [c for c in clips if c["name"] in names]
    pairs = sorted({(c["content"], c["style"]) for c in held})
    feats = load_features(a.features)

    global REST
    REST = held[0]["positions"][0]
    real = {}
    for c in held:
        real.setdefault(c["content"], []).append(c["positions"])
    real_scores = {k: score(v) for k, v in real.items()}
    summarise("real held-out clips (per content)", real_scores)

    for run in a.runs:
        cfg = json.load(open(os.path.join(run, "config.json")))
        stats = cfg.pop("stats")
        ck = torch.load(os.path.join(run, "best.pt"), weights_only=False)
        model = MoFusionUNet(cfg).float().eval()
        state = {k: v for k, v in ck["ema"].items() if not k.startswith("stats.")}
        model.load_state_dict(state)
        mean, std = torch.tensor(stats["mean"]), torch.tensor(stats["std"])
        kin = Kinematics(cfg, mean, std)
        sents = [sentences(c, s)[0] for c, s in pairs for _ in range(a.samples)]
        fs = [feats[s] for s in sents]
        k = max(f.shape[0] for f in fs)
        ctx = torch.zeros(len(fs), k, fs[0].shape[1])
        mask = torch.zeros(len(fs), k, dtype=torch.bool)
        for b, f in enumerate(fs):
            ctx[b, : f.shape[0]], mask[b, : f.shape[0]] = f, True
        gen = torch.Generator().manual_seed(0)
        outs = []
        for i in range(0, len(fs), 32):
            x = ddim(model, cfg, min(32, len(fs) - i), a.frames, a.steps, ctx[i:i + 32], mask[i:i + 32], a.guidance, gen)
            outs.append(kin.positions(x).double().numpy())
        pos = np.concatenate(outs)
        per_sentence = {}
        by_content = {}
        for j, (c, s) in enumerate(pairs):
            ms = list(pos[j * a.samples:(j + 1) * a.samples])
            per_sentence[sentences(c, s)[0]] = score(ms)
            by_content.setdefault(c, []).extend(ms)
        summarise(f"{run} (step {ck['step']}, held-out loss {ck['val']:.4f}; DDIM-{a.steps}, guidance {a.guidance})", per_sentence)
        print("  per content: generated vs real — slide cm, speed m/s, lean °, hand lift m, foot lift m")
        for c, ms in sorted(by_content.items()):
            g, r = score(ms), real_scores[c]
            print(f"    {c:20s} slide {g['slide_cm']:5.1f}/{r['slide_cm']:5.1f}  speed {g['sig']['speed']:4.2f}/{r['sig']['speed']:4.2f}"
                  f"  lean {g['sig']['lean']:5.1f}/{r['sig']['lean']:5.1f}  hand {g['sig']['hand_lift']:4.2f}/{r['sig']['hand_lift']:4.2f}"
                  f"  foot {g['sig']['foot_lift']:4.2f}/{r['sig']['foot_lift']:4.2f}")


if __name__ == "__main__":
    main()
