"""BVH reading and forward kinematics (numpy, float64).

A BVH joint's local transform is a translation (its position channels when it has them, else
its OFFSET) followed by the rotations in the order its CHANNELS list them (intrinsic: the
rotation matrix is the product in channel order, e.g. Rz·Rx·Ry for `Zrotation Xrotation
Yrotation`). World positions: p_j = R_parent · t_j + p_parent, R_j = R_parent · R_local.
"""
import numpy as np


class Bvh:
    """names [J]; parents [J] (-1 for the root); offsets [J, 3]; channels: per joint a list of
    channel names; motion [frames, sum of channels] as in the file; frame_time seconds."""

    def __init__(self, names, parents, offsets, channels, motion, frame_time):
        self.names, self.parents, self.offsets = names, parents, np.asarray(offsets, float)
        self.channels, self.motion, self.frame_time = channels, motion, frame_time

    @property
    def fps(self):
        return 1.0 / self.frame_time


def read_bvh(path):
    with open(path) as f:
        tokens = f.read().split()
    if not tokens or tokens[0] != "HIERARCHY":
        raise ValueError(f"{path}: not a BVH file (no HIERARCHY)")
    i = 1
    names, parents, offsets, channels = [], [], [], []
    stack = []
    end_site = False
    while True:
        tok = tokens[i]
        if tok in ("ROOT", "JOINT"):
            names.append(tokens[i + 1])
            parents.append(stack[-1] if stack else -1)
            offsets.append(None)
            channels.append([])
            i += 2
        elif tok == "End":
            end_site = True
            i += 2
        elif tok == "{":
            stack.append(-2 if end_site else len(names) - 1)
            i += 1
        elif tok == "}":
            stack.pop()
            end_site = False
            i += 1
            if not stack:
                break
        elif tok == "OFFSET":
            xyz = [float(v) for v in tokens[i + 1:i + 4]]
            if stack[-1] >= 0:
                offsets[stack[-1]] = xyz
            i += 4
        elif tok == "CHANNELS":
            n = int(tokens[i + 1])
            channels[stack[-1]] = tokens[i + 2:i + 2 + n]
            i += 2 + n
        else:
            raise ValueError(f"{path}: unexpected token {tok!r} in HIERARCHY")
    # parents recorded the index on the stack, where an End Site is -2: joints only nest in joints
    assert tokens[i] == "MOTION", f"{path}: no MOTION section"
    frames = int(tokens[i + 2])
    assert tokens[i + 3] == "Frame" and tokens[i + 4] == "Time:"
    frame_time = float(tokens[i + 5])
    values = np.array(tokens[i + 6:], dtype=np.float64)
    width = sum(len(c) for c in channels)
    if values.size != frames * width:
        raise ValueError(f"{path}: {values.size} motion values, expected {frames} x {width}")
    return Bvh(names, parents, offsets, channels, values.reshape(frames, width), frame_time)


def _axis_rotation(axis, degrees):
    """[frames] degrees -> [frames, 3, 3] rotations about x, y or z."""
    a = np.radians(degrees)
    c, s = np.cos(a), np.sin(a)
    r = np.zeros(a.shape + (3, 3))
    i = "XYZ".index(axis)
    j, k = (i + 1) % 3, (i + 2) % 3
    r[:, i, i] = 1.0
    r[:, j, j], r[:, j, k], r[:, k, j], r[:, k, k] = c, -s, s, c
    return r


def forward_kinematics(bvh):
    """World joint positions [frames, J, 3] in the file's units."""
    frames = bvh.motion.shape[0]
    J = len(bvh.names)
    pos = np.zeros((frames, J, 3))
    rot = np.zeros((frames, J, 3, 3))
    col = 0
    for j in range(J):
        t = np.broadcast_to(bvh.offsets[j], (frames, 3)).copy()
        r = np.broadcast_to(np.eye(3), (frames, 3, 3)).copy()
        for ch in bvh.channels[j]:
            v = bvh.motion[:, col]
            col += 1
            if ch.endswith("position"):
                t[:, "XYZ".index(ch[0])] = v
            elif ch.endswith("rotation"):
                r = r @ _axis_rotation(ch[0], v)
            else:
                raise ValueError(f"unknown channel {ch}")
        p = bvh.parents[j]
        if p < 0:
            pos[:, j], rot[:, j] = t, r
        else:
            pos[:, j] = np.einsum("fab,fb->fa", rot[:, p], t) + pos[:, p]
            rot[:, j] = rot[:, p] @ r
    return pos


def select_joints(bvh, positions, names):
    """positions [frames, J_file, 3] -> [frames, len(names), 3] in the order of `names`; the
    error lists every name the file lacks."""
    missing = [n for n in names if n not in bvh.names]
    if missing:
        raise ValueError(f"joints not in the BVH: {', '.join(missing)}")
    return positions[:, [bvh.names.index(n) for n in names]]
