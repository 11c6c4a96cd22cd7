"""The package gives the bits of the CLI and the C API, streams the same frames, releases the
GIL, and measures, writes and retargets as the CLI does."""

import inspect
import json
import threading
import time

import numpy as np
import pytest

import mofusion
from conftest import CLI, SHIPPED, cli

WALK = "a person walks happily"


@pytest.mark.parametrize("seconds,seed", [(4, 0), (6, 3)])
def test_the_same_seed_gives_the_bits_of_the_cli(shipped, tmp_path, seconds, seed):
    out = tmp_path / "walk.npy"
    cli("generate", SHIPPED, "--prompt", WALK, "--seconds", seconds, "--steps", 20, "--seed", seed,
        "--threads", 1, "-q", "-o", out)
    m = shipped.generate(prompt=WALK, seconds=seconds, steps=20, seed=seed)
    ours, theirs = m.positions, np.load(out)
    assert ours.shape == theirs.shape == (seconds * 30, 21, 3)
    assert ours.dtype == np.float32
    assert np.array_equal(ours.view(np.uint32), theirs.view(np.uint32))


def test_the_same_seed_gives_the_bits_of_the_c_api(shipped, tmp_path, c_generate):
    import subprocess

    raw = tmp_path / "walk.f32"
    subprocess.run([str(c_generate), str(SHIPPED), WALK, "4", "20", "7", str(raw)], check=True)
    theirs = np.fromfile(raw, dtype=np.float32).reshape(120, 21, 3)
    ours = shipped.generate(prompt=WALK, seconds=4, steps=20, seed=7).positions
    assert np.array_equal(ours.view(np.uint32), theirs.view(np.uint32))


def test_a_different_seed_gives_a_different_motion(shipped):
    a = shipped.generate(prompt=WALK, seconds=2, steps=10, seed=0).positions
    b = shipped.generate(prompt=WALK, seconds=2, steps=10, seed=1).positions
    assert not np.array_equal(a, b)


def test_arrays_are_the_runtimes_buffers_handed_over(shipped):
    m = shipped.generate(prompt=WALK, seconds=1, steps=4)
    p = m.positions
    # no copy on the way: the array's memory belongs to an object of the extension, not NumPy
    assert not p.flags["OWNDATA"] and p.base is not None and p.flags["C_CONTIGUOUS"]
    assert m.positions is p


def test_a_stream_gives_the_frames_of_a_whole_generation(shipped):
    whole = shipped.generate(prompt=WALK, seconds=8, steps=10, seed=2).positions
    chunks = list(shipped.stream(prompt=WALK, seconds=8, steps=10, seed=2))
    assert len(chunks) > 2
    starts = [s for s, _ in chunks]
    assert starts == sorted(starts) and starts[0] == 0
    joined = np.concatenate([c for _, c in chunks])
    assert np.array_equal(joined.view(np.uint32), whole.view(np.uint32))


def test_a_stream_changes_its_prompt_without_a_jump(shipped):
    s = shipped.stream(prompt=WALK, seconds=8, steps=10, seed=2)
    first = next(s)[1]
    with pytest.raises(mofusion.PromptError, match="unknown prompt `a person flies`"):
        s.change(prompt="a person flies")
    s.change(prompt="a person runs happily")
    rest = [c for _, c in s]
    motion = np.concatenate([first, *rest])
    assert motion.shape == (240, 21, 3)
    whole = shipped.generate(prompt=WALK, seconds=8, steps=10, seed=2).positions
    assert not np.array_equal(motion, whole), "the change took effect"
    # the seam moves the root no more than the motion's own largest step elsewhere
    root = motion[:, 0]
    steps = np.linalg.norm(np.diff(root, axis=0), axis=1)
    seam = steps[len(first) - 1]
    assert seam <= steps.max() and seam < 0.1, (seam, steps.max())


