"""Reference implementation of `mofusion eval`'s kinematic metrics (runtime/src/eval.rs), in
numpy float64, from their definitions:

- bone-length std: per bone, the (population) standard deviation of its length over time,
  mean over bones, mm;
- left/right asymmetry: |len(b) - len(mirror b)| over sided bones and frames, mm;
- foot skating: mean horizontal speed of a foot joint over the frames it is within 5 cm of the
  motion's lowest foot height, m/s;
- jitter: mean |third time difference| * fps^3 over joints and frames, m/s^3.

    python export/python/eval_reference.py --vectors tests/data/eval      # writes the test vectors
    python export/python/eval_reference.py --bvh ../shared/data/bandai-namco-1/data --clips NAME…
"""
import argparse
import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from mofusion_ref.config import BANDAI_21  # noqa: E402

CONTACT_M = 0.05


def feet_of(names):
    return [i for i, n in enumerate(names) if any(k in n.lower() for k in ("foot", "toe", "ankle"))]


def kinematics(p, fps, parents, mirror, names):
    """p [frames, J, 3] metres -> dict of the four metrics."""
    p = np.asarray(p, np.float64)
    J = p.shape[1]
    bones = [j for j in range(1, J) if parents[j] >= 0]
    length = np.stack([np.linalg.norm(p[:, j] - p[:, parents[j]], axis=-1) for j in range(J) if j in bones], 1)
    index = {j: k for k, j in enumerate(bones)}
    bone_std = 1000.0 * length.std(0).mean()
    sided = [j for j in bones if mirror[j] != j]
    asym = 1000.0 * np.mean([np.abs(length[:, index[j]] - length[:, index[mirror[j]]]) for j in sided]) if sided else 0.0
    feet = feet_of(names)
    floor = p[:, feet, 1].min()
    speeds = []
    for j in feet:
        v = np.linalg.norm((p[1:, j] - p[:-1, j])[:, [0, 2]], axis=-1) * fps
        contact = p[1:, j, 1] <= floor + CONTACT_M
        speeds.append(v[contact])
    speeds = np.concatenate(speeds) if speeds else np.zeros(0)
    skate = speeds.mean() if speeds.size else 0.0
    jerk = p[3:] - 3 * p[2:-1] + 3 * p[1:-2] - p[:-3]
    jitter = np.linalg.norm(jerk, axis=-1).mean() * fps ** 3 if len(p) > 3 else 0.0
    return {"bone_std_mm": bone_std, "asymmetry_mm": asym, "foot_skating_m_s": skate, "jitter_m_s3": jitter}


def write_vectors(out):
    """Two synthetic motions of the Bandai rig (a stretchy one and a sliding one) with their
    metrics: the test holds the Rust numbers to these."""
    from safetensors.numpy import save_file

    rng = np.random.default_rng(7)
    os.makedirs(out, exist_ok=True)
    for name, frames in (("wobbly", 90), ("short", 5)):
        t = np.arange(frames)[:, None, None] / 30.0
        base = rng.normal(0, 0.3, (1, 21, 3)) + np.array([0, 0.5, 0])
        p = base + 0.05 * np.sin(7 * t + rng.uniform(0, 6, (1, 21, 3))) + np.array([1.2, 0, 0.3]) * t
        p = p.astype(np.float32)
        m = kinematics(p, 30.0, BANDAI_21["parents"], BANDAI_21["mirror"], BANDAI_21["names"])
        save_file({"positions": p}, os.path.join(out, f"{name}.safetensors"),
                  metadata={"case": json.dumps({"fps": 30.0, **m})})
        print(name, m)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--vectors")
    ap.add_argument("--bvh", help="a folder of BVH clips (the metrics of --clips, or of every clip)")
    ap.add_argument("--clips", nargs="*")
    ap.add_argument("--npy", nargs="*", help="motions [frames, 21, 3] written by mofusion generate")
    a = ap.parse_args()
    if a.vectors:
        write_vectors(a.vectors)
    rows = []
    if a.bvh:
        from mofusion_ref.data import load_bvh_folder

        clips = load_bvh_folder(a.bvh, BANDAI_21["names"], 30.0)
        rows += [(c["name"], c["positions"]) for c in clips if not a.clips or c["name"] in a.clips]
    for path in a.npy or []:
        rows.append((path, np.load(path)))
    if rows:
        ms = [kinematics(p, 30.0, BANDAI_21["parents"], BANDAI_21["mirror"], BANDAI_21["names"]) for _, p in rows]
        for (n, _), m in zip(rows, ms):
            print(n, {k: round(v, 4) for k, v in m.items()})
        print("mean", {k: round(float(np.mean([m[k] for m in ms])), 4) for k in ms[0]})


if __name__ == "__main__":
    main()
