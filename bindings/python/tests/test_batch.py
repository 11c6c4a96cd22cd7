"""`python -m mofusion.batch` on a local Ray: 40 requests over 2 workers are the bits of one
worker's run, the manifest's figures are `mofusion eval`'s, and a killed run finishes where
it stopped."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from conftest import SHIPPED, cli

ray = pytest.importorskip("ray")

PROMPTS = ["a person walks happily", "a person kicks normally", "a person bows sadly", "a person runs proudly"]


@pytest.fixture(scope="module")
def spec(tmp_path_factory):
    path = tmp_path_factory.mktemp("spec") / "spec.json"
    path.write_text(json.dumps({
        "model": str(SHIPPED),
        "prompts": PROMPTS,
        "seeds": {"start": 0, "count": 10},
        "seconds": [2],
        "steps": 10,
        "formats": ["npy", "bvh"],
    }))
    return path


def batch(spec, out, *args, **popen):
    cmd = [sys.executable, "-m", "mofusion.batch", str(spec), "--out", str(out), "--quiet", *map(str, args)]
    if popen:
        return subprocess.Popen(cmd, **popen)
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    return json.loads((out / "run.json").read_text())


def manifest(out):
    """The manifest's whole lines (a kill may leave the line being written cut short: the next
    run drops it, and read_manifest skips it)."""
    text = (out / "manifest.jsonl").read_text()
    return [json.loads(line) for line in text[: text.rfind("\n") + 1].splitlines()]


def motions(out):
    return {row["id"]: np.load(out / row["files"]["npy"]) for row in manifest(out)}


@pytest.fixture(scope="module")
def one_worker(spec, tmp_path_factory):
    out = tmp_path_factory.mktemp("one")
    run = batch(spec, out, "--workers", 1)
    assert run["generated"] == 40 and run["workers"] == 1
    return out


def test_two_workers_write_the_bits_of_one(spec, one_worker, tmp_path):
    run = batch(spec, tmp_path, "--workers", 2)
    assert run["generated"] == 40 and run["failed"] == 0 and run["workers"] == 2
    rows = manifest(tmp_path)
    assert len({r["worker"] for r in rows}) == 2, "both workers took requests"
    ours, theirs = motions(tmp_path), motions(one_worker)
    assert len(ours) == 40 and ours.keys() == theirs.keys()
    for k in ours:
        assert ours[k].shape == (60, 21, 3)
        assert np.array_equal(ours[k].view(np.uint32), theirs[k].view(np.uint32)), k
    assert all((tmp_path / r["files"]["bvh"]).read_text().startswith("HIERARCHY") for r in rows)
    # run again: nothing to do
    again = batch(spec, tmp_path, "--workers", 2)
    assert again["generated"] == 0 and again["skipped"] == 40


def test_the_manifests_figures_are_mofusion_evals(one_worker):
    rows = manifest(one_worker)[:3]
    theirs = json.loads(cli("eval", *[one_worker / r["files"]["npy"] for r in rows], "--json").stdout)["motions"]
    for row, t in zip(rows, theirs):
        t.pop("motion")
        assert row["metrics"] == t


def test_a_killed_run_finishes_without_redoing_done_requests(spec, one_worker, tmp_path):
    p = batch(spec, tmp_path, "--workers", 2, start_new_session=True, stdout=subprocess.DEVNULL,
              stderr=subprocess.DEVNULL)
    deadline = time.time() + 300
    lines = 0
    while time.time() < deadline and lines < 10:
        time.sleep(0.05)
        path = tmp_path / "manifest.jsonl"
        lines = path.read_text().count("\n") if path.exists() else 0
    assert lines >= 10, "the run wrote its first motions"
    os.killpg(p.pid, signal.SIGKILL)
    p.wait()
    before = manifest(tmp_path)
    assert 10 <= len(before) < 40, "killed mid-way"
    run = batch(spec, tmp_path, "--workers", 2)
    after = manifest(tmp_path)
    assert run["skipped"] == len(before) and run["generated"] == 40 - len(before)
    assert after[: len(before)] == before, "the done lines are kept as they were"
    ours, theirs = motions(tmp_path), motions(one_worker)
    assert ours.keys() == theirs.keys()
    assert all(np.array_equal(ours[k], theirs[k]) for k in ours)


def test_a_bad_spec_is_refused_before_anything_runs(tmp_path):
    spec = tmp_path / "bad.json"
    spec.write_text(json.dumps({"model": str(SHIPPED), "prompts": ["a person flies"]}))
    r = subprocess.run([sys.executable, "-m", "mofusion.batch", str(spec), "--out", str(tmp_path / "o")],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "prompts not in the model's bank: ['a person flies']" in r.stderr
    spec.write_text(json.dumps({"model": str(SHIPPED), "prompts": ["a person walks happily"], "sede": 3}))
    r = subprocess.run([sys.executable, "-m", "mofusion.batch", str(spec), "--out", str(tmp_path / "o")],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "unknown keys ['sede']" in r.stderr


def test_a_line_cut_by_a_kill_is_dropped_before_the_next_run_appends(tmp_path):
    from mofusion.batch import MANIFEST, _drop_cut_line, _write_atomic_line, read_manifest

    path = tmp_path / MANIFEST
    path.write_text(json.dumps({"id": "a", "files": {}}) + "\n" + '{"id": "b", "fi')
    _drop_cut_line(str(path))
    _write_atomic_line(str(path), {"id": "c", "files": {}})
    assert sorted(read_manifest(str(tmp_path))) == ["a", "c"]
    assert path.read_text().count("\n") == 2
