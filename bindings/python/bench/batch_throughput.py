"""The local Ray batch's throughput: 2 workers of 1 thread against 1 worker of 1 thread on this
machine, runs alternating, each into a fresh folder; the motions of every run compared bit for
bit. Throughput is generated motions over the wall time from the workers' first request
to the last motion written (Ray's start-up left out).

    python bindings/python/bench/batch_throughput.py [--rounds 3] [--requests 40] [--seconds 6]
"""

import argparse
import json
import pathlib
import statistics
import subprocess
import sys
import tempfile

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[3]
PROMPTS = ["a person walks happily", "a person kicks normally", "a person bows sadly", "a person runs proudly"]


def run(spec, out, workers):
    subprocess.run([sys.executable, "-m", "mofusion.batch", str(spec), "--out", str(out), "--quiet",
                    "--workers", str(workers), "--threads", "1"], check=True)
    summary = json.loads((out / "run.json").read_text())
    rows = [json.loads(l) for l in (out / "manifest.jsonl").read_text().splitlines()]
    return summary, {r["id"]: np.load(out / r["files"]["npy"]) for r in rows}


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--requests", type=int, default=40)
    p.add_argument("--seconds", type=float, default=6)
    p.add_argument("--steps", type=int, default=20)
    a = p.parse_args()
    tmp = pathlib.Path(tempfile.mkdtemp(prefix="mofusion-batch-"))
    spec = tmp / "spec.json"
    spec.write_text(json.dumps({
        "model": str(ROOT / "models" / "bandai-text-int8.safetensors"),
        "prompts": PROMPTS,
        "seeds": {"start": 0, "count": a.requests // len(PROMPTS)},
        "seconds": [a.seconds],
        "steps": a.steps,
        "formats": ["npy", "bvh"],
    }))
    rates = {1: [], 2: []}
    reference = None
    for r in range(a.rounds):
        for workers in (1, 2):
            summary, motions = run(spec, tmp / f"r{r}-w{workers}", workers)
            rates[workers].append(summary["motions_per_second"])
            if reference is None:
                reference = motions
            same = motions.keys() == reference.keys() and all(
                np.array_equal(motions[k].view(np.uint32), reference[k].view(np.uint32)) for k in motions)
            assert same, f"round {r}, {workers} workers: not the bits of the first run"
            print(f"round {r}: {workers} worker(s) {summary['motions_per_second']:.2f} motions/s", flush=True)
    one, two = statistics.median(rates[1]), statistics.median(rates[2])
    print(json.dumps({"requests": len(reference), "seconds": a.seconds, "steps": a.steps,
                      "one_worker_motions_per_second": one, "two_workers_motions_per_second": two,
                      "ratio": two / one, "rounds": rates, "bits_identical": True}, indent=1))


if __name__ == "__main__":
    main()
