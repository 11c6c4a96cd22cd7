"""Check a robot trajectory (what `mofusion retarget` writes, .csv) in MuJoCo, kinematically.

For each frame the trajectory's root pose and joint angles are set as `qpos`, forward
kinematics and collision detection run (no dynamics), and the script reports:
- position-limit violations (joint ranges of the MJCF) and velocity-limit violations (the
  URDF's `<limit velocity>`), counted per joint-frame, with a 1e-5 tolerance (the MJCF's ranges are the URDF's rounded);
- the feet at their contacts: the height of the lowest sole point while `contact_BODY` is 1
  (cm), and their slide: the horizontal path of the foot body per contact run (cm per step);
- floor penetration: the lowest point of any collision geometry below z = 0 (cm), frames
  with penetration > 1 cm;
- self-collisions: frames with a contact between two robot geometries, and the pairs.

Usage: python export/python/robot_check.py TRAJ.csv --mjcf ROBOT.xml --urdf ROBOT.urdf [--json]
"""

import argparse
import csv
import json
import os
import re
import sys
import tempfile
import xml.etree.ElementTree as ET

import numpy as np


def load_model(mjcf):
    import mujoco

    text = open(mjcf).read()
    meshdir = os.path.join(os.path.dirname(os.path.abspath(mjcf)), "meshes")
    text = re.sub(r'meshdir="[^"]*"', f'meshdir="{meshdir}"', text)
    # a floor to measure penetration against, where the file has none
    if 'name="floor"' not in text:
        text = text.replace("<worldbody>", '<worldbody>\n<geom name="floor" type="plane" size="0 0 1"/>', 1)
    with tempfile.NamedTemporaryFile("w", suffix=".xml", delete=False) as f:
        f.write(text)
    try:
        return mujoco.MjModel.from_xml_path(f.name)
    finally:
        os.unlink(f.name)


def velocity_limits(urdf):
    out = {}
    for j in ET.parse(urdf).getroot().iter("joint"):
        lim = j.find("limit")
        if lim is not None and lim.get("velocity") is not None:
            out[j.get("name")] = float(lim.get("velocity"))
    return out


def read_trajectory(path):
    with open(path) as f:
        rows = list(csv.reader(f))
    header, values = rows[0], np.array([[float(v) for v in r] for r in rows[1:]])
    return header, values


def runs(flags):
    out, start = [], None
    for i, on in enumerate(list(flags) + [False]):
        if on and start is None:
            start = i
        elif not on and start is not None:
            out.append((start, i))
            start = None
    return out


def replay(model, v, col, joints, hinge, free, foot_ids, sole_geoms, floor):
    """Each row of the trajectory posed in MuJoCo (kinematics and collisions only): the joint
    angles, each foot's position and its sole's lowest point, the lowest point of any collision
    shape, the frames with a self-collision and the body pairs that collide."""
    import mujoco

    data = mujoco.MjData(model)
    feet = list(foot_ids)
    n = len(v)
    q = np.zeros((n, len(hinge)))
    foot_pos = {f: np.zeros((n, 3)) for f in feet}
    sole_low = {f: np.zeros(n) for f in feet}
    lowest = np.zeros(n)
    self_frames, pairs = 0, {}
    for i in range(n):
        if free:
            a = model.jnt_qposadr[free[0]]
            data.qpos[a:a + 3] = v[i, [col["root_x"], col["root_y"], col["root_z"]]]
            data.qpos[a + 3:a + 7] = v[i, [col["root_qw"], col["root_qx"], col["root_qy"], col["root_qz"]]]
        for k, j in enumerate(hinge):
            data.qpos[model.jnt_qposadr[j]] = q[i, k] = v[i, col[joints[j]]]
        mujoco.mj_kinematics(model, data)
        mujoco.mj_collision(model, data)
        low = np.inf
        for g in range(model.ngeom):
            if g == floor or not (model.geom_contype[g] or model.geom_conaffinity[g]):
                continue
            low = min(low, geom_bottom(model, data, g))
        lowest[i] = low
        for f in feet:
            foot_pos[f][i] = data.xpos[foot_ids[f]]
            sole_low[f][i] = min(geom_bottom(model, data, g) for g in sole_geoms[f]) if sole_geoms[f] else data.xpos[foot_ids[f]][2]
        hit = False
        for c in data.contact[: data.ncon]:
            if floor in (c.geom1, c.geom2) or c.dist >= 0:
                continue
            hit = True
            b1 = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, model.geom_bodyid[c.geom1])
            b2 = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, model.geom_bodyid[c.geom2])
            key = tuple(sorted((b1, b2)))
            pairs[key] = pairs.get(key, 0) + 1
        self_frames += hit
    return q, foot_pos, sole_low, lowest, self_frames, pairs


