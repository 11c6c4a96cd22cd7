"""The training loaders on the real files of ../shared/data (run by hand: the CI has no Python):

    python export/python/test_loaders.py

- HumanML3D (`humanml3d/new_joints_012314.npy`, 170 frames at 20 fps, 22 joints): resampled to
  30 fps, y up (the root ~0.84 m above the lowest joint), rigid bones (SMPL's kinematic tree).
- The Bandai BVH folder: 174 clips of 21 joints at 30 fps in metres, rigid bones.
"""
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from mofusion_ref.config import BANDAI_21  # noqa: E402
from mofusion_ref.data import load_bvh_folder, load_humanml3d  # noqa: E402

DATA = os.path.join(os.path.dirname(os.path.abspath(__file__)), "../../../shared/data")
# HumanML3D's 22-joint tree (SMPL without the hands)
SMPL22_PARENTS = [-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19]


def bone_std_mm(p, parents):
    return max(np.linalg.norm(p[:, j] - p[:, q], axis=-1).std() * 1000 for j, q in enumerate(parents) if q >= 0)


def test_humanml3d():
    clips = load_humanml3d(os.path.join(DATA, "humanml3d"), 30.0)
    assert [c["name"] for c in clips] == ["012314"], clips
    p = clips[0]["positions"]
    assert p.shape == (254, 22, 3), p.shape  # 169 / 20 s · 30 + 1 frames
    height = (p[:, 0, 1] - p[:, :, 1].min(1)).mean()
    assert 0.7 < height < 1.0, height
    worst = bone_std_mm(p, SMPL22_PARENTS)
    assert worst < 5.0, worst  # linear resampling shortens turning bones by a few mm
    native = load_humanml3d(os.path.join(DATA, "humanml3d"), 20.0)[0]["positions"]
    assert native.shape == (170, 22, 3) and bone_std_mm(native, SMPL22_PARENTS) < 0.01
    print(f"HumanML3D: {p.shape}, root {height:.3f} m up, worst bone-length std {worst:.2f} mm at 30 fps, "
          f"{bone_std_mm(native, SMPL22_PARENTS):.4f} mm at its own 20 fps")


def test_bandai():
    clips = load_bvh_folder(os.path.join(DATA, "bandai-namco-1/data"), BANDAI_21["names"], 30.0)
    assert len(clips) == 174
    worst = max(bone_std_mm(c["positions"], BANDAI_21["parents"]) for c in clips[::10])
    assert worst < 0.01, worst
    assert all(c["content"] and c["style"] for c in clips)
    print(f"Bandai: {len(clips)} clips, worst bone-length std {worst:.5f} mm")


if __name__ == "__main__":
    test_humanml3d()
    test_bandai()
    print("ok")
