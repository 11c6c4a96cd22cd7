"""mofusion: diffusion motion synthesis on CPU (MoFusion, CVPR 2023), from Python.

Generate human motion from a prompt, free text or music, stream it chunk by chunk, measure it
as ``mofusion eval`` does, write it as BVH, and retarget it to a robot's joints. The work is
done by the Rust runtime with the GIL released; arrays come back as NumPy arrays.

    import mofusion
    model = mofusion.Model.load("models/bandai-text-int8.safetensors")
    walk = model.generate(prompt="a person walks happily", seconds=4, steps=20, seed=0)
    g1 = mofusion.retarget(walk, "g1")          # joint angles of Unitree G1 at 50 Hz
    mofusion.write_bvh(walk, "walk.bvh")

Many motions over many machines: ``python -m mofusion.batch SPEC.json --out DIR`` (Ray).
"""

from . import errors
from ._mofusion import Model, Motion, Stream, TextEncoder, Trajectory, __version__, eval, retarget, write_bvh
from .errors import InputError, MofusionError, ModelError, OutputError, PromptError, RequestError, RobotError

__all__ = [
    "Model",
    "Motion",
    "Stream",
    "TextEncoder",
    "Trajectory",
    "eval",
    "retarget",
    "write_bvh",
    "errors",
    "MofusionError",
    "ModelError",
    "PromptError",
    "RequestError",
    "InputError",
    "OutputError",
    "RobotError",
    "__version__",
]
