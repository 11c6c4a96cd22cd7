"""Our denoiser step against the same model file in PyTorch, ONNX Runtime and tract, side by
side (the speed issue's peer comparison; Python only for the peers, never for the product).

    cargo build --release
    pip install torch onnx onnxruntime safetensors tract
    python benches/peers/compare.py target/ship/bandai-text-f32-bank.safetensors --frames 120 \
        --int8 models/bandai-text-int8.safetensors

For n = 1 and 2 threads, alternating the runtimes, each timed as the median of --runs calls of
one denoiser step at t = 500 on the same input: ours from `mofusion bench --json` (step p50),
PyTorch's reference model (`export/python/mofusion_ref`, float32, `torch.set_num_threads(n)`),
ONNX Runtime (CPU provider, `intra_op_num_threads = n`) on its ONNX export and on that
export's dynamic int8 quantisation (`quantize_dynamic`, QInt8 weights), and tract (the Rust
ONNX runtime, its Python binding from PyPI; it runs on one thread whatever n is) on the same
export. Every peer's output is checked against PyTorch's (max-abs, NMSE printed). The model
file must be f32; `--int8` names its int8 conversion, timed by our bench beside ORT's int8.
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


def inputs(cfg, bank, frames):
    """The step's inputs, seeded: x_t, t = 500, and the condition (the bank's first prompt, or
    seeded mel-like features)."""
    kind = cfg["conditioning"]["kind"]
    g = torch.Generator().manual_seed(0)
    x = torch.randn(1, frames, cfg["channels"], generator=g)
    t = torch.tensor([500.0])
    args = (x, t)
    if kind == "text":
        ctx = (bank[0] if bank else torch.zeros(1, cfg["conditioning"]["input_dim"]))[None]
        args = (x, t, ctx, torch.ones(1, ctx.shape[1], dtype=torch.bool))
    elif kind == "audio":
        tokens = int(np.ceil(frames * cfg["conditioning"]["tokens_per_second"] / cfg["fps"]))
        args = (x, t, torch.randn(1, tokens, cfg["conditioning"]["input_dim"], generator=g) - 5.0)
    return args


def peers(model, args):
    """The model exported to ONNX and loaded by each peer that takes it: the ONNX file, ONNX
    Runtime (or None), its dynamic int8 file (or None) and a tract run (or None); a peer that
    fails is named and skipped."""
    onnx_path = os.path.join(tempfile.mkdtemp(), "model.onnx")
    ort = None
    try:
        import onnxruntime

        torch.onnx.export(model, args, onnx_path, opset_version=17, dynamo=False)
        ort = onnxruntime
    except Exception as e:  # the export is a peer's problem, not ours: say so and go on
        print(f"ONNX export failed ({type(e).__name__}: {str(e).splitlines()[0][:120]}); ONNX Runtime skipped")
    q8_path = None
    if ort is not None:
        try:
            from onnxruntime.quantization import QuantType, quantize_dynamic

            q8_path = onnx_path.replace(".onnx", "-int8.onnx")
            quantize_dynamic(onnx_path, q8_path, weight_type=QuantType.QInt8)
        except Exception as e:
            print(f"ORT dynamic quantisation failed ({type(e).__name__}: {str(e)[:120]}); its int8 skipped")
            q8_path = None
    tract_run = None
    try:
        import tract

        tract_model = tract.onnx().load(onnx_path).into_model().into_runnable()
        tract_run = lambda: tract_model.run([v.numpy() for v in args])  # noqa: E731
    except Exception as e:
        print(f"tract failed ({type(e).__name__}: {str(e).splitlines()[0][:120] if str(e) else ''}); tract skipped")
    return onnx_path, ort, q8_path, tract_run


def print_tables(a, rows, checks):
    """The timing tables (f32, and int8 when --int8) and each peer's output against PyTorch's."""
    def ms(r, k):
        return f"{r[k]:.2f} ms" if k in r else "–"

    def ratio(r, k, of="ours_ms"):
        return f"{r[of] / r[k]:.2f}" if k in r and of in r else "–"

    print(f"\n{a.model}, one denoiser step, {a.frames} frames, t = 500 (medians)\n")
    print("| threads | ours f32 | PyTorch | ONNX Runtime | tract | ours / PyTorch | ours / ORT | ours / tract |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['threads']} | {ms(r, 'ours_ms')} | {ms(r, 'pytorch_ms')} | {ms(r, 'ort_ms')} | {ms(r, 'tract_ms')} | "
              f"{ratio(r, 'pytorch_ms')} | {ratio(r, 'ort_ms')} | {ratio(r, 'tract_ms')} |")
    if a.int8:
        print("\n| threads | ours int8 | ORT dynamic int8 | ours int8 / ORT int8 | ours int8 / ORT f32 | ours int8 / ours f32 |")
        print("|---|---|---|---|---|---|")
        for r in rows:
            print(f"| {r['threads']} | {ms(r, 'ours8_ms')} | {ms(r, 'ort8_ms')} | {ratio(r, 'ort8_ms', 'ours8_ms')} | "
                  f"{ratio(r, 'ort_ms', 'ours8_ms')} | {ratio(r, 'ours_ms', 'ours8_ms')} |")
    names = {"ort": "ONNX Runtime", "ort8": "ORT dynamic int8", "tract": "tract"}
    for k, (mx, e) in checks.items():
        print(f"{names[k]}'s output vs PyTorch's: max-abs {mx:.2e}, NMSE {e:.2e}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("model")
    ap.add_argument("--frames", type=int, default=120)
    ap.add_argument("--runs", type=int, default=30)
    ap.add_argument("--int8", help="our int8 conversion of the same checkpoint")
    a = ap.parse_args()
    model, cfg, bank = load(a.model)
    args = inputs(cfg, bank, a.frames)
    with torch.no_grad():
        want = model(*args).numpy()
    onnx_path, ort, q8_path, tract_run = peers(model, args)
    exe = os.path.join(ROOT, "target", "release", "mofusion")

    def ours(path, n):
        out = subprocess.run([exe, "bench", path, "--threads", str(n), "--frames", str(a.frames),
                              "--step-frames", str(a.frames), "--steps",
                              str(a.runs), "--repeat", "1", "--json"], check=True, capture_output=True, text=True)
        return json.loads(out.stdout)["step_ms"]["p50"]

    def nmse(got):
        return float(((got - want) ** 2).sum() / (want ** 2).sum())

    checks = {}
    rows = []
    for n in (1, 2):
        row = {"threads": n, "ours_ms": ours(a.model, n)}
        torch.set_num_threads(n)
        with torch.no_grad():
            row["pytorch_ms"] = timed(lambda: model(*args), a.runs)
        if ort is not None:
            so = ort.SessionOptions()
            so.intra_op_num_threads = n
            so.inter_op_num_threads = 1
            for key, path in (("ort", onnx_path), ("ort8", q8_path)):
                if path is None:
                    continue
                sess = ort.InferenceSession(path, so, providers=["CPUExecutionProvider"])
                feeds = {i.name: v.numpy() for i, v in zip(sess.get_inputs(), args)}
                got = sess.run(None, feeds)[0]
                row[f"{key}_ms"] = timed(lambda: sess.run(None, feeds), a.runs)
                checks[key] = (float(np.abs(got - want).max()), nmse(got))
        if a.int8:
            row["ours8_ms"] = ours(a.int8, n)
        if tract_run is not None:
            got = tract_run()[0].to_numpy()
            row["tract_ms"] = timed(tract_run, a.runs)
            checks["tract"] = (float(np.abs(got - want).max()), nmse(got))
        rows.append(row)

    print_tables(a, rows, checks)


if __name__ == "__main__":
    main()
