"""Python's overhead on a whole generation of the shipped model, one thread, two ways in one run:

- in the same call: `Model.generate`'s wall time against the time the Rust API's
  `Generator::generate` took inside it (`Motion.generate_seconds`) — what the Python call adds
  (keyword parsing, the generator made for the request, the arrays handed to NumPy);
- against `mofusion bench` (the Rust API timing `Generator::generate` in its own process),
  rounds alternating with Python's; on a shared 2-vCPU host this one carries the host's noise.

    python bindings/python/bench/overhead.py [--rounds 7] [--frames 120] [--steps 20]
"""

import argparse
import json
import pathlib
import statistics
import subprocess
import time

import mofusion

ROOT = pathlib.Path(__file__).resolve().parents[3]


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--model", default=str(ROOT / "models" / "bandai-text-int8.safetensors"))
    p.add_argument("--cli", default=str(ROOT / "target" / "release" / "mofusion"))
    p.add_argument("--rounds", type=int, default=5)
    p.add_argument("--repeat", type=int, default=5, help="generations per round and side")
    p.add_argument("--frames", type=int, default=120)
    p.add_argument("--steps", type=int, default=20)
    a = p.parse_args()
    model = mofusion.Model.load(a.model, threads=1)
    prompt = model.prompts[0] if model.prompts else None
    model.generate(prompt=prompt, frames=a.frames, steps=a.steps)  # weights packed, pages touched
    rust, python, added, inside = [], [], [], []
    for _ in range(a.rounds):
        out = subprocess.run(
            [a.cli, "bench", a.model, "--threads", "1", "--frames", str(a.frames), "--repeat", str(a.repeat), "--json"],
            capture_output=True, text=True, check=True,
        ).stdout
        gens = json.loads(out)["generations"]
        rust.append(next(g["seconds"] for g in gens if g["steps"] == a.steps and g["guidance"] == 1.0))
        times = []
        for _ in range(a.repeat):
            t = time.perf_counter()
            m = model.generate(prompt=prompt, frames=a.frames, steps=a.steps)
            wall = time.perf_counter() - t
            times.append(wall)
            added.append(wall - m.generate_seconds)
            inside.append(m.generate_seconds)
        python.append(statistics.median(times))
    r, py = statistics.median(rust), statistics.median(python)
    g, extra = statistics.median(inside), statistics.median(added)
    print(json.dumps({
        "frames": a.frames, "steps": a.steps, "rounds": a.rounds,
        "in_call": {"generate_seconds": g, "python_added_seconds": extra, "overhead": extra / g},
        "vs_bench": {"rust_seconds": r, "python_seconds": py, "overhead": py / r - 1},
        "rust_rounds": rust, "python_rounds": python,
    }, indent=1))


if __name__ == "__main__":
    main()
