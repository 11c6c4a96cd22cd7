"""The motion representations of docs/MODEL.md ("Motion channels"), in numpy (data) and torch
(losses, sampling; differentiable).

`root-positions` (format 1's): per frame the root's position, then every other joint relative
to it; 3J channels.

`root-velocity` (for feet and roots): per frame
- the root's planar velocity in its own heading frame, metres per frame (vx, vz): the step
  from this frame to the next, turned by minus this frame's heading;
- the heading change to the next frame, radians (dθ);
- the root's height, metres (y);
- every other joint relative to the root in the root's heading frame (x, y, z);
- one contact channel per contact joint, 1 planted and 0 not (labels: `contact_labels`).
4 + 3(J−1) + len(contacts) channels. The heading θ of a frame is the direction its body faces,
(left hip − right hip) × up, as `data.facing`; θ = atan2(f.x, f.z), so θ = 0 faces +z. A window
is decoded from the origin facing +z: θ_0 = 0, root_0 = (0, y_0, 0), then
θ_{t+1} = θ_t + dθ_t and root_{t+1}.xz = root_t.xz + R(θ_t)·(vx_t, vz_t). The last frame's
velocity and heading change are not used by the decoding of its own window (they lead out of
it).
"""
import numpy as np
import torch

from .data import facing

# The joints whose contact with the floor a `root-velocity` model predicts.
CONTACT_JOINTS = ["Foot_L", "Toes_L", "Foot_R", "Toes_R"]

# Contact labels by height above the joint's own planted height and horizontal speed, with
# hysteresis so that a foot neither flickers in and out at a threshold nor is counted in
# contact through its swing: a joint enters contact below ENTER (metres above its planted
# height, m/s) and leaves it above LEAVE.
ENTER_HEIGHT, ENTER_SPEED = 0.03, 0.30
LEAVE_HEIGHT, LEAVE_SPEED = 0.05, 0.50


def channels_of(cfg):
    rep = cfg.get("representation", {"kind": "root-positions"})
    if rep["kind"] == "root-positions":
        return 3 * cfg["joints"]
    return 4 + 3 * (cfg["joints"] - 1) + len(rep["contacts"])


def heading(positions, left_hip, right_hip):
    """[frames, J, 3] → θ [frames] (0 faces +z)."""
    f = facing(positions, left_hip, right_hip)
    return np.arctan2(f[:, 0], f[:, 2])


def wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


def planted_heights(clips, joints):
    """The height of each contact joint when planted: the 2nd percentile over every frame of
    every clip (the rig's floor is y = 0; its ankles plant 11.7 cm above it)."""
    h = np.concatenate([c["positions"][:, joints, 1] for c in clips])
    return np.percentile(h, 2, axis=0)


def contact_labels(positions, joints, planted, fps):
    """[frames, J, 3] m → [frames, len(joints)] in {0, 1}, by height + horizontal speed with
    hysteresis (ENTER_*, LEAVE_*). Speed at frame t is the central difference (one-sided at
    the ends)."""
    p = positions[:, joints]
    h = p[..., 1] - np.asarray(planted)[None]
    xz = p[..., [0, 2]]
    v = np.gradient(xz, axis=0) * fps if len(p) > 1 else np.zeros_like(xz)
    speed = np.linalg.norm(v, axis=-1)
    enter = (h < ENTER_HEIGHT) & (speed < ENTER_SPEED)
    leave = (h > LEAVE_HEIGHT) | (speed > LEAVE_SPEED)
    out = np.zeros(h.shape)
    state = enter[0].copy()
    for t in range(len(h)):
        state = np.where(state, ~leave[t], enter[t])
        out[t] = state
    return out


def encode(positions, contacts, left_hip, right_hip, next_frame=None):
    """Absolute positions [frames, J, 3] m and contacts [frames, K] → `root-velocity` channels
    [frames, 4 + 3(J−1) + K]. `next_frame` [J, 3], the frame after the window where the clip
    has one, gives the last frame's velocity; without it the last frame repeats the one before."""
    p = np.asarray(positions, np.float64)
    F = len(p)
    ext = p if next_frame is None else np.concatenate([p, np.asarray(next_frame)[None]])
    th = heading(ext, left_hip, right_hip)
    root = ext[:, 0]
    out = np.zeros((F, 4 + 3 * (p.shape[1] - 1) + contacts.shape[1]))
    if len(ext) > 1:
        step = root[1:] - root[:-1]
        c, s = np.cos(th[:-1]), np.sin(th[:-1])
        # R(θ)ᵀ·(dx, dz): R(θ) maps +z onto (sin θ, cos θ)
        vx = c * step[:, 0] - s * step[:, 2]
        vz = s * step[:, 0] + c * step[:, 2]
        dth = wrap(th[1:] - th[:-1])
        n = min(F, len(step))
        out[:n, 0], out[:n, 1], out[:n, 2] = vx[:n], vz[:n], dth[:n]
        if n < F:
            out[n:, :3] = out[n - 1, :3]
    out[:, 3] = p[:, 0, 1]
    rel = p[:, 1:] - p[:, :1]
    c, s = np.cos(th[:F])[:, None], np.sin(th[:F])[:, None]
    local = np.stack([c * rel[..., 0] - s * rel[..., 2], rel[..., 1], s * rel[..., 0] + c * rel[..., 2]], -1)
    out[:, 4:4 + local.shape[1] * 3] = local.reshape(F, -1)
    out[:, 4 + local.shape[1] * 3:] = contacts
    return out


def decode(x, joints, contacts):
    """torch `root-velocity` channels [B, frames, C] (metres, radians: denormalised) →
    positions [B, frames, J, 3] and contacts [B, frames, K] (as stored, not thresholded)."""
    B, F, _ = x.shape
    v, dth, y = x[..., 0:2], x[..., 2], x[..., 3]
    th = torch.cat([torch.zeros_like(dth[:, :1]), torch.cumsum(dth[:, :-1], dim=1)], dim=1)
    c, s = torch.cos(th), torch.sin(th)
    # R(θ)·(vx, vz) = (c vx + s vz, −s vx + c vz)
    wx = c * v[..., 0] + s * v[..., 1]
    wz = -s * v[..., 0] + c * v[..., 1]
    zero = torch.zeros_like(wx[:, :1])
    rx = torch.cat([zero, torch.cumsum(wx[:, :-1], dim=1)], dim=1)
    rz = torch.cat([zero, torch.cumsum(wz[:, :-1], dim=1)], dim=1)
    root = torch.stack([rx, y, rz], dim=-1)
    local = x[..., 4:4 + 3 * (joints - 1)].reshape(B, F, joints - 1, 3)
    c, s = c[..., None], s[..., None]
    world = torch.stack([c * local[..., 0] + s * local[..., 2], local[..., 1],
                         -s * local[..., 0] + c * local[..., 2]], dim=-1)
    pos = torch.cat([root[:, :, None], world + root[:, :, None]], dim=2)
    return pos, x[..., 4 + 3 * (joints - 1):4 + 3 * (joints - 1) + contacts]
