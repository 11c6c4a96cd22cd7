"""The rest pose of a skeleton from its clips: what a BVH written by `mofusion generate -o
x.bvh` is built on (the config's `skeleton.offsets`, metres, y up).

Each bone's offset is its mean length along its mean direction, the directions taken with the
body turned to face +z (heading removed about y), over every frame of every clip: a neutral
standing pose. The root's offset is its mean height above the floor, straight up.
"""
import numpy as np


def _facing(p, sk):
    """Per frame, the unit horizontal facing: (left hip − right hip) × up [frames, 3]."""
    names = sk["names"]
    left, right = names.index("UpperLeg_L"), names.index("UpperLeg_R")
    across = p[:, left] - p[:, right]
    f = np.cross(across, np.array([0.0, 1.0, 0.0]))
    f[:, 1] = 0.0
    return f / np.maximum(np.linalg.norm(f, axis=-1, keepdims=True), 1e-9)


def rest_offsets(clips, sk):
    """clips: [{positions [frames, J, 3] m}] → offsets [J][3] (lists of float)."""
    parents = sk["parents"]
    J = len(parents)
    dirs = np.zeros((J, 3))
    lengths = [[] for _ in range(J)]
    heights = []
    for c in clips:
        p = np.asarray(c["positions"], float)
        f = _facing(p, sk)
        # rotate each frame about y so that facing → +z: x' = x cos − z sin... via the basis
        z = f
        x = np.cross(np.array([0.0, 1.0, 0.0]), z)
        floor = p[:, :, 1].min()
        heights.append(p[:, 0, 1] - floor)
        for j in range(1, J):
            v = p[:, j] - p[:, parents[j]]
            local = np.stack([np.einsum("fa,fa->f", v, x), v[:, 1], np.einsum("fa,fa->f", v, z)], -1)
            n = np.linalg.norm(local, axis=-1)
            dirs[j] += (local / np.maximum(n[:, None], 1e-9)).sum(0)
            lengths[j].append(n)
    out = [[0.0, float(np.concatenate(heights).mean()), 0.0]]
    for j in range(1, J):
        d = dirs[j] / np.linalg.norm(dirs[j])
        out.append([float(v) for v in d * np.concatenate(lengths[j]).mean()])
    return out


if __name__ == "__main__":
    # add the rest pose of a BVH folder to a config JSON or a model file's config (for a model
    # trained before train.py stored it; a model's tensors are written back unchanged):
    #   python -m mofusion_ref.rest_pose DATA_DIR CONFIG.json|MODEL.safetensors
    import json
    import sys

    from safetensors import safe_open
    from safetensors.numpy import load_file, save_file

    from mofusion_ref.data import load_bvh_folder

    data, path = sys.argv[1], sys.argv[2]
    model = path.endswith(".safetensors")
    if model:
        with safe_open(path, "np") as fh:
            meta = fh.metadata()
        cfg = json.loads(meta["config"])
    else:
        with open(path) as fh:
            cfg = json.load(fh)
    clips = load_bvh_folder(data, cfg["skeleton"]["names"], cfg.get("fps", 30.0))
    cfg["skeleton"]["offsets"] = rest_offsets(clips, cfg["skeleton"])
    if model:
        tensors = load_file(path)
        save_file(tensors, path + ".tmp", metadata={**meta, "config": json.dumps(cfg)})
        import os
        os.replace(path + ".tmp", path)
    else:
        with open(path, "w") as fh:
            json.dump(cfg, fh)
    for n, o in zip(cfg["skeleton"]["names"], cfg["skeleton"]["offsets"]):
        print(f"{n:12s} {o[0]:+.3f} {o[1]:+.3f} {o[2]:+.3f}")
