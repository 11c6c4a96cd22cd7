"""Train a MoFusion denoiser on CPU (paper §3.3; ../shared/design/MODEL.md "Training").

    python export/python/train.py --data ../shared/data/bandai-namco-1/data \
        --conditioning text --features target/train/text-features.safetensors \
        --out target/train/text --steps 40000 --threads 2
    python export/python/train.py ... --resume        # continues from OUT/last.pt

Loss: L = L_da + abar_t * (lambda_s L_s + lambda_a L_a + lambda_m L_m + lambda_v L_v), with
- L_da the squared error of the network output against its target (eps, x0 or v, as the
  config's `diffusion.prediction` says), in normalised channels;
- x0_hat the re-parameterised estimate, turned into joint positions in metres, and
- L_s the temporal variance of every bone's length (skeleton consistency, m^2),
- L_b the squared error of every bone's length against the data's (m^2; off unless
  --lambda-b: L_s holds a length still but not at its value, and x0_hat's hands, whose
  positions vary most, regress toward their mean, which shortens the forearms by 4-5 cm),
- L_a the left/right bone-length difference |BL(j) - BL(mirror j)| (symmetry, m),
- L_m = |x0_hat - x0|^2 of the positions (the paper's ground-truth term, m^2),
- L_v = |d/dt x0_hat - d/dt x0|^2 of the positions (smoothness, m^2 per frame^2).
Random windows of `window_frames` (shorter clips are held at their last frame), each moved
to start at the origin facing +z, mirrored with probability 1/2; condition dropout replaces
the features by zeros (what guidance's null condition feeds the model). AdamW with a linear
warm-up then cosine decay, EMA weights. OUT/last.pt (everything to resume) every
`--checkpoint-minutes`, OUT/best.pt (EMA weights + stats, the lowest held-out loss), losses
in OUT/log.csv, OUT/config.json. Deterministic given --seed and --threads.
"""
import argparse
import copy
import csv
import json
import math
import os
import sys
import time

import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from mofusion_ref import MoFusionUNet  # noqa: E402
from mofusion_ref.config import BANDAI_21, named_config  # noqa: E402
from mofusion_ref import representation  # noqa: E402
from mofusion_ref.data import load_bvh_folder  # noqa: E402
from mofusion_ref.rest_pose import rest_offsets  # noqa: E402
from mofusion_ref.prediction import target, x0_and_eps  # noqa: E402
from train_data import MusicFeatures, Windows, batch_context, load_features  # noqa: E402,F401

# Held out from training for evaluation. Dataset-1: one clip of each 15-style content (a style
# it is seen with elsewhere), plus a second walk. Dataset-2 (`held_out`): the last take of
# every content × style, which the other takes of the same pair are seen with.
HELD_OUT_1 = [
    "dataset-1_bow_sad_001", "dataset-1_bye_proud_001", "dataset-1_byebye_feminine_001",
    "dataset-1_dash_old_001", "dataset-1_guide_active_001", "dataset-1_run_happy_001",
    "dataset-1_walk_angry_002", "dataset-1_walk_giant_002", "dataset-1_walk-back_childish_001",
    "dataset-1_walk-left_tired_001", "dataset-1_walk-right_masculinity_001",
]


HELD_OUT = HELD_OUT_1  # the card scripts of the dataset-1 models


