"""Retarget 20 generated motions (10 prompts × 2 seeds, 4 s) and 10 real Bandai-Namco clips to
a robot with `mofusion retarget`, replay each in MuJoCo (`robot_check.py`) and solve the same
targets with mink (`robot_peer.py`); print the totals the robot issue's acceptance asks for.

Usage: python export/python/robot_bench.py --mofusion target/release/mofusion \
         --mjcf …/g1_29dof_rev_1_0.xml --urdf robots/unitree_g1/g1_29dof_rev_1_0.urdf \
         --robot g1 --clips …/bandai-namco-1/data --out target/robot-bench
"""

import argparse
import glob
import json
import os
import re
import subprocess
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
PROMPTS = ["walks happily", "runs normally", "bows normally", "dashes forward normally", "waves goodbye with one hand normally",
           "kicks normally", "punches normally", "walks backwards normally", "walks to the left normally", "dances normally"]


def run(cmd):
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode:
        sys.exit(f"{' '.join(cmd)}: {r.stderr}")
    return r.stdout


def corners(peer, who):
    """A solver's worst planted sole corner height (cm) in one motion (0 where none is planted)."""
    return peer[who].get("planted_corner_height_cm", {"worst": 0.0})["worst"]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--mofusion", default="target/release/mofusion")
    ap.add_argument("--robot", default="g1")
    ap.add_argument("--mjcf", required=True)
    ap.add_argument("--urdf", required=True)
    ap.add_argument("--clips", required=True, help="a folder of Bandai-Namco .bvh clips")
    ap.add_argument("--out", default="target/robot-bench")
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    motions = []
    for p in PROMPTS:
        for seed in (1, 2):
            path = os.path.join(a.out, "-".join(p.split()[:3]) + f"-{seed}.npy")
            run([a.mofusion, "generate", "--prompt", f"a person {p}", "--seconds", "4", "--seed", str(seed), "-q", "-o", path])
            motions.append(("generated", path))
    clips = sorted(glob.glob(os.path.join(a.clips, "*.bvh")))
    contents = {}
    for c in clips:
        contents.setdefault(os.path.basename(c).split("_")[1], c)
    motions += [("real", c) for c in list(contents.values())[:10]]
    rows = []
    for kind, m in motions:
        stem = os.path.join(a.out, os.path.splitext(os.path.basename(m))[0] + "-" + a.robot)
        line = run([a.mofusion, "retarget", m, "--robot", a.robot, "-o", stem + ".csv", "--targets", stem + ".targets.json"])
        fps = float(re.search(r"\(([0-9.]+) frames/s\)", line).group(1))
        check = json.loads(run([sys.executable, os.path.join(HERE, "robot_check.py"), stem + ".csv", "--mjcf", a.mjcf, "--urdf", a.urdf, "--json"]))
        peer = json.loads(run([sys.executable, os.path.join(HERE, "robot_peer.py"), stem + ".targets.json", stem + ".csv",
                               "--mjcf", a.mjcf, "--urdf", a.urdf, "--ours-fps", str(fps)]))
        rows.append({"kind": kind, "motion": m, "check": check, "peer": peer})
        print(f"{os.path.basename(m)}: {fps:.0f} frames/s ({peer['speed_ratio']:.0f}× mink); limits {check['position_limit_violations']}/"
              f"{check['velocity_limit_violations']}; planted sole worst {check['contact_height_cm']['worst']:.2f} cm; "
              f"(mink's planted corners worst {corners(peer, 'mink'):.2f} cm); "
              f"self-collision frames {peer['mofusion']['self_collision_frames']} (mink {peer['mink']['self_collision_frames']})", flush=True)
    json.dump(rows, open(os.path.join(a.out, "results.json"), "w"), indent=1)
    print("\ntotals over", len(rows), "motions (", sum(r["kind"] == "real" for r in rows), "real )")
    print("position / velocity limit violations:", sum(r["check"]["position_limit_violations"] for r in rows), "/",
          sum(r["check"]["velocity_limit_violations"] for r in rows), "(mink:",
          sum(r["peer"]["mink"]["position_limit_violations"] for r in rows), "/", sum(r["peer"]["mink"]["velocity_limit_violations"] for r in rows), ")")
    print("planted sole height, worst: %.2f cm" % max(r["check"]["contact_height_cm"]["worst"] for r in rows))
    within = lambda who, cm: sum(corners(r["peer"], who) <= cm for r in rows)
    print("planted sole corners' height off their floor targets, motions whose worst is within 1 / 0.5 cm: mofusion",
          within("mofusion", 1.0), "/", within("mofusion", 0.5), ", mink", within("mink", 1.0), "/", within("mink", 0.5))
    for g in ("legs", "torso", "arms"):
        for s in ("mean_mm", "p95_mm"):
            o = np.mean([r["peer"]["mofusion"][g][s] for r in rows])
            k = np.mean([r["peer"]["mink"][g][s] for r in rows])
            print(f"{g} {s}: mofusion {o:.1f}, mink {k:.1f}")
    print("self-collision frames: mofusion", sum(r["peer"]["mofusion"]["self_collision_frames"] for r in rows), "mink",
          sum(r["peer"]["mink"]["self_collision_frames"] for r in rows))
    print("speed: mofusion %.0f frames/s median, %.0f× mink (median)" % (np.median([r["peer"]["mofusion_frames_per_s"] for r in rows]),
                                                                   np.median([r["peer"]["speed_ratio"] for r in rows])))


if __name__ == "__main__":
    main()
