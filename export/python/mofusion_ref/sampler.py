"""The samplers of core/src/diffusion/sampler.rs in float64 PyTorch, with the same noise
stream contract: x_T, [known q(x_T|x0)], then per step: step noise, [known q(x_{t-1}|x0)]."""
import numpy as np
import torch

from .prediction import x0_and_eps
from .rng import Rng


def schedule(cfg):
    d = cfg["diffusion"]
    betas = torch.linspace(d["beta_start"], d["beta_end"], d["steps"], dtype=torch.float64)
    return betas, torch.cumprod(1.0 - betas, 0)


def timesteps(method, cfg):
    T = cfg["diffusion"]["steps"]
    if method["kind"] == "ddpm":
        return list(range(T - 1, -1, -1))
    S, spacing = method["steps"], method["spacing"]
    if spacing == "linspace":
        ts = np.linspace(0, T - 1, S).round()[::-1]
    elif spacing == "leading":
        ts = (np.arange(0, S) * (T // S))[::-1]
    elif spacing == "trailing":
        ts = np.round(np.arange(T, 0, -T / S)) - 1
    else:
        raise ValueError(spacing)
    return [int(t) for t in ts]


def sample(model, cfg, frames, method, seed, context=None, mask=None, guidance=1.0, known=None):
    """Returns (trajectory [S+1, frames, C] float64, timesteps). known = (x0, mask) in
    normalised channels, mask boolean [frames, C]."""
    C = cfg["channels"]
    betas, abar = schedule(cfg)
    ts = timesteps(method, cfg)
    rng = Rng(seed)

    def draw():
        return torch.tensor(rng.normal(frames * C), dtype=torch.float64).view(frames, C)

    def ab(t):
        return torch.tensor(1.0, dtype=torch.float64) if t is None else abar[t]

    prediction = cfg["diffusion"].get("prediction", "epsilon")

    def output_of(x, t):
        """The network output, guided: guidance mixes raw outputs, which is the same mix of
        eps_hat and of x0_hat for every prediction type (each is affine in the output)."""
        tt = torch.tensor([float(t)], dtype=torch.float64)
        if context is None:
            return model(x[None], tt)[0]
        e = model(x[None], tt, context[None], mask[None])[0]
        if guidance != 1.0:
            eu = model(x[None], tt, torch.zeros_like(context)[None], mask[None])[0]
            e = eu + guidance * (e - eu)
        return e

    def replace(x, z, a):
        x0, m = known
        return torch.where(m, a.sqrt() * x0 + (1 - a).sqrt() * z, x)

    x = draw()
    if known is not None:
        x = replace(x, draw(), ab(ts[0]))
    traj = [x.clone()]
    for i, t in enumerate(ts):
        prev = ts[i + 1] if i + 1 < len(ts) else None
        with torch.no_grad():
            out = output_of(x, t)
        z = draw()
        a_t, a_p = abar[t], ab(prev)
        x0, e = x0_and_eps(prediction, out, x, a_t)
        if method["kind"] == "ddim":
            eta = method["eta"]
            sigma = eta * ((1 - a_p) / (1 - a_t)).sqrt() * (1 - a_t / a_p).sqrt()
            dir_ = (1 - a_p - sigma**2).clamp(min=0).sqrt()
            x = a_p.sqrt() * x0 + dir_ * e + sigma * z
        else:
            beta = betas[t]
            c0 = beta * a_p.sqrt() / (1 - a_t)
            ct = (1 - a_p) * (1 - beta).sqrt() / (1 - a_t)
            sd = (beta * (1 - a_p) / (1 - a_t)).sqrt()
            x = c0 * x0 + ct * x + sd * z
        if known is not None:
            x = replace(x, draw(), a_p)
        traj.append(x.clone())
    return torch.stack(traj), ts


def to_positions(x0, mean, std, joints, representation=None):
    """Normalised [frames, C] -> absolute joint positions [frames, J, 3] in metres. For
    `root-positions` (the default) joint 0 is the root's position, the others are stored
    relative to it; `root-velocity` is integrated from the origin facing +z
    (representation.decode)."""
    if representation is not None and representation["kind"] == "root-velocity":
        from .representation import decode

        return decode((x0 * std + mean)[None], joints, len(representation["contacts"]))[0][0]
    m = (x0 * std + mean).view(-1, joints, 3)
    root = m[:, :1, :]
    return torch.cat([root, m[:, 1:, :] + root], dim=1)
