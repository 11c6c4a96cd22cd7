"""Reference implementation of `mofusion eval`'s set metrics (runtime/src/eval/features.rs and
sets.rs), numpy float64 + scipy, from the published definitions (AIST++/FACT's kinetic and
geometric features as Bailando computes them; FID; Diversity; Multimodality):

- kinetic features, per joint: mean |v_h|^2, mean |v_y|^2 and mean |a| over frames 1..F-1,
  v averaged over the frame differences within +-2 frames, a = (p[t+1] - 2 p[t] + p[t-1]) / dt^2
  averaged likewise (the published code divides one velocity term by dt only: a slip, not
  followed);
- geometric features: the fraction of frames 1..F-1 in which each of the 32 relations of
  FACT's `manual_new.py` holds, thresholds in the motion's mean humerus length, shoulder width
  and hip width, velocities with the motion's frame time (the code fixes 1/120 s);
- FID with scipy.linalg.sqrtm of sigma1 @ sigma2, features normalised by the reference set's
  mean/std (+1e-10; a dimension constant in the reference only centred); Diversity: mean pairwise distance; Multimodality: mean over conditions of
  the diversity of its samples.

    python export/python/metrics_reference.py --vectors tests/data/eval
"""
import argparse
import json
import os
import sys

import numpy as np
from scipy import linalg

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from mofusion_ref.config import BANDAI_21  # noqa: E402

# SMPL role -> the Bandai joint
ROLE = {"root": "Hips", "lhip": "UpperLeg_L", "rhip": "UpperLeg_R", "belly": "Spine", "lknee": "LowerLeg_L",
        "rknee": "LowerLeg_R", "chest": "Chest", "lankle": "Foot_L", "rankle": "Foot_R", "ltoes": "Toes_L",
        "rtoes": "Toes_R", "neck": "Neck", "lshoulder": "UpperArm_L", "rshoulder": "UpperArm_R",
        "lelbow": "LowerArm_L", "relbow": "LowerArm_R", "lwrist": "Hand_L", "rwrist": "Hand_R"}


def kinetic(p, fps, w=2):
    p = np.asarray(p, np.float64)
    F, J, _ = p.shape
    dt = 1.0 / fps
    out = []
    for j in range(J):
        h = v = e = 0.0
        for i in range(1, F):
            ks = [k for k in range(-w, w + 1) if i + k - 1 >= 0 and i + k < F]
            vel = sum(p[i + k, j] - p[i + k - 1, j] for k in ks) / (len(ks) * dt)
            h += vel[0] ** 2 + vel[2] ** 2
            v += vel[1] ** 2
            ka = [k for k in range(-w, w + 1) if i + k - 1 >= 0 and i + k + 1 < F]
            if ka:
                acc = sum((p[i + k + 1, j] - 2 * p[i + k, j] + p[i + k - 1, j]) / dt ** 2 for k in ka) / len(ka)
                e += np.linalg.norm(acc)
        out += [h / (F - 1), v / (F - 1), e / (F - 1)]
    return np.array(out)


