"""Write reference vectors for the Rust runtime: seeded random weights as a model file, inputs,
every probed layer's output and the final eps_hat, computed in float64 from the f32 weights.

    python export/python/dump_reference.py --sizes tiny --out tests/data/reference
    python export/python/dump_reference.py --sizes small --out target/reference

Or, for `mofusion-export verify`, from a trained checkpoint and its config (one file, with a
DDIM-20 generation `ddim20.motion` [frames, J, 3] made with the portable RNG's noise, and the
checkpoint's `stats.mean` / `stats.std`):

    python export/python/dump_reference.py --checkpoint model.pt --config config.json --out ref.safetensors

One model file per (size, conditioning) named `{size}-{kind}.safetensors`, and one vector file
per case named `{size}-{kind}-{frames}.safetensors` holding `input.x_t` [n, C], `input.t` [1],
`input.context` [k, input_dim], `input.mask` [k] (1 = a real token), `layer.<module>` for each
module of `probe_modules` ([n, width] for U-Net layers, [dim] for time_mlp, [k, context_dim] for
context_embed) and `output.eps` [n, C]. Everything in the files is float32.
"""
import argparse
import json
import math
import os
import sys

import torch
from safetensors.torch import save_file

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from mofusion_ref import MoFusionUNet, named_config  # noqa: E402
from mofusion_ref.model import probe_modules  # noqa: E402

FRAMES = [8, 64, 120, 304]
TIMESTEPS = {8: 0, 64: 17, 120: 500, 304: 999}
KINDS = ["none", "audio", "text"]
TEXT_TOKENS, TEXT_VALID = 12, 9


def seeded_model(cfg: dict, seed: int) -> MoFusionUNet:
    """PyTorch's default initialisation, seeded, with the norms' affine parameters moved off
    1 and 0 so that a runtime that ignored them would fail."""
    torch.manual_seed(seed)
    model = MoFusionUNet(cfg)
    with torch.no_grad():
        for name, p in model.named_parameters():
            if ".norm" in name or ".block.1." in name:  # LayerNorm and GroupNorm
                if name.endswith("weight"):
                    p.copy_(1.0 + 0.1 * torch.randn_like(p))
                else:
                    p.copy_(0.1 * torch.randn_like(p))
    return model.eval()


def write_model(model: MoFusionUNet, cfg: dict, path: str, seed: int):
    tensors = {k: v.detach().float().contiguous() for k, v in model.state_dict().items()}
    g = torch.Generator().manual_seed(seed + 7)
    c = cfg["channels"]
    tensors["stats.mean"] = 0.3 * torch.randn(c, generator=g)
    tensors["stats.std"] = 0.5 + torch.rand(c, generator=g)
    # one metadata key: safetensors writes its metadata map in no fixed order
    save_file(tensors, path, metadata={"config": json.dumps(cfg)})


def context_for(cfg: dict, frames: int, g: torch.Generator):
    kind = cfg["conditioning"]["kind"]
    if kind == "none":
        return torch.zeros(0, 0), torch.zeros(0, dtype=torch.bool)
    if kind == "audio":
        k = math.ceil(frames / cfg["fps"] * cfg["conditioning"]["tokens_per_second"])
        # log-mel-like values: ln of powers lie around -10 .. 2
        return 2.0 * torch.randn(k, 80, generator=g) - 4.0, torch.ones(k, dtype=torch.bool)
    mask = torch.zeros(TEXT_TOKENS, dtype=torch.bool)
    mask[:TEXT_VALID] = True
    return torch.randn(TEXT_TOKENS, cfg["conditioning"]["input_dim"], generator=g), mask


def dump_case(model, cfg, frames, path, seed, extra=None):
    g = torch.Generator().manual_seed(seed)
    x_t = torch.randn(frames, cfg["channels"], generator=g)
    t = torch.tensor([float(TIMESTEPS[frames])])
    context, mask = context_for(cfg, frames, g)
    outputs = {}
    hooks = []
    modules = dict(model.named_modules())
    for name in probe_modules(model):
        def hook(_m, _inp, out, name=name):
            out = out[0]
            if out.dim() == 2 and name != "context_embed":
                out = out.transpose(0, 1)  # [C, n] -> [n, C]
            outputs[name] = out.detach().float().contiguous()
        hooks.append(modules[name].register_forward_hook(hook))
    m64 = model.double()
    with torch.no_grad():
        eps = m64(
            x_t.double()[None], t.double(),
            context.double()[None] if context.numel() else None,
            mask[None] if context.numel() else None,
        )[0]
    for h in hooks:
        h.remove()
    model.float()
    tensors = {
        "input.x_t": x_t,
        "input.t": t,
        "input.context": context.contiguous(),
        "input.mask": mask.to(torch.uint8),
        "output.eps": eps.float().contiguous(),
    }
    for name, out in outputs.items():
        tensors[f"layer.{name}"] = out
    case = {"frames": frames, "t": int(t.item())}
    if extra is not None:
        more, meta = extra(context, mask)
        tensors.update(more)
        case.update(meta)
    save_file(tensors, path, metadata={"case": json.dumps(case)})
    return len(outputs)


