"""Motion data sets for training, as absolute joint positions [frames, J, 3] in metres, y up,
at the model's frame rate, plus the labels each set has.

- `load_bvh_folder`: any folder of BVH files (forward kinematics, cm → m, resampled to `fps`),
  joints picked by the config's skeleton names; Bandai-Namco's JSON labels when they are there.
- `load_humanml3d`: HumanML3D's published layout (`new_joints/NAME.npy` [frames, 22, 3] at
  20 fps, `texts/NAME.txt` lines `caption#tokens#from#to`).
- `load_aistpp`: AIST++'s published layout (`keypoints3d/NAME.pkl` with `keypoints3d_optim`
  [frames, 17, 3] cm at 60 fps; music `wav/MUSIC.wav`, MUSIC the `m…` field of NAME).

The motion representation of `docs/MODEL.md` (root position, other joints relative to it) is
made by `to_channels`; `canonical` moves a window to start at the origin facing +z.
"""
import glob
import json
import os
import pickle
import re

import numpy as np

from .bvh import forward_kinematics, read_bvh, select_joints


def resample(positions, fps_in, fps_out):
    """Linear interpolation in time: [frames, J, 3] at fps_in -> at fps_out."""
    if abs(fps_in - fps_out) < 1e-3 * fps_out:
        return positions
    n = positions.shape[0]
    duration = (n - 1) / fps_in
    m = int(np.floor(duration * fps_out + 1e-9)) + 1
    t = np.arange(m) * fps_in / fps_out
    i0 = np.clip(np.floor(t).astype(int), 0, n - 1)
    i1 = np.clip(i0 + 1, 0, n - 1)
    w = (t - i0)[:, None, None]
    return positions[i0] * (1 - w) + positions[i1] * w


def _labels(root):
    """Bandai-Namco's id → name tables (cfg/content_label.txt, cfg/style_label.txt), or None."""
    out = {}
    for key, file in (("content", "content_label.txt"), ("style", "style_label.txt")):
        path = os.path.join(os.path.dirname(root.rstrip("/")), "cfg", file)
        if not os.path.exists(path):
            return None
        with open(path) as f:
            # names carry the data set's prefix (`dataset-1_walk`, `dataset-2_walk`): the bare
            # name is the label, so both sets share their common contents and styles
            out[key] = [re.sub(r"^dataset-\d+_", "", line.strip()) for line in f if line.strip()]
    return out


def load_bvh_folder(folder, skeleton_names, fps, unit=0.01):
    """Every `*.bvh` of `folder` → list of clips {name, positions [frames, J, 3] m, content,
    style} (labels None without the Bandai JSON). `unit` is metres per file unit (cm: 0.01)."""
    labels = _labels(folder)
    clips = []
    for path in sorted(glob.glob(os.path.join(folder, "*.bvh"))):
        bvh = read_bvh(path)
        pos = select_joints(bvh, forward_kinematics(bvh), skeleton_names) * unit
        clip = {"name": os.path.basename(path)[:-4], "positions": resample(pos, bvh.fps, fps),
                "content": None, "style": None}
        meta = path[:-4] + ".json"
        if labels and os.path.exists(meta):
            with open(meta) as f:
                ids = json.load(f)
            clip["content"] = labels["content"][ids["content"]]
            clip["style"] = labels["style"][ids["style"]]
        clips.append(clip)
    if not clips:
        raise FileNotFoundError(f"no .bvh files in {folder}")
    return clips


def load_humanml3d(root, fps, names=None):
    """HumanML3D: clips {name, positions [frames, 22, 3] m, texts [captions]}; `names` limits
    the clips read (default: every file of new_joints/, or the `new_joints_NAME.npy` files of
    `root` itself, the layout of a single-clip sample)."""
    joint_dir = os.path.join(root, "new_joints")
    if os.path.isdir(joint_dir):
        path_of = lambda name: os.path.join(joint_dir, name + ".npy")  # noqa: E731
        found = sorted(os.path.basename(p)[:-4] for p in glob.glob(os.path.join(joint_dir, "*.npy")))
    else:
        path_of = lambda name: os.path.join(root, f"new_joints_{name}.npy")  # noqa: E731
        found = sorted(os.path.basename(p)[len("new_joints_"):-4] for p in glob.glob(os.path.join(root, "new_joints_*.npy")))
    if names is None:
        names = found
    if not names:
        raise FileNotFoundError(f"no HumanML3D joints in {root} (new_joints/*.npy or new_joints_*.npy)")
    clips = []
    for name in names:
        pos = np.load(path_of(name)).astype(np.float64)
        if pos.ndim != 3 or pos.shape[1:] != (22, 3):
            raise ValueError(f"{name}: HumanML3D joints are [frames, 22, 3], got {list(pos.shape)}")
        texts = []
        tpath = os.path.join(root, "texts", name + ".txt")
        if os.path.exists(tpath):
            with open(tpath) as f:
                texts = [line.split("#")[0].strip() for line in f if line.strip()]
        clips.append({"name": name, "positions": resample(pos, 20.0, fps), "texts": texts})
    return clips


def load_aistpp(root, fps, names=None):
    """AIST++: clips {name, positions [frames, 17, 3] m, music (path of the wav)}."""
    kp_dir = os.path.join(root, "keypoints3d")
    if names is None:
        names = sorted(os.path.basename(p)[:-4] for p in glob.glob(os.path.join(kp_dir, "*.pkl")))
    clips = []
    for name in names:
        with open(os.path.join(kp_dir, name + ".pkl"), "rb") as f:
            data = pickle.load(f)
        pos = np.asarray(data.get("keypoints3d_optim", data.get("keypoints3d")), np.float64)
        if pos.ndim != 3 or pos.shape[1:] != (17, 3):
            raise ValueError(f"{name}: AIST++ keypoints are [frames, 17, 3], got {list(pos.shape)}")
        music = next((p for p in name.split("_") if p.startswith("m")), None)
        clips.append({"name": name, "positions": resample(pos * 0.01, 60.0, fps),
                      "music": os.path.join(root, "wav", f"{music}.wav") if music else None})
    return clips


def facing(positions, left_hip, right_hip):
    """[frames, J, 3] → the unit facing direction [frames, 3] in the ground plane: left × up."""
    across = positions[:, left_hip] - positions[:, right_hip]
    # (ax, ay, az) × (0, 1, 0) = (−az, 0, ax): a body whose left is +x faces +z
    fwd = np.stack([-across[:, 2], np.zeros(len(across)), across[:, 0]], axis=-1)
    return fwd / np.maximum(np.linalg.norm(fwd, axis=-1, keepdims=True), 1e-9)


def canonical(window, left_hip, right_hip):
    """Translate a window [frames, J, 3] so that its first root position is on the origin (the
    height is kept) and rotate it about y so that its first frame faces +z."""
    w = window - np.array([window[0, 0, 0], 0.0, window[0, 0, 2]])
    f = facing(w[:1], left_hip, right_hip)[0]
    angle = np.arctan2(f[0], f[2])  # rotate by −angle about y brings f onto +z
    c, s = np.cos(-angle), np.sin(-angle)
    rot = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    return w @ rot.T


def mirror(window, mirror_map):
    """Left ↔ right: x negated (the lateral axis of a window facing +z) and joints swapped."""
    out = window[:, mirror_map].copy()
    out[..., 0] *= -1
    return out


def to_channels(positions):
    """[frames, J, 3] absolute → [frames, 3J]: the root's position, then each other joint
    relative to the root (docs/MODEL.md)."""
    rel = positions.copy()
    rel[:, 1:] -= positions[:, :1]
    return rel.reshape(len(positions), -1)