def held_out(clips):
    """Names of the held-out clips among `clips`: HELD_OUT_1, and the highest-numbered take of
    each dataset-2 content × style that has more than one."""
    out = {c["name"] for c in clips if c["name"] in HELD_OUT_1}
    takes = {}
    for c in clips:
        if c["name"].startswith("dataset-2_"):
            takes.setdefault((c["content"], c["style"]), []).append(c["name"])
    for names in takes.values():
        if len(names) > 1:
            out.add(max(names))
    return out


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--data", required=True, help="folders of BVH files (Bandai-Namco layout), comma-separated")
    p.add_argument("--representation", choices=["root-positions", "root-velocity"], default="root-velocity",
                   help="motion channels (docs/MODEL.md): today's absolute root, or velocity + heading + contacts")
    p.add_argument("--out", required=True)
    p.add_argument("--conditioning", choices=["none", "text", "audio"], default="text")
    p.add_argument("--features", help="text features (text_features.py) for --conditioning text, "
                   "music log-mel features (beat_music.py) for --conditioning audio")
    p.add_argument("--prediction", choices=["epsilon", "sample", "v"], default="sample")
    p.add_argument("--dim", type=int, default=64)
    p.add_argument("--mults", default="1,2,4")
    p.add_argument("--context-dim", type=int, default=128)
    p.add_argument("--heads", type=int, default=4)
    p.add_argument("--groups", type=int, default=8)
    p.add_argument("--window", type=int, default=120)
    p.add_argument("--no-level0-skip", action="store_true", help="Diffuser's up path alone (ablation)")
    p.add_argument("--batch", type=int, default=16)
    p.add_argument("--steps", type=int, default=40000)
    p.add_argument("--minutes", type=float, default=0.0, help="stop after this wall time (0: no limit)")
    p.add_argument("--lr", type=float, default=3e-4)
    p.add_argument("--warmup", type=int, default=500)
    p.add_argument("--weight-decay", type=float, default=0.01)
    p.add_argument("--ema", type=float, default=0.999)
    p.add_argument("--cond-dropout", type=float, default=0.1)
    # the kinematic terms are in metres: these weights bring each to ~1e-2 for a 1 cm error
    p.add_argument("--lambda-s", type=float, default=100.0)
    p.add_argument("--lambda-b", type=float, default=0.0, help="bone lengths against the data's (L_b)")
    p.add_argument("--lambda-a", type=float, default=1.0)
    p.add_argument("--lambda-m", type=float, default=1.0)
    p.add_argument("--lambda-v", type=float, default=10.0)
    # foot-contact consistency: a contact joint the model calls planted does not move (m^2 per frame^2)
    p.add_argument("--lambda-fc", type=float, default=100.0)
    p.add_argument("--fc-mask", choices=["predicted", "data"], default="predicted",
                   help="where the foot-contact term holds a foot still: where x0_hat calls it planted (EDGE), "
                        "or where the training clip's labels do (also catches a creeping foot the model calls lifted)")
    # planted-foot anchoring: where the clip's labels plant a contact joint, its distance from where
    # that contact began (m^2): a slow creep that a per-frame velocity term hardly sees adds up here
    p.add_argument("--lambda-anchor", type=float, default=0.0)
    # planted feet's velocity against the clip's own (m^2 per frame^2), where the clip's labels plant
    # them: a standing foot's sub-millimetre wobble, which the velocity term of every joint (L_v)
    # hardly weighs, without fighting a real walk's planted foot that still rolls
    p.add_argument("--lambda-fv", type=float, default=0.0)
    p.add_argument("--no-kinematic", action="store_true", help="L_da alone (ablation)")
    p.add_argument("--balance", type=float, default=0.0,
                   help="draw contents more evenly: a window's chance over its content's window count^BALANCE "
                        "(0: as recorded, 1: every content alike)")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--checkpoint-minutes", type=float, default=5.0)
    p.add_argument("--eval-every", type=int, default=1000)
    p.add_argument("--resume", action="store_true")
    p.add_argument("--init", help="start from a best.pt's EMA weights with a fresh optimizer and schedule: how a "
                   "later sitting goes on from a committed checkpoint (models/candidates/) when OUT/last.pt is gone")
    return p.parse_args(argv)


def make_config(a, stats_channels):
    cfg = named_config("small", a.conditioning)
    cfg["name"] = f"bandai-{a.conditioning}"
    cfg["dim"], cfg["mults"] = a.dim, [int(m) for m in a.mults.split(",")]
    cfg["heads"], cfg["groups"], cfg["window_frames"] = a.heads, a.groups, a.window
    if a.conditioning != "none":
        cfg["conditioning"]["context_dim"] = a.context_dim
    cfg["diffusion"]["prediction"] = a.prediction
    cfg["level0_skip"] = not a.no_level0_skip
    cfg["diffusion"]["cond_dropout"] = a.cond_dropout
    if a.representation == "root-velocity":
        names = cfg["skeleton"]["names"]
        cfg["representation"] = {"kind": "root-velocity",
                                 "hips": [names.index("UpperLeg_L"), names.index("UpperLeg_R")],
                                 "contacts": [names.index(n) for n in representation.CONTACT_JOINTS]}
        cfg["channels"] = representation.channels_of(cfg)
    assert cfg["channels"] == stats_channels
    return cfg


