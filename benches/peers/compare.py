"""Our denoiser step against the same model file in PyTorch and in ONNX Runtime, side by side
(the speed issue's peer comparison; Python only for the peers, never for the product).

    cargo build --release
    pip install torch onnx onnxruntime safetensors
    python benches/peers/compare.py target/ship/bandai-text-f32-bank.safetensors --frames 120

For n = 1 and 2 threads, alternating the runtimes, each timed as the median of --runs calls of
one denoiser step at t = 500 on the same input: ours from `mofusion bench --json` (step p50),
PyTorch's reference model (`export/python/mofusion_ref`, float32, `torch.set_num_threads(n)`),
and ONNX Runtime (CPU provider, `intra_op_num_threads = n`) on its ONNX export. Every peer's
output is checked against PyTorch's (max-abs printed). An f32 model file is needed (the int8
one is compared in our own bench: int8 weights run the f32 product).
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np
import torch

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..")
sys.path.insert(0, os.path.join(ROOT, "export", "python"))
from mofusion_ref import MoFusionUNet  # noqa: E402


def load(path):
    from safetensors import safe_open

    with safe_open(path, "pt") as f:
        cfg = json.loads(f.metadata()["config"])
        tensors = {k: f.get_tensor(k) for k in f.keys()}
    bad = [k for k, v in tensors.items() if v.dtype != torch.float32]
    if bad:
        raise SystemExit(f"{path}: {bad[0]} is {tensors[bad[0]].dtype}: give an f32 model file")
    bank = [tensors.pop(k) for k in sorted([k for k in tensors if k.startswith("prompt_bank.")],
                                           key=lambda k: int(k.split(".")[1]))]
    for k in ("stats.mean", "stats.std"):
        tensors.pop(k)
    model = MoFusionUNet(cfg)
    model.load_state_dict(tensors)
    return model.float().eval(), cfg, bank


def timed(f, runs):
    f()
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        f()
        times.append(time.perf_counter() - t0)
    return statistics.median(times) * 1e3


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("model")
    ap.add_argument("--frames", type=int, default=120)
    ap.add_argument("--runs", type=int, default=30)
    a = ap.parse_args()
    model, cfg, bank = load(a.model)
    kind = cfg["conditioning"]["kind"]
    g = torch.Generator().manual_seed(0)
    x = torch.randn(1, a.frames, cfg["channels"], generator=g)
    t = torch.tensor([500.0])
    args = (x, t)
    if kind == "text":
        ctx = (bank[0] if bank else torch.zeros(1, cfg["conditioning"]["input_dim"]))[None]
        args = (x, t, ctx, torch.ones(1, ctx.shape[1], dtype=torch.bool))
    elif kind == "audio":
        tokens = int(np.ceil(a.frames * cfg["conditioning"]["tokens_per_second"] / cfg["fps"]))
        args = (x, t, torch.randn(1, tokens, cfg["conditioning"]["input_dim"], generator=g) - 5.0)
    with torch.no_grad():
        want = model(*args).numpy()
    onnx_path = os.path.join(tempfile.mkdtemp(), "model.onnx")
    ort = None
    try:
        import onnxruntime

        torch.onnx.export(model, args, onnx_path, opset_version=17, dynamo=False)
        ort = onnxruntime
    except Exception as e:  # the export is a peer's problem, not ours: say so and go on
        print(f"ONNX export failed ({type(e).__name__}: {str(e).splitlines()[0][:120]}); ONNX Runtime skipped")
    exe = os.path.join(ROOT, "target", "release", "mofusion")
    rows = []
    for n in (1, 2):
        ours = json.loads(subprocess.run([exe, "bench", a.model, "--threads", str(n), "--frames", str(a.frames),
                                          "--steps", str(a.runs), "--repeat", "1", "--json"],
                                         check=True, capture_output=True, text=True).stdout)["step_ms"]["p50"]
        torch.set_num_threads(n)
        with torch.no_grad():
            pt = timed(lambda: model(*args), a.runs)
        row = {"threads": n, "ours_ms": ours, "pytorch_ms": pt}
        if ort is not None:
            so = ort.SessionOptions()
            so.intra_op_num_threads = n
            so.inter_op_num_threads = 1
            sess = ort.InferenceSession(onnx_path, so, providers=["CPUExecutionProvider"])
            feeds = {i.name: v.numpy() for i, v in zip(sess.get_inputs(), args)}
            got = sess.run(None, feeds)[0]
            row["ort_ms"] = timed(lambda: sess.run(None, feeds), a.runs)
            row["ort_max_abs"] = float(np.abs(got - want).max())
        rows.append(row)
    print(f"\n{a.model}, one denoiser step, {a.frames} frames, t = 500 (medians)\n")
    print("| threads | ours | PyTorch | ONNX Runtime | ours / PyTorch | ours / ORT |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        ort_ms = f"{r['ort_ms']:.2f} ms" if "ort_ms" in r else "–"
        ratio = f"{r['ours_ms'] / r['ort_ms']:.2f}" if "ort_ms" in r else "–"
        print(f"| {r['threads']} | {r['ours_ms']:.2f} ms | {r['pytorch_ms']:.2f} ms | {ort_ms} | "
              f"{r['ours_ms'] / r['pytorch_ms']:.2f} | {ratio} |")
    if rows and "ort_max_abs" in rows[0]:
        print(f"\nONNX Runtime's output vs PyTorch's: max-abs {rows[0]['ort_max_abs']:.2e}")


if __name__ == "__main__":
    main()
