"""Many motions on a Ray cluster: ``python -m mofusion.batch SPEC.json --out DIR``.

A spec (JSON) lists requests, or makes them as a product of prompts × seeds × lengths::

    {
      "model": "models/bandai-text-int8.safetensors",
      "prompts": ["a person walks happily", "a person kicks angrily"],
      "seeds": {"start": 0, "count": 10},
      "seconds": [4, 6],
      "steps": 20,
      "formats": ["npy", "bvh"],
      "requests": [{"prompt": "a person bows sadly", "seed": 3, "seconds": 12}]
    }

Any argument of :meth:`mofusion.Model.generate` but the arrays (``known``, ``mask``,
``condition``, music as samples) can be given at the top level (for every request) or in a
request. Each request runs on a Ray actor that loaded the model once (its bytes travel through
Ray's object store, so a node needs only the wheel); the driver writes ``DIR/NAME.npy`` (and
``.bvh``, and the contacts beside the ``.npy``) atomically and then appends the request's line
to ``DIR/manifest.jsonl``: the request, its files, frames, timings and the figures of
``mofusion eval``. A request whose line is there and whose files exist is not run again, so a
run that was stopped is finished by running the same command again.

``ray.init()`` without ``--address`` starts Ray on this machine; with ``--address auto`` (or
``ray://HOST:10001``) the same code runs on a cluster.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import re
import sys
import time
from dataclasses import dataclass, field
from typing import Any, Iterable

MANIFEST = "manifest.jsonl"
FORMATS = ("npy", "bvh", "json", "csv")
# arguments of Model.generate a spec may give (the arrays are not JSON)
GENERATE_KEYS = {
    "prompt", "text", "music", "seconds", "frames", "steps", "eta", "spacing", "ddpm", "seed", "guidance",
    "foot_lock", "rigid",
}


class SpecError(ValueError):
    """A spec that cannot be run; the message names the key."""


@dataclass
class Spec:
    model: str
    requests: list[dict[str, Any]]
    formats: list[str] = field(default_factory=lambda: ["npy"])
    text_encoder: str | None = None


def _seeds(v: Any) -> list[int]:
    if isinstance(v, dict):
        start, count = int(v.get("start", 0)), int(v["count"])
        return list(range(start, start + count))
    if isinstance(v, list):
        return [int(s) for s in v]
    return [int(v)]


def _listed(v: Any) -> list[Any]:
    return v if isinstance(v, list) else [v]


def load_spec(path: str) -> Spec:
    """The spec at ``path``, every request made and checked for unknown keys."""
    with open(path) as f:
        raw = json.load(f)
    if not isinstance(raw, dict) or "model" not in raw:
        raise SpecError(f"{path}: a JSON object with at least `model`")
    base_dir = os.path.dirname(os.path.abspath(path))
    known = GENERATE_KEYS | {"model", "prompts", "texts", "seeds", "requests", "formats", "text_encoder"}
    unknown = sorted(set(raw) - known - {"seeds"})
    if unknown:
        raise SpecError(f"{path}: unknown keys {unknown} (known: {sorted(known)})")
    common = {k: raw[k] for k in GENERATE_KEYS if k in raw and k not in ("prompt", "text", "seed", "seconds")}
    requests: list[dict[str, Any]] = []
    conditions = [("prompt", p) for p in raw.get("prompts", [])] + [("text", t) for t in raw.get("texts", [])]
    if conditions:
        seeds = _seeds(raw.get("seeds", 0))
        lengths = _listed(raw.get("seconds", 4))
        for key, value in conditions:
            for seconds in lengths:
                for seed in seeds:
                    requests.append({**common, key: value, "seconds": seconds, "seed": seed})
    for i, r in enumerate(raw.get("requests", [])):
        bad = sorted(set(r) - GENERATE_KEYS)
        if bad:
            raise SpecError(f"{path}: requests[{i}]: unknown keys {bad} (known: {sorted(GENERATE_KEYS)})")
        requests.append({**common, **r})
    if not requests:
        raise SpecError(f"{path}: no requests (give `prompts`, `texts` or `requests`)")
    formats = _listed(raw.get("formats", ["npy"]))
    bad = [f for f in formats if f not in FORMATS]
    if bad:
        raise SpecError(f"{path}: formats {bad}: each one of {list(FORMATS)}")
    resolve = lambda p: p if p is None or os.path.isabs(p) or os.path.exists(p) else os.path.join(base_dir, p)
    return Spec(resolve(raw["model"]), requests, formats, resolve(raw.get("text_encoder")))


def request_id(request: dict[str, Any]) -> str:
    """A request's name in the manifest: the same request has the same id in every run."""
    return hashlib.sha256(json.dumps(request, sort_keys=True).encode()).hexdigest()[:12]


