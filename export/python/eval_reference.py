"""Reference implementation of `mofusion eval`'s kinematic metrics (runtime/src/eval.rs), in
numpy float64, from their definitions:

- bone-length std: per bone, the (population) standard deviation of its length over time,
  mean over bones, mm;
- bone-length error, given rest offsets: per bone |mean length - |rest offset||, the mean
  over bones and the worst bone, mm;
- left/right asymmetry: |len(b) - len(mirror b)| over sided bones and frames, mm;
- foot slide: contacts of the foot joints (names with foot, toe or ankle) by height above the
  joint's planted height and horizontal speed with hysteresis (mofusion_ref.representation's
  thresholds); per contact step (>= 3 contact frames of one joint) the joint's horizontal path
  during it, cm: the mean, the worst and the number of steps. Planted heights: given (a
  reference set's 2nd percentile), else the motion's own 2nd percentile per joint;
- below floor: how far a foot joint goes below its planted height, cm;
- jitter: mean |third time difference| * fps^3 over joints and frames, m/s^3; of the root
  alone and of the other joints;
- signature: root speed (m/s), forward lean (degrees of the root -> neck line from vertical,
  towards the facing direction), hand and foot lift (the 95th minus the 5th percentile of
  the higher hand's / foot's height, m). The facing direction comes from the first left/right
  pair of the root's children (the hips).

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

from mofusion_ref.representation import contact_labels  # noqa: E402

MIN_STEP_FRAMES = 3


def feet_of(names):
    return [i for i, n in enumerate(names) if any(k in n.lower() for k in ("foot", "toe", "ankle"))]


def planted_heights(motions, feet):
    """The 2nd percentile of each foot joint's height over every frame of `motions`."""
    h = np.concatenate([np.asarray(m, np.float64)[:, feet, 1] for m in motions])
    return np.percentile(h, 2, axis=0)


def contact_steps(c):
    """[(k, first, end)] of every run of >= MIN_STEP_FRAMES contact frames of column k."""
    out = []
    for k in range(c.shape[1]):
        t = 0
        while t < len(c):
            if c[t, k]:
                u = t
                while u < len(c) and c[u, k]:
                    u += 1
                if u - t >= MIN_STEP_FRAMES:
                    out.append((k, t, u))
                t = u
            else:
                t += 1
    return out


def hips_of(parents, mirror):
    """The first left/right pair among the root's children."""
    for j in range(len(parents)):
        if parents[j] == 0 and mirror[j] != j:
            return j, mirror[j]
    return None


def signature(p, fps, parents, mirror, names):
    lower = [n.lower() for n in names]
    root = p[:, 0, [0, 2]]
    speed = float(np.linalg.norm(np.diff(root, axis=0), axis=-1).mean() * fps) if len(p) > 1 else 0.0
    hips = hips_of(parents, mirror)
    neck = next((j for j, n in enumerate(lower) if "neck" in n), None)
    lean = float("nan")
    if hips is not None and neck is not None:
        across = p[:, hips[0]] - p[:, hips[1]]
        fwd = np.stack([-across[:, 2], np.zeros(len(p)), across[:, 0]], -1)
        fwd = fwd / np.maximum(np.linalg.norm(fwd, axis=-1, keepdims=True), 1e-9)
        up = p[:, neck] - p[:, 0]
        lean = float(np.degrees(np.arctan2((up * fwd).sum(-1), up[:, 1])).mean())

    def lift(joints):
        if not joints:
            return float("nan")
        h = p[:, joints, 1].max(1)
        return float(np.percentile(h, 95) - np.percentile(h, 5))

    hands = [j for j, n in enumerate(lower) if "hand" in n]
    ankles = [j for j, n in enumerate(lower) if "foot" in n or "ankle" in n]
    return {"speed_m_s": speed, "lean_deg": lean, "hand_lift_m": lift(hands), "foot_lift_m": lift(ankles)}


