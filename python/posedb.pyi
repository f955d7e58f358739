"""posedb: find the same pose across motion-capture files whose skeletons
differ. Bindings of the posedb Rust library (the code the command line
runs)."""

from os import PathLike
from typing import Dict, List, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

_Path = Union[str, "PathLike[str]"]

class Error(Exception):
    """Every posedb error."""

class ReadError(Error):
    """A file that cannot be read or parsed (names the file and line)."""

class AnalysisError(Error):
    """A skeleton that cannot be analysed as a humanoid."""

class StoreError(Error):
    """A store that cannot be opened, read or written."""

class RequestError(Error):
    """A request the store cannot answer: unknown clip, frame out of range, bad argument."""

class Clip:
    """A motion file read and analysed."""

    path: str
    animation: Optional[str]
    joint_names: List[str]
    parents: List[int]
    fps: float
    frame_count: int
    groups: Dict[str, List[str]]
    up_axis: str
    def positions(self) -> npt.NDArray[np.float32]:
        """Global joint positions in file units, (frames, joints, 3)."""
    def clouds(self) -> npt.NDArray[np.float32]:
        """The descriptor of every frame: (frames, 16, 3) unit directions."""

class Comparison:
    distance: float
    similarity: float
    groups: Dict[str, float]
    yaw_degrees: float

class FrameMatch:
    frame: int
    time: float
    distance: float
    similarity: float

class Match:
    clip: str
    frame: int
    time: float
    distance: float
    similarity: float

def read(path: _Path) -> Clip:
    """Reads and analyses a motion file (BVH, AMC, glTF/GLB, FBX;
    ``FILE#ANIMATION`` for one animation)."""

def compare(
    a: Union[_Path, Clip],
    b: Union[_Path, Clip],
    frame_a: int = 0,
    frame_b: Optional[int] = None,
    k: int = 10,
) -> Union[Comparison, List[FrameMatch]]:
    """A pair of frames gives a Comparison; without ``frame_b``, the ``k``
    frames of ``b`` most like frame ``frame_a`` of ``a``."""

class Db:
    def ingest(self, paths: Sequence[_Path]) -> Dict[str, object]: ...
    def query(
        self,
        path: _Path,
        frame: int = 0,
        k: int = 10,
        exact: bool = False,
        all_frames: bool = False,
        exclude_self: bool = False,
        per_clip: Optional[int] = None,
        clips: Optional[List[str]] = None,
        skeleton: Optional[int] = None,
        min_similarity: Optional[float] = None,
    ) -> List[Match]: ...
    def query_stored(
        self,
        clip: str,
        frame: int = 0,
        k: int = 10,
        exact: bool = False,
        exclude_self: bool = False,
        per_clip: Optional[int] = None,
        clips: Optional[List[str]] = None,
        skeleton: Optional[int] = None,
        min_similarity: Optional[float] = None,
    ) -> List[Match]: ...
    def query_positions(
        self,
        positions: npt.ArrayLike,
        parents: Sequence[int],
        names: Optional[List[str]] = None,
        k: int = 10,
        rest: Optional[npt.ArrayLike] = None,
        exact: bool = False,
        per_clip: Optional[int] = None,
        clips: Optional[List[str]] = None,
        skeleton: Optional[int] = None,
        min_similarity: Optional[float] = None,
    ) -> List[Match]: ...
    def info(self) -> Dict[str, int]: ...
    def list(self) -> List[Dict[str, object]]: ...
    def remove(self, name: str) -> bool: ...
    def export(
        self, clip: str, out: _Path, frame: int = 0, before: float = 0.0, after: float = 0.0
    ) -> int: ...

def open(path: _Path, read_only: bool = False) -> Db:
    """Opens (or creates) a store."""
