"""Checkpoint fixtures for the export tests, made with the reference and torch.save, and the
reference vectors `mofusion-export verify` checks their conversions against.

    python export/python/make_fixtures.py --out tests/data/checkpoints

Writes `tiny-audio.config.json` (the config, with "stats"), `plain.pt` (a state_dict),
`nested.pt` (under "ema", names prefixed "module.", beside a step counter and optimizer
settings), `f16.pt` and `bf16.pt` (the state_dict in those dtypes), `malicious.pt` (a pickle whose
reduce would run `touch /tmp/mofusion-export-pwned`), and `verify-f32.safetensors` (for plain and
nested), `verify-f16.safetensors`, `verify-bf16.safetensors`. Broken files for the error tests,
each from the small state_dict {"w": arange(6)}: `legacy.pt` (the pre-1.6 format), `cut-pickle.pt`
(data.pkl cut in half), `bad-opcode.pt` (an opcode 0xff after PROTO), `small-storage.pt` (the
storage record shorter than the tensor). `--size small --out target/checkpoints-small` writes
the same set for `small` (too large to commit).
"""
import zipfile
import argparse
import json
import os
import subprocess
import sys

import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from dump_reference import seeded_model  # noqa: E402
from mofusion_ref import named_config  # noqa: E402

PWNED = "/tmp/mofusion-export-pwned"


class Evil:
    def __reduce__(self):
        return (os.system, (f"touch {PWNED}",))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--frames", type=int, default=32)
    ap.add_argument("--size", default="tiny")
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    cfg = named_config(args.size, "audio")
    model = seeded_model(cfg, 4321)
    g = torch.Generator().manual_seed(99)
    stats = {"mean": (0.3 * torch.randn(cfg["channels"], generator=g)).tolist(),
             "std": (0.5 + torch.rand(cfg["channels"], generator=g)).tolist()}
    cfg_path = os.path.join(args.out, f"{args.size}-audio.config.json")
    with open(cfg_path, "w") as f:
        json.dump({**cfg, "stats": stats}, f, indent=1)
    sd = {k: v.detach().clone() for k, v in model.state_dict().items()}
    out = lambda name: os.path.join(args.out, name)  # noqa: E731
    torch.save(sd, out("plain.pt"))
    torch.save({"ema": {"module." + k: v for k, v in sd.items()}, "step": 7, "optimizer": {"lr": 2e-4}},
               out("nested.pt"))
    torch.save({k: v.half() for k, v in sd.items()}, out("f16.pt"))
    torch.save({k: v.bfloat16() for k, v in sd.items()}, out("bf16.pt"))
    torch.save({"weight": Evil()}, out("malicious.pt"))
    broken_files(out)
    broadcast_file(out)
    here = os.path.dirname(os.path.abspath(__file__))
    for ckpt, vec in [("plain.pt", "verify-f32"), ("f16.pt", "verify-f16"), ("bf16.pt", "verify-bf16")]:
        subprocess.run([sys.executable, os.path.join(here, "dump_reference.py"), "--checkpoint", out(ckpt),
                        "--config", cfg_path, "--out", out(vec + ".safetensors"),
                        "--verify-frames", str(args.frames)], check=True)


def rewrite(src, dst, change):
    """Copy a torch.save zip, passing each record's bytes through change(name, data)."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_STORED) as zout:
        for info in zin.infolist():
            zout.writestr(info, change(info.filename, zin.read(info.filename)))


def broken_files(out):
    small = out("small.tmp.pt")
    torch.save({"w": torch.arange(6.0)}, small)
    torch.save({"w": torch.arange(6.0)}, out("legacy.pt"), _use_new_zipfile_serialization=False)
    rewrite(small, out("cut-pickle.pt"), lambda n, d: d[: len(d) // 2] if n.endswith("data.pkl") else d)
    rewrite(small, out("bad-opcode.pt"), lambda n, d: d[:2] + b"\xff" + d[2:] if n.endswith("data.pkl") else d)
    rewrite(small, out("small-storage.pt"), lambda n, d: d[:8] if n.endswith("/data/0") else d)
    os.remove(small)


def broadcast_file(out):
    base = torch.zeros(4)
    torch.save({"w": base.expand(2 ** 27, 4), "v": base.expand(2 ** 27, 4).t(), "u": base[:1].expand(2 ** 28)},
               out("broadcast.pt"))


if __name__ == "__main__":
    main()
