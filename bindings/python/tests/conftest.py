"""Where the tests find the repository's builds and models.

The tests need the workspace built (`cargo build --release`: the `mofusion` CLI and
`libmofusion.a`, which they compare the package's bits with) and the package installed
(`maturin build` + `pip install`), as `.ci/run` does.
"""

import os
import pathlib
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[3]
SHIPPED = ROOT / "models" / "bandai-text-int8.safetensors"
AUDIO = ROOT / "models" / "bandai-audio-int8.safetensors"
TINY = ROOT / "tests" / "data" / "reference"
CLI = ROOT / "target" / "release" / "mofusion"


def cli(*args, check=True):
    r = subprocess.run([str(CLI), *map(str, args)], capture_output=True, text=True)
    if check and r.returncode != 0:
        raise AssertionError(f"mofusion {' '.join(map(str, args))}: {r.stderr}")
    return r


@pytest.fixture(scope="session")
def shipped():
    import mofusion

    return mofusion.Model.load(SHIPPED, threads=1)


@pytest.fixture(scope="session")
def c_generate(tmp_path_factory):
    """The C helper, built against the workspace's libmofusion.a."""
    exe = tmp_path_factory.mktemp("c") / "c_generate"
    lib = ROOT / "target" / "release" / "libmofusion.a"
    subprocess.run(
        ["cc", "-O2", f"-I{ROOT / 'runtime' / 'include'}", str(pathlib.Path(__file__).parent / "c_generate.c"),
         str(lib), "-lpthread", "-ldl", "-lm", "-o", str(exe)],
        check=True,
    )
    return exe
