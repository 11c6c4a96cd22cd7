"""A small synthetic BVH and its joint positions by the reference's forward kinematics, for
`tests/tests/bvh.rs`: the runtime's reader must give the same positions (every channel order,
position channels on some joints, centimetres, 60 fps resampled to 30).

    python export/python/make_bvh_fixture.py --out tests/data/bvh

Writes `orders.bvh` (7 joints, 24 frames at 60 fps, cm), `orders-positions.npy` (float64
[24, 7, 3], the file's units, every joint) and `orders-30fps-m.npy` (float64, the joints
`Hips Spine Head Arm Hand Leg Foot` in metres at 30 fps, what a model at 30 fps reads).
"""
import argparse
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from mofusion_ref.bvh import forward_kinematics, read_bvh  # noqa: E402
from mofusion_ref.data import resample  # noqa: E402

# name, parent, offset (cm), channels
JOINTS = [
    ("Hips", None, (0, 90, 0), "Xposition Yposition Zposition Zrotation Xrotation Yrotation"),
    ("Spine", "Hips", (0, 20, 1), "Xrotation Yrotation Zrotation"),
    ("Head", "Spine", (0, 35, 2), "Yrotation Xrotation Zrotation"),
    ("Arm", "Spine", (18, 25, 0), "Xposition Yposition Zposition Zrotation Yrotation Xrotation"),
    ("Hand", "Arm", (30, 0, 0), "Yrotation Zrotation Xrotation"),
    ("Leg", "Hips", (-10, -5, 0), "Xrotation Zrotation Yrotation"),
    ("Foot", "Leg", (0, -80, 5), "Zrotation Xrotation Yrotation"),
]


def text(frames, rng):
    out = ["HIERARCHY"]
    depth = {}
    names = [j[0] for j in JOINTS]
    for i, (name, parent, off, ch) in enumerate(JOINTS):
        d = 0 if parent is None else depth[parent] + 1
        depth[name] = d
        pad = "  " * d
        out += [f"{pad}{'ROOT' if parent is None else 'JOINT'} {name}", pad + "{",
                f"{pad}  OFFSET {off[0]} {off[1]} {off[2]}", f"{pad}  CHANNELS {len(ch.split())} {ch}"]
        children = [j for j in JOINTS if j[1] == name]
        if not children:
            out += [f"{pad}  End Site", pad + "  {", f"{pad}    OFFSET 0 5 0", pad + "  }"]
        nxt = depth_of(JOINTS[i + 1][1], depth) + 1 if i + 1 < len(JOINTS) else 0
        for k in range(d, nxt - 1, -1):
            out.append("  " * k + "}")
    width = sum(len(j[3].split()) for j in JOINTS)
    out += ["MOTION", f"Frames: {frames}", "Frame Time: 0.0166667"]
    t = np.arange(frames)[:, None]
    phase = rng.uniform(0, 2 * np.pi, width)
    amp = rng.uniform(5, 60, width)
    values = amp * np.sin(0.2 * t + phase)
    col = 0
    for _, _, off, ch in JOINTS:
        for c in ch.split():
            if c.endswith("position"):
                values[:, col] = off["XYZ".index(c[0])] + 0.05 * values[:, col]
            col += 1
    out += [" ".join(f"{v:.6f}" for v in row) for row in values]
    del names
    return "\n".join(out) + "\n"


def depth_of(parent, depth):
    return -1 if parent is None else depth[parent]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    path = os.path.join(a.out, "orders.bvh")
    with open(path, "w") as f:
        f.write(text(24, np.random.default_rng(7)))
    b = read_bvh(path)
    p = forward_kinematics(b)
    np.save(os.path.join(a.out, "orders-positions.npy"), p)
    np.save(os.path.join(a.out, "orders-30fps-m.npy"), resample(p * 0.01, b.fps, 30.0))
    print(path, p.shape, "->", resample(p, b.fps, 30.0).shape)


if __name__ == "__main__":
    main()
