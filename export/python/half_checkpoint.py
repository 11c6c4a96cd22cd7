"""A best.pt for the repository: the EMA weights stored as float16 (half the bytes), the data
statistics kept float32; `train.py --init` and `mofusion-export convert` read it as they read
the float32 one.

    python export/python/half_checkpoint.py RUN/best.pt OUT/best.pt --note "what it is"
"""

import argparse

import torch


def main():
    p = argparse.ArgumentParser()
    p.add_argument("checkpoint")
    p.add_argument("out")
    p.add_argument("--note", default="")
    a = p.parse_args()
    ck = torch.load(a.checkpoint, map_location="cpu", weights_only=False)
    ema = {k: (v if k.startswith("stats.") else v.half()) for k, v in ck["ema"].items()}
    torch.save({"ema": ema, "step": ck["step"], "val": ck["val"], "note": a.note}, a.out)
    print(f"{a.out}: step {ck['step']}, held-out loss {ck['val']:.4f}, {len(ema)} tensors")


if __name__ == "__main__":
    main()