# (kind, points, threshold multiple, length); kinds as FACT's f_move/f_nmove/f_plane/f_nplane/
# f_angle/f_fast
RELATIONS = [
    ("nmove", ("neck", "rhip", "lhip", "rwrist"), 1.8, "hl"),
    ("nmove", ("neck", "lhip", "rhip", "lwrist"), 1.8, "hl"),
    ("nplane", ("chest", "neck", "neck", "rwrist"), 0.2, "hl"),
    ("nplane", ("chest", "neck", "neck", "lwrist"), 0.2, "hl"),
    ("move", ("belly", "chest", "chest", "rwrist"), 1.8, "hl"),
    ("move", ("belly", "chest", "chest", "lwrist"), 1.8, "hl"),
    ("angle", ("relbow", "rshoulder", "relbow", "rwrist"), (0, 110), None),
    ("angle", ("lelbow", "lshoulder", "lelbow", "lwrist"), (0, 110), None),
    ("nplane", ("lshoulder", "rshoulder", "lwrist", "rwrist"), 2.5, "sw"),
    ("move", ("lwrist", "rwrist", "rwrist", "lwrist"), 1.4, "hl"),
    ("move", ("rwrist", "root", "lwrist", "root"), 1.4, "hl"),
    ("move", ("lwrist", "root", "rwrist", "root"), 1.4, "hl"),
    ("fast", ("rwrist",), 2.5, "hl"),
    ("fast", ("lwrist",), 2.5, "hl"),
    ("plane", ("root", "lhip", "ltoes", "rankle"), 0.38, "hl"),
    ("plane", ("root", "rhip", "rtoes", "lankle"), 0.38, "hl"),
    ("nplane", ("zero", "y_unit", "y_min", "rankle"), 1.2, "hl"),
    ("nplane", ("zero", "y_unit", "y_min", "lankle"), 1.2, "hl"),
    ("nplane", ("lhip", "rhip", "lankle", "rankle"), 2.1, "hw"),
    ("angle", ("rknee", "rhip", "rknee", "rankle"), (0, 110), None),
    ("angle", ("lknee", "lhip", "lknee", "lankle"), (0, 110), None),
    ("fast", ("rankle",), 2.5, "hl"),
    ("fast", ("lankle",), 2.5, "hl"),
    ("angle", ("neck", "root", "rshoulder", "relbow"), (25, 180), None),
    ("angle", ("neck", "root", "lshoulder", "lelbow"), (25, 180), None),
    ("angle", ("neck", "root", "rhip", "rknee"), (50, 180), None),
    ("angle", ("neck", "root", "lhip", "lknee"), (50, 180), None),
    ("plane", ("rankle", "neck", "lankle", "root"), 0.5, "hl"),
    ("angle", ("neck", "root", "zero", "y_unit"), (70, 110), None),
    ("nplane", ("zero", "minus_y_unit", "y_min", "rwrist"), -1.2, "hl"),
    ("nplane", ("zero", "minus_y_unit", "y_min", "lwrist"), -1.2, "hl"),
    ("fast", ("root",), 2.3, "hl"),
]


def geometric(p, fps, names=BANDAI_21["names"]):
    p = np.asarray(p, np.float64)
    F = p.shape[0]
    dt = 1.0 / fps
    idx = {r: names.index(n) for r, n in ROLE.items()}
    dist = lambda a, b: np.linalg.norm(p[:, idx[a]] - p[:, idx[b]], axis=-1).mean()  # noqa: E731
    lengths = {"hl": dist("lshoulder", "lelbow"), "sw": dist("lshoulder", "rshoulder"), "hw": dist("lhip", "rhip")}
    counts = np.zeros(len(RELATIONS))
    for f in range(1, F):
        def pt(name, g):
            fixed = {"zero": [0, 0, 0], "y_unit": [0, 1, 0], "minus_y_unit": [0, -1, 0],
                     "y_min": [0, p[f, :, 1].min(), 0]}
            return np.array(fixed[name], float) if name in fixed else p[g, idx[name]]
        for k, (kind, q, th, length) in enumerate(RELATIONS):
            cur = [pt(n, f) for n in q]
            prev = [pt(n, f - 1) for n in q]
            t = th * lengths[length] if length else None
            if kind == "move":
                vel = (cur[2] - cur[0]) - (prev[2] - prev[0])
                d = cur[1] - cur[0]
                holds = vel @ d / np.linalg.norm(d) / dt > t
            elif kind == "nmove":
                vel = (cur[3] - cur[0]) - (prev[3] - prev[0])
                n = np.cross(cur[2] - cur[0], cur[1] - cur[0])
                holds = vel @ n / np.linalg.norm(n) / dt > t
            elif kind == "plane":
                n = np.cross(cur[2] - cur[0], cur[1] - cur[0])
                holds = n @ (cur[3] - cur[0]) / np.linalg.norm(n) > t
            elif kind == "nplane":
                n = cur[1] - cur[0]
                holds = n @ (cur[3] - cur[2]) / np.linalg.norm(n) > t
            elif kind == "angle":
                u, w = cur[1] - cur[0], cur[3] - cur[2]
                ang = np.degrees(np.arccos(np.clip(u @ w / (np.linalg.norm(u) * np.linalg.norm(w)), -1, 1)))
                holds = th[0] < ang < th[1]
            else:
                holds = np.linalg.norm(cur[0] - prev[0]) / dt > t
            counts[k] += holds
    return counts / (F - 1)