class Kinematics:
    """Positions in metres from normalised channels, and the paper's kinematic terms."""

    def __init__(self, cfg, mean, std, fc_mask="predicted", anchor=False):
        self.fc_mask = fc_mask
        self.anchor = anchor
        sk = cfg["skeleton"]
        self.J = cfg["joints"]
        rep = cfg.get("representation", {"kind": "root-positions"})
        self.contacts = rep.get("contacts")
        self.mean, self.std = mean, std
        self.child = torch.arange(1, self.J)
        self.parent = torch.tensor(sk["parents"][1:])
        mirror_ = sk["mirror"]
        # bone b joins joint b+1 to its parent; its mirror is the bone of the mirrored joint
        self.mirror_bone = torch.tensor([mirror_[j] - 1 for j in range(1, self.J)])

    def positions(self, x):
        if self.contacts is not None:
            return representation.decode(x * self.std + self.mean, self.J, len(self.contacts))[0]
        m = (x * self.std + self.mean).view(x.shape[0], x.shape[1], self.J, 3)
        root = m[:, :, :1]
        return torch.cat([root, m[:, :, 1:] + root], dim=2)

    def bones(self, p):
        return (p[:, :, self.child] - p[:, :, self.parent]).norm(dim=-1)  # [B, F, J-1]

    def losses(self, x0_hat, x0):
        p, q = self.positions(x0_hat), self.positions(x0)
        bl = self.bones(p)
        l_s = bl.var(dim=1).mean(dim=-1)
        l_b = ((bl - self.bones(q)) ** 2).mean(dim=(1, 2))
        l_a = (bl - bl[:, :, self.mirror_bone]).abs().mean(dim=(1, 2))
        l_m = ((p - q) ** 2).sum(-1).mean(dim=(1, 2))
        dv = (p[:, 1:] - p[:, :-1]) - (q[:, 1:] - q[:, :-1])
        l_v = (dv ** 2).sum(-1).mean(dim=(1, 2))
        l_fc = torch.zeros_like(l_v)
        l_anchor = torch.zeros_like(l_v)
        l_fv = torch.zeros_like(l_v)
        if self.contacts is not None:
            planted_data = representation.decode(x0 * self.std + self.mean, self.J, len(self.contacts))[1] > 0.5
            dfv = (dv[:, :, self.contacts] ** 2).sum(-1)
            l_fv = (dfv * planted_data[:, :-1]).mean(dim=(1, 2))
        if self.contacts is not None and self.anchor:
            planted = representation.decode(x0 * self.std + self.mean, self.J, len(self.contacts))[1] > 0.5
            l_anchor = anchor_loss(p[:, :, self.contacts], planted)
        if self.contacts is not None:
            # EDGE's foot-contact term: where the model's own x0_hat calls a joint planted, its
            # velocity is pushed to zero (the mask is not differentiated)
            src = x0 if self.fc_mask == "data" else x0_hat
            planted = (representation.decode(src * self.std + self.mean, self.J, len(self.contacts))[1] > 0.5)
            foot = p[:, :, self.contacts]
            fv = ((foot[:, 1:] - foot[:, :-1]) ** 2).sum(-1)
            l_fc = (fv * planted[:, :-1].detach()).mean(dim=(1, 2))
        return l_s, l_a, l_m, l_v, l_fc, l_anchor, l_b, l_fv


def anchor_loss(foot, planted):
    """Mean squared distance (m^2) of each planted foot frame from the foot's position at the
    first frame of its contact span. foot [B, F, K, 3], planted [B, F, K] (bool, not
    differentiated)."""
    B, F, K = planted.shape
    prev = torch.cat([torch.zeros_like(planted[:, :1]), planted[:, :-1]], dim=1)
    idx = torch.arange(F).view(1, F, 1).expand(B, F, K)
    starts = torch.where(planted & ~prev, idx, torch.zeros_like(idx))
    anchor = torch.cummax(starts, dim=1).values
    at_start = torch.gather(foot, 1, anchor.unsqueeze(-1).expand(B, F, K, 3))
    d = ((foot - at_start) ** 2).sum(-1)
    return (d * planted.float()).mean(dim=(1, 2))


def lr_at(step, a):
    if step < a.warmup:
        return a.lr * (step + 1) / a.warmup
    progress = min((step - a.warmup) / max(a.steps - a.warmup, 1), 1.0)
    return a.lr * (0.1 + 0.9 * 0.5 * (1 + math.cos(math.pi * progress)))


