"""Render frames of a robot trajectory (`mofusion retarget … -o T.csv`) with MuJoCo, side by
side, to a PNG: what the robot looks like doing the motion.

Usage: MUJOCO_GL=egl python export/python/robot_render.py T.csv --mjcf ROBOT.xml -o out.png
       [--frames 0,30,60,90,120] [--azimuth 120] [--size 320]
"""

import argparse
import os

import numpy as np

import robot_check


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("trajectory")
    ap.add_argument("--mjcf", required=True)
    ap.add_argument("-o", "--output", required=True)
    ap.add_argument("--frames", default="0,30,60,90,120")
    ap.add_argument("--azimuth", type=float, default=120.0)
    ap.add_argument("--size", type=int, default=320)
    a = ap.parse_args()
    os.environ.setdefault("MUJOCO_GL", "egl")
    import mujoco
    from PIL import Image

    model = robot_check.load_model(a.mjcf)
    data = mujoco.MjData(model)
    header, v = robot_check.read_trajectory(a.trajectory)
    col = {n: i for i, n in enumerate(header)}
    renderer = mujoco.Renderer(model, a.size, a.size)
    images = []
    for f in [int(x) for x in a.frames.split(",")]:
        f = min(f, len(v) - 1)
        data.qpos[0:3] = v[f, [col["root_x"], col["root_y"], col["root_z"]]]
        data.qpos[3:7] = v[f, [col["root_qw"], col["root_qx"], col["root_qy"], col["root_qz"]]]
        for j in range(model.njnt):
            if model.jnt_type[j] != mujoco.mjtJoint.mjJNT_FREE:
                data.qpos[model.jnt_qposadr[j]] = v[f, col[mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j)]]
        mujoco.mj_forward(model, data)
        cam = mujoco.MjvCamera()
        cam.lookat[:] = data.qpos[0:3]
        cam.lookat[2] = 0.6
        cam.distance, cam.azimuth, cam.elevation = 2.2, a.azimuth, -10.0
        renderer.update_scene(data, cam)
        images.append(renderer.render())
    Image.fromarray(np.concatenate(images, axis=1)).save(a.output)
    print(f"{a.output}: frames {a.frames} of {a.trajectory}")


if __name__ == "__main__":
    main()