NESTING_KEYS = ["ema", "model_state_dict", "state_dict", "model"]


def state_dict_of(obj):
    """The state_dict inside a torch.load result, as the Rust reader finds it."""
    while isinstance(obj, dict) and not any(torch.is_tensor(v) for v in obj.values()):
        key = next((k for k in NESTING_KEYS if isinstance(obj.get(k), dict)), None)
        if key is None:
            raise ValueError(f"no state_dict found among keys {list(obj)}")
        obj = obj[key]
    sd = {k: v for k, v in obj.items() if torch.is_tensor(v)}
    if sd and all(k.startswith("module.") for k in sd):
        sd = {k[len("module."):]: v for k, v in sd.items()}
    return sd


def dump_checkpoint(args):
    from mofusion_ref.sampler import sample, to_positions

    cfg = json.load(open(args.config))
    sd = state_dict_of(torch.load(args.checkpoint, map_location="cpu", weights_only=True))
    stats = cfg.pop("stats", None)
    mean = sd.pop("stats.mean", None)
    std = sd.pop("stats.std", None)
    if mean is None:
        mean, std = torch.tensor(stats["mean"]), torch.tensor(stats["std"])
    model = MoFusionUNet(cfg)
    model.load_state_dict({k: v.float() for k, v in sd.items()})
    model = model.eval()
    seed = args.seed

    def ddim20(context, mask):
        m64 = model.double()
        traj, _ = sample(m64, cfg, args.frames, {"kind": "ddim", "steps": 20, "eta": 0.0, "spacing": "trailing"},
                         seed, context.double() if context.numel() else None,
                         mask if context.numel() else None)
        model.float()
        motion = to_positions(traj[-1], mean.double(), std.double(), cfg["joints"], cfg.get("representation"))
        return ({"ddim20.motion": motion.float().contiguous(), "stats.mean": mean.float().contiguous(),
                 "stats.std": std.float().contiguous()}, {"seed": seed, "ddim_steps": 20})

    TIMESTEPS.setdefault(args.frames, 500)
    n = dump_case(model, cfg, args.frames, args.out, seed, extra=ddim20)
    print(f"{args.out}: {n} layers, {args.frames} frames, DDIM-20 motion with seed {seed}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", nargs="+", default=["tiny"])
    ap.add_argument("--kinds", nargs="+", default=KINDS)
    ap.add_argument("--frames", nargs="+", type=int, default=FRAMES)
    ap.add_argument("--out", required=True)
    ap.add_argument("--seed", type=int, default=1234)
    ap.add_argument("--checkpoint", help="a torch.save checkpoint: write the vector files verify checks")
    ap.add_argument("--config", help="the checkpoint's config JSON (with --checkpoint)")
    ap.add_argument("--verify-frames", dest="frames_set", type=int, nargs="+", default=[64, 120, 304],
                    help="frames of the --checkpoint cases (t = 17, 500, 999 for 64, 120, 304): with one, --out is "
                         "the file; with several, a folder of verify-FRAMES.safetensors (`mofusion-export verify "
                         "MODEL --reference FOLDER` checks them all and reports the worst)")
    args = ap.parse_args()
    if args.checkpoint:
        if len(args.frames_set) == 1:
            args.frames = args.frames_set[0]
            return dump_checkpoint(args)
        folder = args.out
        os.makedirs(folder, exist_ok=True)
        for frames in args.frames_set:
            args.frames, args.out = frames, os.path.join(folder, f"verify-{frames}.safetensors")
            dump_checkpoint(args)
        return None
    os.makedirs(args.out, exist_ok=True)
    torch.set_num_threads(max(1, os.cpu_count() or 1))
    for si, size in enumerate(args.sizes):
        for ki, kind in enumerate(args.kinds):
            cfg = named_config(size, kind)
            seed = args.seed + 100 * si + 10 * ki
            model = seeded_model(cfg, seed)
            mpath = os.path.join(args.out, f"{size}-{kind}.safetensors")
            write_model(model, cfg, mpath, seed)
            params = sum(p.numel() for p in model.parameters())
            print(f"{mpath}: {params} parameters")
            for frames in args.frames:
                if frames not in TIMESTEPS:
                    TIMESTEPS[frames] = frames % 1000
                vpath = os.path.join(args.out, f"{size}-{kind}-{frames}.safetensors")
                n = dump_case(model, cfg, frames, vpath, seed + frames)
                print(f"  {vpath}: {n} layers")


if __name__ == "__main__":
    main()