def compute_loss(model, kin, x0, t, abar, ctx, mask, a, gen):
    eps = torch.randn(x0.shape, generator=gen)
    ab = abar[t].float()[:, None, None]
    x_t = ab.sqrt() * x0 + (1 - ab).sqrt() * eps
    out = model(x_t, t.double(), ctx, mask) if ctx is not None else model(x_t, t.double())
    pred = a.prediction
    l_da = ((out - target(pred, x0, eps, ab)) ** 2).mean(dim=(1, 2))
    x0_hat, _ = x0_and_eps(pred, out, x_t, ab)
    l_s, l_a, l_m, l_v, l_fc, l_anchor, l_b, l_fv = kin.losses(x0_hat, x0)
    kinematic = (l_s * a.lambda_s + a.lambda_a * l_a + a.lambda_m * l_m + a.lambda_v * l_v + a.lambda_fc * l_fc
                 + a.lambda_anchor * l_anchor + a.lambda_b * l_b + a.lambda_fv * l_fv)
    w = 0.0 if a.no_kinematic else ab[:, 0, 0]
    total = (l_da + w * kinematic).mean()
    parts = {"l_da": l_da.mean(), "l_s": l_s.mean(), "l_a": l_a.mean(), "l_m": l_m.mean(), "l_v": l_v.mean(),
             "l_fc": l_fc.mean(), "l_anchor": l_anchor.mean(), "l_b": l_b.mean(), "l_fv": l_fv.mean()}
    return total, parts, l_da


def load_clips(a):
    """Every clip of --data, split into training and held-out clips; with root velocity, each
    clip's contact labels (the planted heights from the training clips)."""
    names = BANDAI_21["names"]
    clips = [c for folder in a.data.split(",") for c in load_bvh_folder(folder, names, 30.0)]
    held_names = held_out(clips)
    train = [c for c in clips if c["name"] not in held_names]
    held = [c for c in clips if c["name"] in held_names]
    if any(c["name"].startswith("dataset-1_") for c in clips):
        assert set(HELD_OUT_1) <= held_names, "a held-out clip of dataset-1 is missing from --data"
    contacts = None
    if a.representation == "root-velocity":
        contacts = [names.index(n) for n in representation.CONTACT_JOINTS]
        planted = representation.planted_heights(train, contacts)
        for c in clips:
            c["contacts"] = representation.contact_labels(c["positions"], contacts, planted, 30.0)
    return clips, train, held, contacts


def statistics(a, train, contacts):
    """The channels' mean and std over the training windows (both mirror images), seeded."""
    stat_rng = np.random.default_rng(12345)
    sampler = Windows(train, a.window, BANDAI_21, stat_rng, contacts=contacts)
    sample = np.stack([sampler.window_of(c, s, m) for c in train
                       for s in range(0, max(len(c["positions"]) - a.window, 0) + 1, 15) for m in (0, 1)])
    flat = sample.reshape(-1, sample.shape[-1])
    mean = torch.tensor(flat.mean(0), dtype=torch.float32)
    # a floor keeps near-constant channels from being blown up; per-frame root velocities and
    # heading changes are small numbers by nature and get a lower one
    floor = 1e-2 if contacts is None else 1e-3
    std = torch.tensor(np.maximum(flat.std(0), floor), dtype=torch.float32)
    return mean, std


def start_from(a, model, ema, opt, data_rng, gen, windows, mean, std):
    """Resume OUT/last.pt (--resume), or start from --init's EMA weights, or from scratch;
    returns the step, the best held-out loss and the minutes already trained (in seconds)."""
    step, best, elapsed_before = 0, float("inf"), 0.0
    last = os.path.join(a.out, "last.pt")
    if a.resume and os.path.exists(last):
        ck = torch.load(last, weights_only=False)
        model.load_state_dict(ck["model"])
        ema.load_state_dict(ck["ema"])
        opt.load_state_dict(ck["optimizer"])
        step, best, elapsed_before = ck["step"], ck["best"], ck["elapsed"]
        data_rng.bit_generator.state = ck["data_rng"]
        gen.set_state(ck["gen"])
        windows.rng = data_rng
        print(f"resumed at step {step} ({elapsed_before / 60:.1f} min)")
    elif a.init:
        ck = torch.load(a.init, weights_only=False)
        # best.pt carries the data statistics beside the weights; they must be the ones this
        # run computed, or the weights would be read in another normalisation
        init = {k: v.float() for k, v in ck["ema"].items()}
        for k, ours in (("stats.mean", mean), ("stats.std", std)):
            theirs = init.pop(k)
            if not torch.allclose(theirs, ours, rtol=1e-3, atol=1e-3):
                raise SystemExit(f"--init {a.init}: its {k} differs from this data's; same --data and "
                                 "--representation as the run that wrote it?")
        model.load_state_dict(init)
        ema.load_state_dict(init)
        print(f"initialised from {a.init} (its step {ck['step']}, held-out loss {ck['val']:.4f})")
    return step, best, elapsed_before


