"""What a long generation does over time: the root's speed every 3 s and how many times the head
dips more than 12 cm below its highest (a bow), for the model issue's long-motion bars (a 12 s
bow bows once; a 12 s walk keeps its speed within 10 %).

    mofusion generate MODEL --prompt "a person bows normally" --seconds 12 --seed 1 -o bow.npy
    python export/python/long_motion.py bow.npy walk.npy
"""
import sys

import numpy as np

FPS = 30.0
SEGMENT = 90  # frames: 3 s


def report(path):
    p = np.load(path)
    p = p.reshape(p.shape[0], -1, 3)
    v = np.linalg.norm(np.diff(p[:, 0, [0, 2]], axis=0), axis=1) * FPS
    speeds = [v[i:i + SEGMENT].mean() for i in range(0, len(v), SEGMENT)]
    head = p[:, :, 1].max(1)
    down = head - head.max() < -0.12
    dips = int(down[0]) + int(np.sum(down[1:] & ~down[:-1]))
    spread = (max(speeds) - min(speeds)) / max(min(speeds), 1e-9)
    print(f"{path}: speed per 3 s {' '.join(f'{s:.2f}' for s in speeds)} m/s (spread {100 * spread:.0f} %); "
          f"head dips > 12 cm: {dips}")


if __name__ == "__main__":
    for f in sys.argv[1:]:
        report(f)
