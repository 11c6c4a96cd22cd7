"""The same retargeting problem solved by mink (GMR's IK, on MuJoCo) beside `mofusion
retarget`: body-position error against the targets (mean and p95, per body group), limit
violations, self-collisions and speed.

Both solvers get the same targets (`mofusion retarget … --targets T.json`), weights and start
(mink starts from mofusion's first frame), the URDF's position limits (the MJCF's ranges) and
velocity limits (per control period), and a pull to the rest pose of the same weight. mink
takes `--iterations` QP steps per control frame of dt/iterations each, so its velocity limit
holds per frame as mofusion's does.

Usage: python export/python/robot_peer.py T.json TRAJ.csv --mjcf ROBOT.xml --urdf ROBOT.urdf
       [--iterations 8] [--ours-fps N]
"""

import argparse
import json
import os
import re
import time

import numpy as np

import robot_check

GROUPS = {"legs": ("hip", "knee", "ankle"), "torso": ("pelvis", "torso", "waist"), "arms": ("shoulder", "elbow", "wrist", "hand")}


def group(body):
    for g, keys in GROUPS.items():
        if any(k in body for k in keys):
            return g
    return "other"


def model_with_sites(mjcf, bodies, points):
    import mujoco

    text = open(mjcf).read()
    meshdir = os.path.join(os.path.dirname(os.path.abspath(mjcf)), "meshes")
    text = re.sub(r'meshdir="[^"]*"', f'meshdir="{meshdir}"', text)
    spec = mujoco.MjSpec.from_string(text)
    for k, (b, p) in enumerate(zip(bodies, points)):
        spec.body(b).add_site(name=f"target{k}", pos=p)
    return spec.compile()


def set_qpos(model, data, row, col):
    import mujoco

    data.qpos[0:3] = row[[col["root_x"], col["root_y"], col["root_z"]]]
    data.qpos[3:7] = row[[col["root_qw"], col["root_qx"], col["root_qy"], col["root_qz"]]]
    for j in range(model.njnt):
        if model.jnt_type[j] != mujoco.mjtJoint.mjJNT_FREE:
            data.qpos[model.jnt_qposadr[j]] = row[col[mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j)]]


# a target on the floor (z = 0) at least this heavy is a planted sole corner (mofusion's weight 150)
PLANTED_WEIGHT = 100.0


def errors(model, data, qpos_frames, frames, k):
    """Per frame and target the distance (m) of the body point from its target, the frames with
    a self-collision, and the heights (m) of the planted sole corners above their floor targets."""
    import mujoco

    out = np.zeros((len(frames), k))
    self_frames = 0
    planted = []
    floor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    for f, (q, tf) in enumerate(zip(qpos_frames, frames)):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_collision(model, data)
        pos = np.array(tf["positions"])
        for i in range(k):
            sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, f"target{i}")
            out[f, i] = np.linalg.norm(data.site_xpos[sid] - pos[i])
            if f > 0 and tf["weights"][i] >= PLANTED_WEIGHT and pos[i][2] == 0.0:
                planted.append(data.site_xpos[sid][2])
        self_frames += any(c.dist < 0 and floor not in (c.geom1, c.geom2) for c in data.contact[: data.ncon])
    return out, self_frames, np.array(planted)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("targets")
    ap.add_argument("trajectory")
    ap.add_argument("--mjcf", required=True)
    ap.add_argument("--urdf", required=True)
    ap.add_argument("--iterations", type=int, default=8)
    ap.add_argument("--ours-fps", type=float, default=None, help="mofusion's frames/s (the retarget summary line)")
    a = ap.parse_args()
    import mink
    import mujoco

    spec = json.load(open(a.targets))
    bodies, points, frames = spec["bodies"], spec["points"], spec["frames"]
    k, dt = len(bodies), 1.0 / spec["rate_hz"]
    model = model_with_sites(a.mjcf, bodies, points)
    data = mujoco.MjData(model)
    header, ours = robot_check.read_trajectory(a.trajectory)
    col = {n: i for i, n in enumerate(header)}
    ours_q = []
    for row in ours:
        set_qpos(model, data, row, col)
        ours_q.append(data.qpos.copy())
    n = min(len(frames), len(ours_q))
    frames, ours_q = frames[:n], ours_q[:n]

    conf = mink.Configuration(model, q=ours_q[0])
    tasks = [mink.FrameTask(f"target{i}", "site", position_cost=1.0, orientation_cost=0.0) for i in range(k)]
    posture = mink.PostureTask(model, cost=0.1)
    posture.set_target(np.concatenate([ours_q[0][:7], np.zeros(model.nq - 7)]))
    vel = robot_check.velocity_limits(a.urdf)
    names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(model.njnt)]
    limits = [mink.ConfigurationLimit(model), mink.VelocityLimit(model, {nm: vel[nm] for nm in names if nm in vel})]
    mink_q = [ours_q[0].copy()]
    t0 = time.perf_counter()
    for f in range(1, n):
        pos, w = np.array(frames[f]["positions"]), frames[f]["weights"]
        for i, t in enumerate(tasks):
            t.set_target(mink.SE3.from_translation(pos[i]))
            t.set_position_cost(np.sqrt(w[i]))
        for _ in range(a.iterations):
            v = mink.solve_ik(conf, tasks + [posture], dt / a.iterations, "daqp", damping=1e-4, limits=limits)
            conf.integrate_inplace(v, dt / a.iterations)
        mink_q.append(conf.q.copy())
    seconds = time.perf_counter() - t0
    mink_fps = (n - 1) / seconds

    result = {"frames": n, "iterations": a.iterations, "mink_frames_per_s": mink_fps}
    if a.ours_fps:
        result["mofusion_frames_per_s"] = a.ours_fps
        result["speed_ratio"] = a.ours_fps / mink_fps
    for name, qs in (("mofusion", ours_q), ("mink", mink_q)):
        e, self_frames, planted = errors(model, data, qs, frames, k)
        per = {}
        if planted.size:
            per["planted_corner_height_cm"] = {"mean": float(np.abs(planted).mean() * 100),
                                               "worst": float(np.abs(planted).max() * 100)}
        for g in GROUPS:
            idx = [i for i, b in enumerate(bodies) if group(b) == g]
            if idx:
                v = e[1:, idx].ravel() * 1000
                per[g] = {"mean_mm": float(v.mean()), "p95_mm": float(np.percentile(v, 95))}
        q = np.array(qs)[:, 7:]
        lo, hi = model.jnt_range[1:, 0], model.jnt_range[1:, 1]
        per["position_limit_violations"] = int(((q < lo - 1e-5) | (q > hi + 1e-5)).sum())
        vmax = np.array([vel.get(nm, np.inf) for nm in names[1:]])
        per["velocity_limit_violations"] = int((np.abs(np.diff(q, axis=0)) / dt > vmax * (1 + 1e-6)).sum())
        per["self_collision_frames"] = self_frames
        result[name] = per
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