def test_the_gil_is_released_while_generating():
    model = mofusion.Model.load(SHIPPED, threads=1)
    model.generate(prompt=WALK, seconds=1, steps=2)  # NumPy's C API imported (an import lets go of the GIL)
    seen, done = [], threading.Event()

    def watch():
        while not done.is_set():
            seen.append(time.perf_counter())

    t = threading.Thread(target=watch)
    t.start()
    time.sleep(0.01)
    start = time.perf_counter()
    model.generate(prompt=WALK, seconds=8, steps=20)
    end = time.perf_counter()
    done.set()
    t.join()
    # how much of the call the watcher ran through (gaps under 1 ms): a call holding the GIL
    # lets it run only at its edges, one releasing it all along (2 cores; half on one)
    ticks = [s for s in seen if start < s < end]
    ran = sum(b - a for a, b in zip(ticks, ticks[1:]) if b - a < 1e-3)
    assert end - start > 0.05 and ran > 0.3 * (end - start), (end - start, ran)


def test_eval_gives_the_figures_of_mofusion_eval(shipped, tmp_path):
    m = shipped.generate(prompt="a person kicks normally", seconds=4, steps=10, seed=5)
    m.write(tmp_path / "kick.npy")
    theirs = json.loads(cli("eval", tmp_path / "kick.npy", "--json").stdout)["motions"][0]
    ours = mofusion.eval(m)
    theirs.pop("motion")
    assert ours == theirs


def test_write_bvh_writes_a_file_that_reads_back_as_the_motion(shipped, tmp_path):
    m = shipped.generate(prompt=WALK, seconds=2, steps=10)
    assert mofusion.write_bvh(m, tmp_path / "walk.bvh") == []
    text = (tmp_path / "walk.bvh").read_text()
    assert text.startswith("HIERARCHY\nROOT Hips") and "Frames: 60\n" in text
    back = json.loads(cli("eval", tmp_path / "walk.bvh", "--json").stdout)["motions"][0]
    assert abs(back["speed_m_s"] - mofusion.eval(m)["speed_m_s"]) < 1e-3


def test_retarget_gives_the_trajectory_of_mofusion_retarget(shipped, tmp_path):
    m = shipped.generate(prompt=WALK, seconds=2, steps=10)
    m.write(tmp_path / "walk.npy")
    cli("retarget", tmp_path / "walk.npy", "--robot", "g1", "-o", tmp_path / "g1.npy")
    t = mofusion.retarget(m, "g1")
    theirs = np.load(tmp_path / "g1.npy")
    assert t.table().shape == theirs.shape and t.q.shape == (t.frames, 29)
    assert np.array_equal(t.table().astype(np.float32), theirs)
    assert t.rate == 50 and len(t.joint_names) == 29 and t.planted.shape == (t.frames, 2)


def test_rigid_bones_have_the_rest_lengths(shipped):
    sk = shipped.skeleton
    raw = shipped.generate(prompt="a person kicks normally", seconds=4, steps=20, seed=1)
    rigid = shipped.generate(prompt="a person kicks normally", seconds=4, steps=20, seed=1, rigid=True)
    parents = np.array(sk["parents"][1:])
    rest = np.linalg.norm(np.array(sk["offsets"])[1:], axis=1)
    lengths = lambda p: np.linalg.norm(p[:, 1:] - p[:, parents], axis=-1)
    assert np.abs(lengths(raw.positions) - rest).max() > 0.01
    assert np.abs(lengths(rigid.positions) - rest).max() < 1e-5
    assert np.array_equal(raw.positions[:, 0], rigid.positions[:, 0])


def test_help_documents_every_argument_with_units():
    doc = mofusion.Model.generate.__doc__
    params = [p for p in inspect.signature(mofusion.Model.generate).parameters if p != "self"]
    assert len(params) == 18
    for p in params:
        assert f"    {p}:" in doc, f"generate's help does not document {p}"
    for unit in ("seconds", "metres", "Hz", "[frames, joints, 3]"):
        assert unit in doc


def test_model_info_prompts_and_skeleton(shipped):
    assert shipped.info["conditioning"] == "text" and shipped.fps == 30 and shipped.joints == 21
    assert WALK in shipped.prompts
    sk = shipped.skeleton
    assert sk["names"][0] == "Hips" and sk["parents"][0] == -1 and len(sk["offsets"]) == 21
    again = mofusion.Model.from_bytes(SHIPPED.read_bytes(), threads=1)
    a = again.generate(prompt=WALK, seconds=1, steps=4).positions
    assert np.array_equal(a, shipped.generate(prompt=WALK, seconds=1, steps=4).positions)