def validation(a, held, texts, contacts, mean, std, T, kin, abar):
    """The held-out loss of the EMA weights on fixed windows, noise and timesteps (64, t spread
    over 0..T): the mean, its parts and the mean per quarter of t."""
    val_rng = np.random.default_rng(999)
    val_windows = Windows(held, a.window, BANDAI_21, val_rng, texts, contacts)
    val = [val_windows.draw() for _ in range(64)]
    val_x0 = (torch.tensor(np.stack([v[0] for v in val]), dtype=torch.float32) - mean) / std
    val_sent = [v[1] for v in val]
    val_t = torch.arange(64) * T // 64

    def validate(ema):
        g = torch.Generator().manual_seed(4242)
        ctx, mask = (batch_context(val_sent, texts, 0.0, g) if texts is not None else (None, None))
        with torch.no_grad():
            _, parts, l_da = compute_loss(ema, kin, val_x0, val_t, abar, ctx, mask, a, g)
        bins = {f"val_t{lo}": l_da[(val_t >= lo) & (val_t < lo + 250)].mean().item() for lo in (0, 250, 500, 750)}
        return l_da.mean().item(), parts, bins

    return validate


LOG_COLUMNS = ["step", "minutes", "lr", "loss", "l_da", "l_s", "l_a", "l_m", "l_v", "l_fc", "val", "val_t0",
               "val_t250", "val_t500", "val_t750", "val_l_s", "val_l_m", "val_l_fc", "l_anchor", "val_l_anchor",
               "l_b", "val_l_b", "l_fv", "val_l_fv"]


def log_row(step, minutes, lr, running, n, v, vparts, bins):
    """A row of OUT/log.csv (LOG_COLUMNS): the running means of the training terms, the held-out loss and parts."""
    return ([step, f"{minutes:.2f}", f"{lr:.3g}"]
            + [f"{running[k] / n:.5g}" for k in ("loss", "l_da", "l_s", "l_a", "l_m", "l_v", "l_fc")]
            + [f"{v:.5g}"] + [f"{bins[k]:.5g}" for k in ("val_t0", "val_t250", "val_t500", "val_t750")]
            + [f"{vparts[k].item():.4g}" for k in ("l_s", "l_m", "l_fc")]
            + [f"{running['l_anchor'] / n:.4g}", f"{vparts['l_anchor'].item():.4g}"]
            + [f"{running['l_b'] / n:.4g}", f"{vparts['l_b'].item():.4g}"]
            + [f"{running['l_fv'] / n:.4g}", f"{vparts['l_fv'].item():.4g}"])


def train_step(a, model, ema, opt, kin, windows, texts, mean, std, abar, T, step, gen):
    """One optimiser step on a batch of random windows, then the EMA weights (copied during
    the warm-up); returns the loss and its parts."""
    batch = [windows.draw() for _ in range(a.batch)]
    x0 = (torch.tensor(np.stack([b[0] for b in batch]), dtype=torch.float32) - mean) / std
    t = torch.randint(0, T, (a.batch,), generator=gen)
    ctx, mask = (batch_context([b[1] for b in batch], texts, a.cond_dropout, gen)
                 if texts is not None else (None, None))
    for group in opt.param_groups:
        group["lr"] = lr_at(step, a)
    loss, parts, _ = compute_loss(model, kin, x0, t, abar, ctx, mask, a, gen)
    opt.zero_grad(set_to_none=True)
    loss.backward()
    torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
    opt.step()
    # from scratch the EMA copies the weights through the warm-up; from --init it holds the
    # initial weights and averages from the first step (copying would trade the committed EMA
    # for the fresh optimiser's noisier weights: the held-out loss rose 0.165 -> 0.176)
    decay = 0.0 if step < a.warmup and not a.init else a.ema
    with torch.no_grad():
        for pe, pm in zip(ema.parameters(), model.parameters()):
            pe.mul_(decay).add_(pm.detach(), alpha=1 - decay)
    return loss, parts


