"""The Rust extension under polyrsa (python/src/lib.rs); use the functions of polyrsa itself."""

from typing import List, Optional, Sequence, Tuple, Union

import numpy as np

__version__: str
BUILTIN_SHAPES: List[str]
UNTIL_SE_LEAST: int
UNTIL_SE_UPPER_BOUND: int

_Columns = Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]

def pack(
    shape: Optional[str],
    polydisk: Optional[Union[str, Sequence[Tuple[float, float, float]]]],
    world: Tuple[int, int],
    seed: int,
    backend: str,
    pipeline: str,
    precision: Optional[str],
    added: Optional[int],
    threshold: Optional[float],
    voxel_cap: Optional[int],
    max_seconds: Optional[float],
    max_iterations: Optional[int],
    out: Optional[str],
    force: bool,
    packing_formats: List[str],
    boundary: str,
) -> Tuple[_Columns, str]: ...
def read(dir: str) -> List[Tuple[Optional[int], _Columns, str]]: ...
def resume(dir: str, backend: Optional[str] = None) -> bool: ...
def analyze(
    dirs: List[str], r_max: float = 5.0, bins_per_diameter: int = 50, points_per_decade: int = 20
) -> str: ...
def save(
    dir: str,
    x: np.ndarray,
    y: np.ndarray,
    angle: np.ndarray,
    time: np.ndarray,
    record: str,
    formats: List[str],
) -> None: ...
def until_se_met(densities: List[float], target: float) -> bool: ...