def check(traj, mjcf, urdf):
    import mujoco

    header, v = read_trajectory(traj)
    model = load_model(mjcf)
    col = {name: i for i, name in enumerate(header)}
    t = v[:, col["time_s"]]
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 1.0
    joints = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(model.njnt)]
    free = [j for j in range(model.njnt) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE]
    hinge = [j for j in range(model.njnt) if model.jnt_type[j] != mujoco.mjtJoint.mjJNT_FREE]
    missing = [joints[j] for j in hinge if joints[j] not in col]
    if missing:
        sys.exit(f"{traj}: no column for MJCF joints {missing}")
    vel = velocity_limits(urdf)
    floor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    feet = [h[len("contact_"):] for h in header if h.startswith("contact_")]
    foot_ids = {f: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f) for f in feet}
    # the sole points: a foot body's collision spheres (G1's, or those urdf_to_mjcf.py puts at
    # H1's sole corners beside its foot shapes), else its collision geoms
    def sole(b):
        shapes = [g for g in range(model.ngeom) if model.geom_bodyid[g] == b and model.geom_contype[g]]
        return [g for g in shapes if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE] or shapes
    sole_geoms = {f: sole(b) for f, b in foot_ids.items()}
    q, foot_pos, sole_low, lowest, self_frames, pairs = replay(model, v, col, joints, hinge, free, foot_ids, sole_geoms, floor)
    n = len(v)
    lo = np.array([model.jnt_range[j][0] for j in hinge])
    hi = np.array([model.jnt_range[j][1] for j in hinge])
    limited = np.array([bool(model.jnt_limited[j]) for j in hinge])
    # 1e-5 rad: the MJCF's ranges are the URDF's rounded to 5 decimals
    pos_viol = int((((q < lo - 1e-5) | (q > hi + 1e-5)) & limited).sum())
    vmax = np.array([vel.get(joints[j], np.inf) for j in hinge])
    speed = np.abs(np.diff(q, axis=0)) / dt
    vel_viol = int((speed > vmax * (1 + 1e-6)).sum())
    contact_height, slides = [], []
    for f in feet:
        flags = v[:, col["contact_" + f]] > 0.5
        contact_height.extend(sole_low[f][flags].tolist())
        for a, b in runs(flags):
            p = foot_pos[f][a:b, :2]
            slides.append(100 * float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()) if b - a > 1 else 0.0)
    ch = np.array(contact_height) if contact_height else np.zeros(1)
    return {
        "frames": n,
        "rate_hz": 1 / dt,
        "position_limit_violations": pos_viol,
        "velocity_limit_violations": vel_viol,
        "max_speed_over_limit": float(np.max(speed / vmax)) if len(speed) else 0.0,
        "contact_height_cm": {"mean": 100 * float(np.mean(np.abs(ch))), "worst": 100 * float(np.max(np.abs(ch)))},
        "foot_slide_cm_per_step": {"mean": float(np.mean(slides)) if slides else 0.0, "worst": float(np.max(slides)) if slides else 0.0, "steps": len(slides)},
        "lowest_point_cm": 100 * float(lowest.min()),
        "penetration_frames_over_1cm": int((lowest < -0.01).sum()),
        "self_collision_frames": self_frames,
        "self_collision_pairs": {f"{a}|{b}": c for (a, b), c in sorted(pairs.items(), key=lambda x: -x[1])[:8]},
    }


def geom_bottom(model, data, g):
    """The lowest z of geometry g: exact for spheres, capsules and boxes' corners, the
    vertices of a mesh."""
    import mujoco

    pos, mat = data.geom_xpos[g], data.geom_xmat[g].reshape(3, 3)
    size, kind = model.geom_size[g], model.geom_type[g]
    if kind == mujoco.mjtGeom.mjGEOM_SPHERE:
        return pos[2] - size[0]
    if kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
        return pos[2] - abs(mat[2, 2]) * size[1] - size[0]
    if kind == mujoco.mjtGeom.mjGEOM_MESH:
        m = model.geom_dataid[g]
        a, c = model.mesh_vertadr[m], model.mesh_vertnum[m]
        verts = model.mesh_vert[a:a + c]
        return float((pos + verts @ mat.T)[:, 2].min())
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * size[:3]
    return float((pos + corners @ mat.T)[:, 2].min())


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("trajectory", nargs="+")
    ap.add_argument("--mjcf", required=True)
    ap.add_argument("--urdf", required=True)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--require-within-limits", action="store_true",
                    help="exit 1 unless every frame is inside the position and velocity limits and no planted foot is more than 1 cm off the floor")
    a = ap.parse_args()
    bad = []
    for t in a.trajectory:
        r = check(t, a.mjcf, a.urdf)
        print(json.dumps({"trajectory": t, **r}) if a.json else f"{t}: {json.dumps(r, indent=1)}")
        if r["position_limit_violations"] or r["velocity_limit_violations"] or r["contact_height_cm"]["worst"] > 1.0:
            bad.append(t)
    if a.require_within_limits and bad:
        sys.exit(f"outside the limits or feet off the floor: {bad}")


if __name__ == "__main__":
    main()