def main(argv=None):
    a = parse_args(argv)
    torch.set_num_threads(a.threads)
    os.makedirs(a.out, exist_ok=True)
    clips, train, held, contacts = load_clips(a)
    texts = {"text": lambda: load_features(a.features), "audio": lambda: MusicFeatures(a.features),
             "none": lambda: None}[a.conditioning]()
    mean, std = statistics(a, train, contacts)
    cfg = make_config(a, mean.shape[-1])
    cfg["skeleton"]["offsets"] = rest_offsets(clips, cfg["skeleton"])  # the BVH writer's rest pose
    with open(os.path.join(a.out, "config.json"), "w") as f:
        json.dump({**cfg, "stats": {"mean": mean.tolist(), "std": std.tolist()}}, f)

    torch.manual_seed(a.seed)
    model = MoFusionUNet(cfg).float()
    ema = copy.deepcopy(model).eval()
    for p in ema.parameters():
        p.requires_grad_(False)
    opt = torch.optim.AdamW(model.parameters(), lr=a.lr, weight_decay=a.weight_decay)
    kin = Kinematics(cfg, mean, std, a.fc_mask, a.lambda_anchor > 0)
    d = cfg["diffusion"]
    betas = torch.linspace(d["beta_start"], d["beta_end"], d["steps"], dtype=torch.float64)
    abar = torch.cumprod(1 - betas, 0)
    T = d["steps"]

    data_rng = np.random.default_rng(a.seed)
    gen = torch.Generator().manual_seed(a.seed)
    windows = Windows(train, a.window, BANDAI_21, data_rng, texts, contacts, a.balance)
    shares = sorted(windows.content_shares().items(), key=lambda kv: kv[1])
    print("contents drawn (rarest first): " + ", ".join(f"{k} {v:.1%}" for k, v in shares))
    step, best, elapsed_before = start_from(a, model, ema, opt, data_rng, gen, windows, mean, std)
    n_params = sum(p.numel() for p in model.parameters())
    print(f"{cfg['name']}: {n_params:,} parameters; {len(train)} training clips, {len(held)} held out")
    validate = validation(a, held, texts, contacts, mean, std, T, kin, abar)

    log_path = os.path.join(a.out, "log.csv")
    new_log = not (a.resume and os.path.exists(log_path))
    log = open(log_path, "w" if new_log else "a", newline="")
    writer = csv.writer(log)
    if new_log:
        writer.writerow(LOG_COLUMNS)
    start = time.time()
    last_ck = start
    running = {}
    last = os.path.join(a.out, "last.pt")

    def save():
        state = {"model": model.state_dict(), "ema": ema.state_dict(), "optimizer": opt.state_dict(),
                 "step": step, "best": best, "elapsed": elapsed_before + time.time() - start,
                 "data_rng": data_rng.bit_generator.state, "gen": gen.get_state(), "config": cfg}
        tmp = last + ".tmp"
        torch.save(state, tmp)
        os.replace(tmp, last)

    while step < a.steps:
        if a.minutes and elapsed_before + time.time() - start > a.minutes * 60:
            break
        loss, parts = train_step(a, model, ema, opt, kin, windows, texts, mean, std, abar, T, step, gen)
        step += 1
        for k, v in {"loss": loss.item(), **{k: v.item() for k, v in parts.items()}}.items():
            running[k] = running.get(k, 0.0) + v
        if step % a.eval_every == 0 or step == a.steps:
            n = a.eval_every if step % a.eval_every == 0 else (step % a.eval_every)
            v, vparts, bins = validate(ema)
            minutes = (elapsed_before + time.time() - start) / 60
            writer.writerow(log_row(step, minutes, lr_at(step, a), running, n, v, vparts, bins))
            log.flush()
            print(f"step {step} {minutes:.1f} min loss {running['loss'] / n:.4f} val {v:.4f} "
                  + " ".join(f"{k}={bins[k]:.3f}" for k in bins), flush=True)
            running = {}
            if v < best:
                best = v
                best_state = {k: t.clone() for k, t in ema.state_dict().items()}
                best_state["stats.mean"], best_state["stats.std"] = mean.clone(), std.clone()
                torch.save({"ema": best_state, "step": step, "val": v}, os.path.join(a.out, "best.pt"))
        if time.time() - last_ck > a.checkpoint_minutes * 60:
            save()
            last_ck = time.time()
    save()
    print(f"stopped at step {step}; best held-out loss {best:.4f}")

if __name__ == "__main__":
    main()
