"""Reference vectors of the `root-velocity` channels (mofusion_ref/representation.py) for
`tests/tests/representation.rs`: a made-up walk on the 21-joint rig (no licensed data), its
channels, and their decoding.

    python export/python/dump_representation.py --out tests/data/representation/walk.safetensors \
        --model tests/data/representation/tiny-velocity.safetensors

The walk: a root that steps along a curve, turns past ±π and sways sideways, joints at the
rig's rest-like offsets swinging with it, contacts by the hysteresis labels. Tensors:
`positions` [F, 21, 3] m, `contacts` [F, 4], `mean` / `std` [C], `channels` [F, C]
(normalised), `decoded` [F, 21, 3] (`decode` of the f32 channels, float64). Metadata:
`representation` (the config field).

`--model` also writes a `tiny` text model on these channels (seeded weights as
dump_reference.py's, x0-prediction with the level-0 skip, the walk's statistics) for the
generator's tests: its motion is noise-shaped, its plumbing is what they check.
"""
import argparse
import json
import os
import sys

import numpy as np
import torch
from safetensors.torch import save_file

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from mofusion_ref import representation as R  # noqa: E402
from mofusion_ref.config import BANDAI_21  # noqa: E402

FRAMES = 90


def walk():
    names, parents = BANDAI_21["names"], BANDAI_21["parents"]
    J = len(names)
    rng = np.random.default_rng(7)
    # a body facing +z: offsets from the parent, left at +x
    offsets = rng.normal(0.0, 0.05, (J, 3))
    for j, n in enumerate(names):
        if n.endswith("_L"):
            offsets[j, 0] = abs(offsets[j, 0]) + 0.05
        if n.endswith("_R"):
            offsets[j, 0] = -abs(offsets[j, 0]) - 0.05
        if n.startswith(("UpperLeg", "LowerLeg", "Foot")):
            offsets[j, 1] = -0.4
    t = np.arange(FRAMES) / 30.0
    heading = 2.6 + 0.9 * t + 0.3 * np.sin(3.0 * t)
    out = np.zeros((FRAMES, J, 3))
    root = np.zeros(3)
    for f in range(FRAMES):
        h = heading[f]
        c, s = np.cos(h), np.sin(h)
        rot = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
        if f:
            step_local = np.array([0.01 * np.sin(6 * t[f]), 0.0, 0.045])
            root = root + rot @ step_local
        root[1] = 0.95 + 0.03 * np.sin(12 * t[f])
        for j in range(J):
            if parents[j] < 0:
                out[f, j] = root
            else:
                swing = 0.2 * np.sin(6 * t[f] + j)
                cs, sn = np.cos(swing), np.sin(swing)
                local = np.array([offsets[j, 0], cs * offsets[j, 1] - sn * offsets[j, 2], sn * offsets[j, 1] + cs * offsets[j, 2]])
                out[f, j] = out[f, parents[j]] + rot @ local
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", required=True)
    ap.add_argument("--model", help="also write a tiny root-velocity text model here")
    a = ap.parse_args()
    names = BANDAI_21["names"]
    lh, rh = names.index("UpperLeg_L"), names.index("UpperLeg_R")
    contacts = [names.index(n) for n in R.CONTACT_JOINTS]
    rep = {"kind": "root-velocity", "hips": [lh, rh], "contacts": contacts}
    p = walk()
    con = R.contact_labels(p, contacts, p[:, contacts, 1].min(0), 30.0)
    x = R.encode(p, con, lh, rh)
    mean = x.mean(0)
    std = np.maximum(x.std(0), 1e-3)
    xn = torch.tensor((x - mean) / std, dtype=torch.float32)
    decoded, _ = R.decode(xn.double()[None] * torch.tensor(std)[None] + torch.tensor(mean)[None], len(names), len(contacts))
    f32 = lambda v: torch.tensor(np.asarray(v), dtype=torch.float32).contiguous()  # noqa: E731
    os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
    save_file({"positions": f32(p), "contacts": f32(con), "mean": f32(mean), "std": f32(std),
               "channels": xn.contiguous(), "decoded": f32(decoded[0].numpy())}, a.out,
              metadata={"representation": json.dumps(rep)})
    print(f"{a.out}: {FRAMES} frames, {x.shape[1]} channels, contact fraction {con.mean():.2f}")
    if a.model:
        write_tiny_model(a.model, rep, mean, std)


def write_tiny_model(path, rep, mean, std):
    from dump_reference import seeded_model
    from mofusion_ref.config import named_config

    cfg = named_config("tinyskip", "text")
    cfg["name"] = "tiny-velocity"
    cfg["representation"] = rep
    cfg["channels"] = R.channels_of(cfg)
    model = seeded_model(cfg, 4321)
    tensors = {k: v.detach().float().contiguous() for k, v in model.state_dict().items()}
    tensors["stats.mean"] = torch.tensor(mean, dtype=torch.float32)
    tensors["stats.std"] = torch.tensor(std, dtype=torch.float32)
    save_file(tensors, path, metadata={"config": json.dumps(cfg)})
    print(f"{path}: {sum(p.numel() for p in model.parameters())} parameters, {cfg['channels']} channels")


if __name__ == "__main__":
    main()
