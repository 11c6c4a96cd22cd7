"""Type stubs of the native module; the docstrings are the module's own (``help()`` shows them)."""

from os import PathLike
from typing import Any, Iterator, Optional, Union

import numpy as np
import numpy.typing as npt

_Path = Union[str, PathLike[str]]
_Floats = npt.ArrayLike

__version__: str

class TextEncoder:
    @staticmethod
    def load(path: _Path) -> TextEncoder: ...
    def __call__(self, text: str) -> npt.NDArray[np.float32]: ...

class Motion:
    positions: npt.NDArray[np.float32]
    contacts: npt.NDArray[np.float32]
    contact_joints: list[int]
    fps: float
    generate_seconds: Optional[float]
    @property
    def frames(self) -> int: ...
    @property
    def joints(self) -> int: ...
    @property
    def joint_names(self) -> list[str]: ...
    @property
    def seconds(self) -> float: ...
    def write(self, path: _Path, *, rigid: bool = False) -> list[str]: ...
    def __len__(self) -> int: ...

class Stream(Iterator[tuple[int, npt.NDArray[np.float32]]]):
    @property
    def frames(self) -> int: ...
    def __iter__(self) -> Stream: ...
    def __next__(self) -> tuple[int, npt.NDArray[np.float32]]: ...
    def change(
        self,
        *,
        prompt: Optional[str] = None,
        text: Optional[str] = None,
        text_encoder: Optional[TextEncoder] = None,
        condition: Optional[_Floats] = None,
        steps: Optional[int] = None,
        eta: Optional[float] = None,
        guidance: Optional[float] = None,
    ) -> None: ...

class Model:
    @staticmethod
    def load(path: _Path, *, threads: Optional[int] = None) -> Model: ...
    @staticmethod
    def from_bytes(data: bytes, *, threads: Optional[int] = None) -> Model: ...
    @property
    def info(self) -> dict[str, Any]: ...
    @property
    def prompts(self) -> list[str]: ...
    @property
    def skeleton(self) -> dict[str, Any]: ...
    @property
    def fps(self) -> float: ...
    @property
    def joints(self) -> int: ...
    def generate(
        self,
        *,
        prompt: Optional[str] = None,
        text: Optional[str] = None,
        text_encoder: Optional[TextEncoder] = None,
        condition: Optional[_Floats] = None,
        music: Optional[Union[_Path, _Floats]] = None,
        sample_rate: Optional[int] = None,
        seconds: Optional[float] = None,
        frames: Optional[int] = None,
        steps: Optional[int] = None,
        eta: Optional[float] = None,
        spacing: str = "trailing",
        ddpm: bool = False,
        seed: int = 0,
        guidance: Optional[float] = None,
        known: Optional[_Floats] = None,
        mask: Optional[npt.ArrayLike] = None,
        foot_lock: bool = False,
        rigid: bool = False,
    ) -> Motion: ...
    def stream(
        self,
        *,
        prompt: Optional[str] = None,
        text: Optional[str] = None,
        text_encoder: Optional[TextEncoder] = None,
        condition: Optional[_Floats] = None,
        music: Optional[Union[_Path, _Floats]] = None,
        sample_rate: Optional[int] = None,
        seconds: Optional[float] = None,
        frames: Optional[int] = None,
        steps: Optional[int] = None,
        eta: Optional[float] = None,
        spacing: str = "trailing",
        ddpm: bool = False,
        seed: int = 0,
        guidance: Optional[float] = None,
        known: Optional[_Floats] = None,
        mask: Optional[npt.ArrayLike] = None,
        window_frames: Optional[int] = None,
        overlap_frames: Optional[int] = None,
    ) -> Stream: ...
    def motion(self, positions: _Floats, contacts: Optional[_Floats] = None) -> Motion: ...

class Trajectory:
    @property
    def robot(self) -> str: ...
    @property
    def rate(self) -> float: ...
    @property
    def scale(self) -> float: ...
    @property
    def frames(self) -> int: ...
    @property
    def joint_names(self) -> list[str]: ...
    @property
    def q(self) -> npt.NDArray[np.float64]: ...
    @property
    def root(self) -> npt.NDArray[np.float64]: ...
    @property
    def feet(self) -> list[str]: ...
    @property
    def planted(self) -> npt.NDArray[np.bool_]: ...
    @property
    def rms(self) -> npt.NDArray[np.float64]: ...
    def columns(self, *, qpos: bool = False) -> list[str]: ...
    def table(self, *, qpos: bool = False) -> npt.NDArray[np.float64]: ...
    def write(self, path: _Path, *, qpos: bool = False) -> None: ...

def eval(motion: Motion) -> dict[str, Optional[float]]: ...
def write_bvh(motion: Motion, path: _Path, *, rigid: bool = False) -> list[str]: ...
def retarget(
    motion: Motion, robot: str, *, map: Optional[_Path] = None, rate: float = 50.0, foot_lock: bool = True
) -> Trajectory: ...