def file_stem(request: dict[str, Any]) -> str:
    words = request.get("prompt") or request.get("text") or os.path.basename(str(request.get("music", "none")))
    slug = re.sub(r"[^a-z0-9]+", "-", str(words).lower()).strip("-")[:48] or "motion"
    return f"{slug}-seed{request.get('seed', 0)}-{request_id(request)}"


def read_manifest(out: str) -> dict[str, dict[str, Any]]:
    """The requests already written: id → manifest line (a line cut short by a kill is skipped)."""
    done: dict[str, dict[str, Any]] = {}
    path = os.path.join(out, MANIFEST)
    if not os.path.exists(path):
        return done
    with open(path) as f:
        for line in f:
            try:
                row = json.loads(line)
            except json.JSONDecodeError:
                continue
            if all(os.path.exists(os.path.join(out, p)) for p in row.get("files", {}).values()):
                done[row["id"]] = row
    return done


class _Generate:
    """What a worker does: load the model once, then generate request after request."""

    def __init__(self, model_bytes: bytes, threads: int, text_encoder: bytes | None):
        import mofusion

        self.model = mofusion.Model.from_bytes(model_bytes, threads=threads)
        self.encoder = None
        if text_encoder is not None:
            import tempfile

            with tempfile.NamedTemporaryFile(suffix=".safetensors") as f:
                f.write(text_encoder)
                f.flush()
                self.encoder = mofusion.TextEncoder.load(f.name)
        self.name = f"{os.uname().nodename}:{os.getpid()}"

    def run(self, request: dict[str, Any]) -> dict[str, Any]:
        import mofusion

        args = dict(request)
        if "text" in args:
            args["text_encoder"] = self.encoder
        start = time.perf_counter()
        try:
            m = self.model.generate(**args)
        except mofusion.MofusionError as e:
            return {"request": request, "error": f"{type(e).__name__}: {e}"}
        wall = time.perf_counter() - start
        return {
            "request": request,
            "positions": m.positions,
            "contacts": m.contacts,
            "metrics": mofusion.eval(m) if m.frames >= 4 else {},
            "wall_seconds": wall,
            "worker": self.name,
        }


def _write_atomic_line(path: str, row: dict[str, Any]) -> None:
    """Append a manifest line with one write() of its bytes (a kill lands before it or after it,
    not inside, as it could between a buffered file's writes), then fsync."""
    data = memoryview((json.dumps(row, sort_keys=True) + "\n").encode())
    fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        while data:
            data = data[os.write(fd, data):]
        os.fsync(fd)
    finally:
        os.close(fd)


def _drop_cut_line(path: str) -> None:
    """Cut a manifest back to its last whole line: a line a kill cut short would otherwise have
    the next run's first line appended to it, and both be lost."""
    if not os.path.exists(path):
        return
    with open(path, "rb+") as f:
        text = f.read()
        if text and not text.endswith(b"\n"):
            f.truncate(text.rfind(b"\n") + 1)