def kinematics(p, fps, parents, mirror, names, planted=None, rest=None):
    """p [frames, J, 3] metres -> dict of the metrics; `rest` [J, 3] rest offsets (metres) for
    the bone-length error."""
    p = np.asarray(p, np.float64)
    J = p.shape[1]
    bones = [j for j in range(1, J) if parents[j] >= 0]
    length = np.stack([np.linalg.norm(p[:, j] - p[:, parents[j]], axis=-1) for j in range(J) if j in bones], 1)
    index = {j: k for k, j in enumerate(bones)}
    bone_std = 1000.0 * length.std(0).mean()
    if rest is not None:
        error = np.abs(length.mean(0) - np.linalg.norm(np.asarray(rest, np.float64)[bones], axis=-1))
        bone_error, bone_error_worst = 1000.0 * error.mean(), 1000.0 * error.max()
    sided = [j for j in bones if mirror[j] != j]
    asym = 1000.0 * np.mean([np.abs(length[:, index[j]] - length[:, index[mirror[j]]]) for j in sided]) if sided else 0.0
    feet = feet_of(names)
    planted = planted_heights([p], feet) if planted is None else np.asarray(planted, np.float64)
    c = contact_labels(p, feet, planted, fps)
    slides = [100.0 * np.linalg.norm(np.diff(p[t:u, feet[k]][:, [0, 2]], axis=0), axis=-1).sum()
              for k, t, u in contact_steps(c)]
    below = max(0.0, -100.0 * float((p[:, feet, 1] - planted[None]).min()))
    jerk = np.linalg.norm(p[3:] - 3 * p[2:-1] + 3 * p[1:-2] - p[:-3], axis=-1) * fps ** 3
    long = len(p) > 3
    out = {"bone_std_mm": bone_std, "asymmetry_mm": asym,
           **({"bone_error_mm": bone_error, "bone_error_worst_mm": bone_error_worst} if rest is not None else {}),
           "foot_slide_cm": float(np.mean(slides)) if slides else 0.0,
           "foot_slide_worst_cm": float(np.max(slides)) if slides else 0.0,
           "contact_steps": float(len(slides)), "below_floor_cm": below,
           "jitter_m_s3": float(jerk.mean()) if long else 0.0,
           "jitter_root_m_s3": float(jerk[:, 0].mean()) if long else 0.0,
           "jitter_limbs_m_s3": float(jerk[:, 1:].mean()) if long else 0.0}
    out.update(signature(p, fps, parents, mirror, names))
    return out


def stepping(frames=120, fps=30.0, slide=0.012):
    """A made-up walk on the Bandai rig with planted feet: the root moves at 1.2 m/s leaning
    forward; each foot joint alternates a stance that slides `slide` m and a swing that lifts
    it 12 cm, the hands swing; everything else sits at fixed offsets from the root."""
    names, parents = BANDAI_21["names"], BANDAI_21["parents"]
    rng = np.random.default_rng(3)
    off = rng.normal(0, 0.08, (21, 3)) + np.array([0, 0.3, 0])
    for j, n in enumerate(names):
        side = 0.1 if n.endswith("_L") else -0.1 if n.endswith("_R") else 0.0
        off[j, 0] = side + 0.02 * off[j, 0]
    off[names.index("Neck")] = [0.0, 0.5, 0.1]
    t = np.arange(frames) / fps
    p = np.zeros((frames, 21, 3))
    p[:, 0] = np.stack([0.02 * np.sin(4 * t), 0.95 + 0.02 * np.sin(8 * t), 1.2 * t], -1)
    for j in range(1, 21):
        p[:, j] = p[:, 0] + off[j]
    period = 30  # frames per stride of one foot: 18 in stance, 12 in swing
    for j, n in enumerate(names):
        if not n.startswith(("Foot", "Toes")):
            continue
        phase = 0 if n.endswith("_L") else period // 2
        low = 0.117 if n.startswith("Foot") else 0.042
        z0 = 1.2 * period / fps
        for f in range(frames):
            k, r = divmod(f + phase, period)
            if r < 18:  # stance: planted at the stride's spot, sliding a little forward
                z, y = k * z0 + slide * r / 17, low
            else:
                s = (r - 18) / 12
                z, y = k * z0 + slide + (z0 - slide) * s, low + 0.12 * np.sin(np.pi * s)
            p[f, j] = [off[j, 0] + p[f, 0, 0], y, z - phase * 1.2 / fps + 0.1]
    for n, w in (("Hand_L", 0.0), ("Hand_R", np.pi)):
        p[:, names.index(n), 1] += 0.15 * np.sin(2 * np.pi * t + w)
    return p


def write_vectors(out):
    """Synthetic motions of the Bandai rig (a stretchy one, a short one, and a walk whose
    planted feet slide 1.2 cm a step) with their metrics: the test holds the Rust numbers to
    these."""
    from safetensors.numpy import save_file

    rng = np.random.default_rng(7)
    # rest offsets for the bone-length error: a skeleton of its own (its own generator, so
    # the motions stay those of the vectors made before it)
    rest = np.random.default_rng(8).normal(0, 0.2, (21, 3)).astype(np.float32)
    os.makedirs(out, exist_ok=True)
    for name, frames in (("wobbly", 90), ("short", 5), ("stepping", 120)):
        t = np.arange(frames)[:, None, None] / 30.0
        base = rng.normal(0, 0.3, (1, 21, 3)) + np.array([0, 0.5, 0])
        p = base + 0.05 * np.sin(7 * t + rng.uniform(0, 6, (1, 21, 3))) + np.array([1.2, 0, 0.3]) * t
        if name == "stepping":
            p = stepping(frames)
        p = p.astype(np.float32)
        m = kinematics(p, 30.0, BANDAI_21["parents"], BANDAI_21["mirror"], BANDAI_21["names"], rest=rest)
        save_file({"positions": p, "rest_offsets": rest}, os.path.join(out, f"{name}.safetensors"),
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
