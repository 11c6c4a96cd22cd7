"""Write sampler reference vectors: whole trajectories of the float64 PyTorch sampler on the
committed `tiny-audio` model, with the noise of the portable RNG (`mofusion_ref/rng.py`, the
same generator as the runtime's), plus the RNG's own first values.

    python export/python/dump_sampler.py --model tests/data/reference/tiny-audio.safetensors \
        --out tests/data/sampler

The cases named `sample-…` and `v-…` run the same weights read as x0- and v-predicting
(`diffusion.prediction` changed in the config, as the Rust test does to the model file).

Each case file holds `trajectory` [S+1, frames, C] (x_T, then x after each step),
`timesteps` [S], `context` [k, 80], `mask` [k], `motion` [frames, J, 3] (metres, from the
final x0), and, for editing cases, `known.x0` [frames, C] and `known.mask` [frames, C] (u8).
Its metadata holds the request: seed, method, steps, eta, spacing, guidance, frames.
"""
import argparse
import json
import math
import os
import struct
import sys

import torch
from safetensors import safe_open
from safetensors.torch import save_file

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from mofusion_ref import MoFusionUNet  # noqa: E402
from mofusion_ref.rng import Rng  # noqa: E402
from mofusion_ref.sampler import sample, to_positions  # noqa: E402

RNG_SEEDS = [0, 42, 12345678901234567]


def load_model(path):
    with safe_open(path, "pt") as f:
        cfg = json.loads(f.metadata()["config"])
        tensors = {k: f.get_tensor(k) for k in f.keys()}
    model = MoFusionUNet(cfg)
    stats = {k: tensors.pop(k) for k in ["stats.mean", "stats.std"]}
    model.load_state_dict(tensors)
    return model.double().eval(), cfg, stats


def known_for(kind, frames, cfg, g):
    """A smooth known motion (normalised channels) and the mask of an editing kind."""
    C, J = cfg["channels"], cfg["joints"]
    t = torch.arange(frames, dtype=torch.float64)[:, None]
    phase = torch.rand(1, C, generator=g, dtype=torch.float64) * 6.28
    x0 = 0.8 * torch.sin(0.2 * t + phase)
    mask = torch.zeros(frames, C, dtype=torch.bool)
    if kind == "forecast":
        mask[:8] = True
    elif kind == "inbetween":
        mask[[0, frames // 2 - 1, frames - 1]] = True
    elif kind == "joints":  # the lower body: Hips (root) and both legs, every frame
        for j in [0, 13, 14, 15, 16, 17, 18, 19, 20][: J]:
            mask[:, 3 * j: 3 * j + 3] = True
    return x0, mask


CASES = [
    # name, frames, method, guidance, edit
    ("ddim10-eta0-linspace", 16, {"kind": "ddim", "steps": 10, "eta": 0.0, "spacing": "linspace"}, 1.0, None),
    ("ddim10-eta1-leading", 16, {"kind": "ddim", "steps": 10, "eta": 1.0, "spacing": "leading"}, 1.0, None),
    ("ddim50-eta0-trailing", 16, {"kind": "ddim", "steps": 50, "eta": 0.0, "spacing": "trailing"}, 1.0, None),
    ("ddpm1000", 8, {"kind": "ddpm"}, 1.0, None),
    ("ddim10-guidance2.5", 16, {"kind": "ddim", "steps": 10, "eta": 0.0, "spacing": "linspace"}, 2.5, None),
    ("forecast-ddim10", 32, {"kind": "ddim", "steps": 10, "eta": 0.5, "spacing": "trailing"}, 1.0, "forecast"),
    ("inbetween-ddim10", 32, {"kind": "ddim", "steps": 10, "eta": 0.5, "spacing": "trailing"}, 1.0, "inbetween"),
    ("joints-ddim10", 16, {"kind": "ddim", "steps": 10, "eta": 0.0, "spacing": "linspace"}, 2.5, "joints"),
]


# the prediction types other than the model's own epsilon: (prefix, case names of CASES)
PREDICTION_CASES = ["ddim10-eta0-linspace", "ddim10-eta1-leading", "ddpm1000", "ddim10-guidance2.5", "forecast-ddim10"]


def dump_rng(out):
    tensors = {}
    for seed in RNG_SEEDS:
        r = Rng(seed)
        words = [r.next_u64() for _ in range(16)]
        tensors[f"u64.{seed}"] = torch.tensor(list(b"".join(struct.pack("<Q", w) for w in words)), dtype=torch.uint8)
        tensors[f"normal.{seed}"] = torch.tensor(Rng(seed).normal(64), dtype=torch.float32)
    save_file(tensors, os.path.join(out, "rng.safetensors"), metadata={"seeds": json.dumps(RNG_SEEDS)})


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--model", required=True)
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    dump_rng(args.out)
    model, cfg, stats = load_model(args.model)
    runs = [(None, c) for c in CASES] + [(p, c) for p in ("sample", "v") for c in CASES if c[0] in PREDICTION_CASES]
    for ci, (prediction, (name, frames, method, guidance, edit)) in enumerate(runs):
        seed = 1000 + ci
        cfg["diffusion"]["prediction"] = prediction or "epsilon"
        name = f"{prediction}-{name}" if prediction else name
        g = torch.Generator().manual_seed(seed)
        k = math.ceil(frames / cfg["fps"] * cfg["conditioning"]["tokens_per_second"])
        context = (2.0 * torch.randn(k, 80, generator=g) - 4.0).double()
        mask = torch.ones(k, dtype=torch.bool)
        known = known_for(edit, frames, cfg, g) if edit else None
        if known is not None:
            known = (known[0].float().double(), known[1])  # the runtime gets the f32 values
        traj, ts = sample(model, cfg, frames, method, seed, context, mask, guidance, known)
        motion = to_positions(traj[-1], stats["stats.mean"].double(), stats["stats.std"].double(), cfg["joints"], cfg.get("representation"))
        tensors = {
            "trajectory": traj.float().contiguous(),
            "timesteps": torch.tensor(ts, dtype=torch.float32),
            "context": context.float().contiguous(),
            "mask": mask.to(torch.uint8),
            "motion": motion.float().contiguous(),
        }
        if known is not None:
            tensors["known.x0"] = known[0].float().contiguous()
            tensors["known.mask"] = known[1].to(torch.uint8).contiguous()
        # one metadata key (a JSON object): safetensors writes its metadata map in no fixed order
        meta = {"request": json.dumps({
            "seed": seed, "frames": frames, "guidance": guidance, "method": method["kind"],
            "steps": method.get("steps", cfg["diffusion"]["steps"]), "eta": method.get("eta", 0.0),
            "spacing": method.get("spacing", ""), "prediction": cfg["diffusion"]["prediction"]})}
        path = os.path.join(args.out, f"{name}.safetensors")
        save_file(tensors, path, metadata=meta)
        print(f"{path}: {len(ts)} steps, |x0| rms {traj[-1].pow(2).mean().sqrt():.3f}")


if __name__ == "__main__":
    main()