class _Progress:
    def __init__(self, total: int, done: int, show: bool):
        self.total, self.done, self.show, self.start = total, done, show, time.perf_counter()
        try:
            from tqdm import tqdm

            self.bar = tqdm(total=total, initial=done, unit="motion", disable=not show)
        except ImportError:
            self.bar = None

    def step(self) -> None:
        self.done += 1
        if self.bar is not None:
            self.bar.update(1)
        elif self.show:
            rate = (self.done) / max(time.perf_counter() - self.start, 1e-9)
            print(f"\r{self.done}/{self.total} motions ({rate:.2f}/s)", end="", file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
        elif self.show:
            print(file=sys.stderr)


def _check_requests(todo: list[dict[str, Any]], local: Any, spec: Spec) -> None:
    """Every prompt in the model's bank, a text encoder for texts: refused before any worker starts."""
    bank = set(local.prompts)
    unknown = sorted({r["prompt"] for r in todo if "prompt" in r and r["prompt"] not in bank})
    if unknown:
        raise SpecError(f"prompts not in the model's bank: {unknown} (Model.prompts lists the {len(bank)} it holds)")
    if any("text" in r for r in todo) and spec.text_encoder is None:
        raise SpecError("`texts` need a `text_encoder` file in the spec")


def _write_result(local: Any, spec: Spec, out: str, request: dict[str, Any], result: dict[str, Any]) -> dict[str, Any]:
    """A worker's motion written in every format the spec asks for; its manifest row."""
    stem = file_stem(request)
    motion = local.motion(result["positions"], result["contacts"] if result["contacts"].shape[1] else None)
    files = {}
    for ext in spec.formats:
        name = f"{stem}.{ext}"
        motion.write(os.path.join(out, name))
        files[ext] = name
    if "npy" in spec.formats and motion.contact_joints:
        files["contacts"] = f"{stem}.contacts.npy"
    row = {
        "id": request_id(request),
        "request": request,
        "files": files,
        "frames": motion.frames,
        "seconds_of_motion": motion.seconds,
        "wall_seconds": result["wall_seconds"],
        "worker": result["worker"],
        "metrics": result["metrics"],
    }
    return row


def run(
    spec: Spec,
    out: str,
    *,
    workers: int | None = None,
    threads: int = 1,
    address: str | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Generate every request of ``spec`` not yet in ``out``'s manifest on Ray; returns the
    run's summary (also written to ``out/run.json``)."""
    import ray
    from ray.util import ActorPool

    import mofusion

    os.makedirs(out, exist_ok=True)
    _drop_cut_line(os.path.join(out, MANIFEST))
    done = read_manifest(out)
    todo = [r for r in spec.requests if request_id(r) not in done]
    # a request listed twice is run once
    todo = list({request_id(r): r for r in todo}.values())
    skipped = len({request_id(r) for r in spec.requests}) - len(todo)
    with open(spec.model, "rb") as f:
        model_bytes = f.read()
    local = mofusion.Model.from_bytes(model_bytes, threads=1)  # the driver's, for writing
    _check_requests(todo, local, spec)
    encoder = None
    if spec.text_encoder is not None:
        with open(spec.text_encoder, "rb") as f:
            encoder = f.read()
    summary: dict[str, Any] = {"requests": len(spec.requests), "skipped": skipped, "generated": 0, "failed": 0}
    if todo:
        if not ray.is_initialized():
            ray.init(address=address, include_dashboard=False, log_to_driver=False)
        cpus = int(ray.cluster_resources().get("CPU", 1))
        n = workers or max(cpus // threads, 1)
        Worker = ray.remote(num_cpus=threads)(_Generate)
        model_ref = ray.put(model_bytes)
        encoder_ref = ray.put(encoder)
        actors = [Worker.remote(model_ref, threads, encoder_ref) for _ in range(n)]
        ray.get([a.__ray_ready__.remote() for a in actors])  # every worker has its model
        pool = ActorPool(actors)
        bar = _Progress(len(spec.requests), skipped, progress)
        start = time.perf_counter()
        manifest = os.path.join(out, MANIFEST)
        # each result is written as soon as it comes, while its worker takes the next request
        for result in pool.map_unordered(lambda a, r: a.run.remote(r), todo):
            request = result["request"]
            bar.step()
            if "error" in result:
                summary["failed"] += 1
                print(f"\n{file_stem(request)}: {result['error']}", file=sys.stderr)
                continue
            row = _write_result(local, spec, out, request, result)
            _write_atomic_line(manifest, row)
            summary["generated"] += 1
        bar.close()
        wall = time.perf_counter() - start
        summary.update(
            workers=n,
            threads_per_worker=threads,
            wall_seconds=wall,
            motions_per_second=summary["generated"] / max(wall, 1e-9),
        )
    with open(os.path.join(out, "run.json"), "w") as f:
        json.dump(summary, f, indent=1)
    return summary


def main(argv: Iterable[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m mofusion.batch", description=__doc__.split("\n\n")[0])
    p.add_argument("spec", help="the spec, JSON (see the module's help)")
    p.add_argument("--out", required=True, help="the output folder (made if missing; resumed if there)")
    p.add_argument("--workers", type=int, help="Ray actors (default: the cluster's CPUs / --threads)")
    p.add_argument("--threads", type=int, default=1, help="threads (and Ray CPUs) per worker")
    p.add_argument("--address", help="a Ray cluster (`auto`, `ray://HOST:10001`); default: start Ray here")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    a = p.parse_args(list(argv) if argv is not None else None)
    try:
        spec = load_spec(a.spec)
        s = run(spec, a.out, workers=a.workers, threads=a.threads, address=a.address, progress=not a.quiet)
    except (OSError, SpecError, json.JSONDecodeError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    line = f"{s['generated']} generated, {s['skipped']} already done, {s['failed']} failed"
    if "motions_per_second" in s:
        line += f"; {s['motions_per_second']:.2f} motions/s on {s['workers']} workers × {s['threads_per_worker']} threads"
    print(line)
    return 1 if s["failed"] else 0


if __name__ == "__main__":
    sys.exit(main())