def normalise(rows, ref):
    std = ref.std(0)
    # a dimension constant in the reference is centred, not scaled by 1e10
    return (rows - ref.mean(0)) / np.where(std < 1e-6, 1.0, std + 1e-10)


def fid(a, b):
    m1, m2 = a.mean(0), b.mean(0)
    s1, s2 = np.cov(a, rowvar=False), np.cov(b, rowvar=False)
    covmean = linalg.sqrtm(s1 @ s2).real
    return float((m1 - m2) @ (m1 - m2) + np.trace(s1) + np.trace(s2) - 2 * np.trace(covmean))


def diversity(rows):
    n = len(rows)
    return float(np.mean([np.linalg.norm(rows[i] - rows[j]) for i in range(n) for j in range(i + 1, n)]))


def multimodality(groups):
    return float(np.mean([diversity(g) for g in groups if len(g) >= 2]))


def synthetic_motion(rng, frames):
    """A motion of the Bandai rig: a standing pose from random bone directions, limbs
    swinging at random rates, the root walking; metres, float32."""
    parents = BANDAI_21["parents"]
    t = np.arange(frames)[:, None] / 30.0
    p = np.zeros((frames, 21, 3))
    p[:, 0] = np.array([0, 0.9, 0]) + np.concatenate([0.8 * t, 0.03 * np.sin(6 * t), 0.3 * t], 1)
    for j in range(1, 21):
        d = rng.normal(0, 1, 3) + (np.array([0, 1.5, 0]) if j < 13 and j != 6 else np.array([0, -1.5, 0]))
        d = 0.15 * d / np.linalg.norm(d)
        swing = rng.uniform(0.02, 0.12) * np.sin(rng.uniform(2, 12) * t + rng.uniform(0, 6, (1, 3)))
        p[:, j] = p[:, parents[j]] + d + swing
    return p.astype(np.float32)


def write_vectors(out):
    from safetensors.numpy import save_file

    rng = np.random.default_rng(11)
    a = [synthetic_motion(rng, 60) for _ in range(4)]
    b = [synthetic_motion(rng, 45) for _ in range(3)]
    ka, kb = np.stack([kinetic(m, 30.0) for m in a]), np.stack([kinetic(m, 30.0) for m in b])
    ga, gb = np.stack([geometric(m, 30.0) for m in a]), np.stack([geometric(m, 30.0) for m in b])
    # FID on feature sets with more rows than dimensions (well-conditioned covariances)
    fa = rng.normal(0, 1, (40, 6)) @ rng.normal(0, 1, (6, 6))
    fb = rng.normal(0.3, 1.2, (50, 6)) @ rng.normal(0, 1, (6, 6))
    # stored as float32 (what the test reads): compute on exactly those values
    fa[:, 5], fb[:, 5] = 0.0, 0.25  # a relation that never holds in the reference
    fa, fb = fa.astype(np.float32).astype(np.float64), fb.astype(np.float32).astype(np.float64)
    na, nb = normalise(fa, fa), normalise(fb, fa)
    ka, kb = ka.astype(np.float32).astype(np.float64), kb.astype(np.float32).astype(np.float64)
    kn = normalise(kb, ka)
    case = {"fps": 30.0, "fid": fid(na, nb), "diversity": diversity(normalise(ka, ka)),
            "multimodality": multimodality([kn[:2], kn[1:]])}
    tensors = {f"a.{i}": m for i, m in enumerate(a)} | {f"b.{i}": m for i, m in enumerate(b)}
    tensors |= {k: v.astype(np.float32) for k, v in
                {"kinetic_a": ka, "kinetic_b": kb, "geometric_a": ga, "geometric_b": gb, "fid_a": fa, "fid_b": fb}.items()}
    save_file(tensors, os.path.join(out, "sets.safetensors"), metadata={"case": json.dumps(case)})
    print(case, "geometric a mean", ga.mean(0).round(2))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--vectors", required=True)
    write_vectors(ap.parse_args().vectors)


if __name__ == "__main__":
    main()
