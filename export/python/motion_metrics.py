"""What people see in a motion, measured the same way on generated and real clips (numpy; the
reference for `mofusion eval`'s figures of the model issue).

Every function takes absolute joint positions [frames, J, 3] in metres, y up, at `fps`, with
the Bandai-Namco 21-joint rig's names (mofusion_ref.config.BANDAI_21).

- `foot_slide_cm`: contacts detected by height + speed with hysteresis
  (mofusion_ref.representation.contact_labels, against the real data's planted heights); for
  each contact step (a run of ≥ 3 contact frames of one contact joint) the horizontal path the
  joint travels during it, in cm. A foot that skates while it is low still enters contact: the
  speed bounds (0.3 m/s in, 0.5 out) are above a skate's speed and below a swing's.
- `jitter`: mean |d³p/dt³| (m/s³) of the root and, apart, of the other joints.
- `bone_std_mm`: each bone's length's standard deviation over the frames, mean over bones, mm.
- `bone_error_mm`: the worst bone's |mean length − its length in `rest`| (a real clip's bone
  lengths; the rig's are the same in every clip), mm: a bone held at the wrong length.
- `below_floor_cm`: how far any contact joint goes below its planted height, cm (0 if never).
- `signature`: root speed (m/s), forward lean (degrees of the hips → neck line from vertical,
  towards the facing direction), hand lift and foot lift (m above their rest height: the
  95th percentile of the higher hand's height minus its 5th, and of the feet's).
"""
import numpy as np

from mofusion_ref.config import BANDAI_21
from mofusion_ref.data import facing
from mofusion_ref.representation import CONTACT_JOINTS, contact_labels

NAMES = BANDAI_21["names"]
PARENTS = BANDAI_21["parents"]
CONTACTS = [NAMES.index(n) for n in CONTACT_JOINTS]
# The rig's planted heights (representation.planted_heights over dataset-1 and -2's training
# clips; the floor is y = 0): Foot_L, Toes_L, Foot_R, Toes_R.
PLANTED = np.array([0.1174, 0.0422, 0.1174, 0.0425])


def contact_steps(p, fps=30.0, min_frames=3):
    """[(joint k, first frame, end frame)] of every contact step."""
    c = contact_labels(p, CONTACTS, PLANTED, fps)
    out = []
    for k in range(c.shape[1]):
        t = 0
        while t < len(c):
            if c[t, k]:
                u = t
                while u < len(c) and c[u, k]:
                    u += 1
                if u - t >= min_frames:
                    out.append((k, t, u))
                t = u
            else:
                t += 1
    return out


def foot_slide_cm(p, fps=30.0):
    """Per contact step, the horizontal path of the joint (cm): a list."""
    out = []
    for k, t, u in contact_steps(p, fps):
        xz = p[t:u, CONTACTS[k]][:, [0, 2]]
        out.append(100.0 * np.linalg.norm(np.diff(xz, axis=0), axis=-1).sum())
    return out


def jitter(p, fps=30.0):
    """(root, limbs) mean |jerk| in m/s³."""
    j = np.diff(p, n=3, axis=0) * fps ** 3
    n = np.linalg.norm(j, axis=-1)
    return float(n[:, 0].mean()), float(n[:, 1:].mean())


def bone_std_mm(p):
    b = np.linalg.norm(p[:, 1:] - p[:, PARENTS[1:]], axis=-1)
    return float(1000.0 * b.std(axis=0).mean())


def bone_lengths(p):
    """[frames, J-1] every bone's length."""
    return np.linalg.norm(p[:, 1:] - p[:, PARENTS[1:]], axis=-1)


def bone_error_mm(p, rest):
    return float(1000.0 * np.abs(bone_lengths(p).mean(axis=0) - bone_lengths(rest[None])[0]).max())


def below_floor_cm(p):
    h = p[:, CONTACTS, 1] - PLANTED[None]
    return float(max(0.0, -100.0 * h.min()))


def signature(p, fps=30.0):
    root = p[:, 0, [0, 2]]
    speed = float(np.linalg.norm(np.diff(root, axis=0), axis=-1).mean() * fps)
    lh, rh = NAMES.index("UpperLeg_L"), NAMES.index("UpperLeg_R")
    f = facing(p, lh, rh)
    up = p[:, NAMES.index("Neck")] - p[:, 0]
    fwd = (up * f).sum(-1)
    lean = float(np.degrees(np.arctan2(fwd, up[:, 1])).mean())
    hands = np.maximum(p[:, NAMES.index("Hand_L"), 1], p[:, NAMES.index("Hand_R"), 1])
    feet = np.maximum(p[:, NAMES.index("Foot_L"), 1], p[:, NAMES.index("Foot_R"), 1])
    lift = lambda h: float(np.percentile(h, 95) - np.percentile(h, 5))  # noqa: E731
    return {"speed": speed, "lean": lean, "hand_lift": lift(hands), "foot_lift": lift(feet)}
