"""polyrsa from Python: saturated random sequential adsorption (RSA) packings of polydisks.

    >>> import polyrsa
    >>> p = polyrsa.pack(shape="dimer_x05", world=50, seed=0, backend="cpu")
    >>> p.saturated, round(p.theta, 3), p.x.shape == p.y.shape
    (True, ..., True)

The same arguments give the same packing as the CLI (`polyrsa run --shape dimer_x05 --world 50
--seed 0`), bit for bit. Packings run in polyrsa's Rust library with the GIL released; Ctrl-C
raises KeyboardInterrupt within about a second (with ``out=`` the folder then holds a state that
:func:`resume` or ``polyrsa run --resume`` continues). Bad input raises ValueError with the CLI's
message, a GPU or file failure RuntimeError.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from dataclasses import dataclass, field
from typing import Any, Dict, Iterator, List, Optional, Sequence, Tuple, Union

import numpy as np

from . import _polyrsa

__version__ = _polyrsa.__version__

__all__ = ["Packing", "pack", "series", "read", "resume", "analyze", "BUILTIN_SHAPES"]

#: The builtin shapes (``polyrsa run --shape NAME``).
BUILTIN_SHAPES = tuple(_polyrsa.BUILTIN_SHAPES)

PathLike = Union[str, "os.PathLike[str]"]
World = Union[int, Tuple[int, int]]
Polydisk = Union[str, Sequence[Tuple[float, float, float]]]


@dataclass(repr=False)
class Packing:
    """One packing: the placed shapes as numpy arrays and its record.

    ``x``, ``y`` (world units, the cell side is the shape's enclosing diameter unless chosen),
    ``angle`` (radians) and ``time`` (dimensionless time of placement) are float64 arrays of one
    entry per shape, in the order of placement. ``shape`` is the polydisk's disks as
    ``(x, y, r)`` rows, ``box`` the box's sides ``(Lx, Ly)``, ``boundary`` what lies beyond its
    edges (``"periodic"``, ``"free"`` or ``"wall"``), ``theta`` the packing
    fraction (results.json's ``density``), ``results`` the run's results.json record.
    """

    x: np.ndarray
    y: np.ndarray
    angle: np.ndarray
    time: np.ndarray
    results: Dict[str, Any] = field(default_factory=dict)

    @property
    def configuration(self) -> Dict[str, Any]:
        return self.results.get("configuration", {})

    @property
    def summary(self) -> Dict[str, Any]:
        return self.results.get("summary", {})

    @property
    def theta(self) -> float:
        """The packing fraction: shapes x shape area / world area."""
        return float(self.summary.get("density", float("nan")))

    @property
    def saturated(self) -> bool:
        """Whether no further shape fits anywhere (the run's own verdict)."""
        return bool(self.summary.get("saturated", False))

    @property
    def seed(self) -> Optional[int]:
        return self.configuration.get("seed")

    @property
    def shape(self) -> np.ndarray:
        """The polydisk: one row (x, y, r) per disk, in world units."""
        c = self.configuration
        positions = np.asarray(c.get("fig_positions", []), dtype=np.float64).reshape(-1, 2)
        radii = np.asarray(c.get("fig_radiuses", []), dtype=np.float64).reshape(-1, 1)
        return np.hstack([positions, radii])

    @property
    def boundary(self) -> str:
        """What lies beyond the box's edges: "periodic", "free" or "wall" (results.json records
        the latter two; a record without the key is periodic)."""
        return str(self.configuration.get("boundary", "periodic"))

    @property
    def box(self) -> Tuple[float, float]:
        """The box's sides (Lx, Ly) in world units."""
        c = self.configuration
        cells = c.get("cell_num_world_size", [0, 0])
        side = float(c.get("cell_size", 0.0))
        return (cells[0] * side, cells[1] * side)

    def __len__(self) -> int:
        return int(self.x.shape[0])

    def __repr__(self) -> str:
        state = "saturated" if self.saturated else "NOT saturated"
        lx, ly = self.box
        return (
            f"<polyrsa.Packing {len(self)} shapes of {len(self.shape)} disk(s) in a "
            f"{lx:g} x {ly:g} {self.boundary} box, theta {self.theta:.6f}, {state}, seed {self.seed}>"
        )

    def save(self, dir: PathLike, format: Union[str, Sequence[str]] = "csv") -> str:
        """Writes the packing into folder ``dir`` as ``polyrsa run`` does: packing.FORMAT for
        each ``format`` (``"csv"``, ``"npy"``, ``"xyz"``, ``"gsd"``, or a list of them; gsd
        for OVITO and HOOMD-blue, with the polydisk as a SphereUnion) and results.json, so that
        ``polyrsa check``, ``analyze`` and ``draw`` read it. Refuses a folder that holds a
        packing. Returns the folder."""
        formats = [format] if isinstance(format, str) else list(format)
        _polyrsa.save(
            os.fspath(dir),
            np.ascontiguousarray(self.x, dtype=np.float64),
            np.ascontiguousarray(self.y, dtype=np.float64),
            np.ascontiguousarray(self.angle, dtype=np.float64),
            np.ascontiguousarray(self.time, dtype=np.float64),
            json.dumps(self.results),
            formats,
        )
        return os.fspath(dir)


def _world(world: World) -> Tuple[int, int]:
    if isinstance(world, (int, np.integer)):
        w = int(world)
        return (w, w)
    try:
        cx, cy = world
    except (TypeError, ValueError):
        raise ValueError(f"world: expected a number of cells or (cx, cy), got {world!r}") from None
    return (int(cx), int(cy))


def _packing(columns, record: str) -> Packing:
    x, y, angle, time = columns
    return Packing(x=x, y=y, angle=angle, time=time, results=json.loads(record))


def pack(
    shape: Optional[str] = None,
    *,
    polydisk: Optional[Polydisk] = None,
    world: World = 75,
    seed: int = 0,
    backend: str = "auto",
    pipeline: str = "device",
    precision: Optional[str] = None,
    added: Optional[int] = None,
    threshold: Optional[float] = None,
    voxel_cap: Optional[int] = None,
    max_seconds: Optional[float] = None,
    max_iterations: Optional[int] = None,
    out: Optional[PathLike] = None,
    force: bool = False,
    packing_format: Union[str, Sequence[str]] = "csv",
    boundary: str = "periodic",
) -> Packing:
    """Makes one saturated packing and returns it.

    ``shape`` is a builtin name (:data:`BUILTIN_SHAPES`, default ``"dimer_x05"``) or ``polydisk``
    the disks: the CLI's RSA3D string (``"2 xy -0.5 0 1 0.5 0 1"``) or a list of ``(x, y, r)``.
    ``world`` is the box in cells (``100`` or ``(100, 50)``), and ``boundary`` what lies beyond
    its edges: ``"periodic"`` (the default), ``"free"`` (RSA3D's: centres in the box, shapes may
    stick out) or ``"wall"`` (every disk inside); theta is N x shape area / box area in each
    case. ``backend`` is
    ``"auto"`` (the GPU if one works, else the CPU emulation), ``"cpu"`` or ``"cuda"``;
    ``pipeline``, ``precision``, ``added`` (K), ``threshold`` (T) and ``voxel_cap`` are the CLI's
    flags of the same names (None: polyrsa chooses). ``max_seconds`` / ``max_iterations`` stop
    it unsaturated. With ``out`` the run writes its folder as ``polyrsa run --out`` does
    (refusing a folder that holds a run unless ``force``), and can be resumed if interrupted;
    ``packing_format`` is its ``--packing-format`` (``"csv"``, ``"npy"``, ``"xyz"``, ``"gsd"``
    or a list of them).
    """
    formats = [packing_format] if isinstance(packing_format, str) else list(packing_format)
    columns, record = _polyrsa.pack(
        shape,
        polydisk,
        _world(world),
        int(seed),
        backend,
        pipeline,
        precision,
        added,
        threshold,
        voxel_cap,
        max_seconds,
        max_iterations,
        None if out is None else os.fspath(out),
        bool(force),
        formats,
        boundary,
    )
    return _packing(columns, record)


def series(
    shape: Optional[str] = None,
    *,
    collectors: Optional[int] = None,
    until_se: Optional[float] = None,
    seed: int = 0,
    **arguments: Any,
) -> Iterator[Packing]:
    """Yields the packings of seeds ``seed``, ``seed + 1``, ... as each finishes: ``collectors``
    of them (``polyrsa run --collectors N --seed S``), or with ``until_se`` until the standard
    error of theta over them is at most the target (``polyrsa run --until-se E``: at least 10
    packings, in seed order, ``collectors`` then an upper bound, else 100,000; a packing that
    stops unsaturated ends the series, as the rule cannot look past it). The other arguments
    are :func:`pack`'s (without ``out``)."""
    if "out" in arguments:
        raise ValueError("out: series yields packings in memory; use pack(out=...) per packing")
    if until_se is None:
        if collectors is None:
            raise ValueError("collectors: give the number of packings (or until_se)")
        if int(collectors) < 1:
            raise ValueError("collectors: must be at least 1")
        for i in range(int(collectors)):
            yield pack(shape, seed=int(seed) + i, **arguments)
        return
    target = float(until_se)
    if not (math.isfinite(target) and target > 0):
        raise ValueError(f"until_se: {until_se!r} must be a finite number above 0")
    bound = _polyrsa.UNTIL_SE_UPPER_BOUND if collectors is None else int(collectors)
    if bound < _polyrsa.UNTIL_SE_LEAST:
        raise ValueError(
            f"collectors: with until_se it is the upper bound, at least {_polyrsa.UNTIL_SE_LEAST}"
        )
    densities: List[float] = []
    for i in range(bound):
        packing = pack(shape, seed=int(seed) + i, **arguments)
        yield packing
        if not packing.saturated:
            return
        densities.append(packing.theta)
        if _polyrsa.until_se_met(densities, target):
            return


def read(dir: PathLike) -> Union[Packing, List[Packing]]:
    """Reads the folder ``polyrsa run`` wrote: its packing, or the list of a series' packings."""
    packings = [_packing(columns, record) for _, columns, record in _polyrsa.read(os.fspath(dir))]
    return packings[0] if len(packings) == 1 else packings


def resume(dir: PathLike, backend: Optional[str] = None) -> Union[Packing, List[Packing]]:
    """Continues the interrupted series in ``dir`` (``polyrsa run --resume DIR``) and reads it."""
    _polyrsa.resume(os.fspath(dir), backend)
    return read(dir)


def analyze(
    dirs_or_packings: Union[PathLike, Packing, Sequence[Union[PathLike, Packing]]],
    *,
    r_max: float = 5.0,
    bins_per_diameter: int = 50,
    points_per_decade: int = 20,
) -> Dict[str, Any]:
    """The numbers of ``polyrsa analyze DIRS`` (analysis.json) as a dict, pooled over the
    saturated packings of run folders and/or :class:`Packing` objects (saved for it into a
    temporary folder each): theta with its standard error, the kinetics fit, and the curves as
    numpy arrays: ``g_r`` (``r``, ``r_over_diameter``, ``g``, and ``orientation`` for shapes
    with one) and ``theta_t`` (``t``, ``theta_mean``, ``theta_se``), and for a free or walled
    box ``density_profile`` (``distance_from``, ``distance_to``, ``theta_mean``, ``theta_se``:
    theta against the distance to the nearest edge)."""
    items = dirs_or_packings
    if isinstance(items, (str, os.PathLike, Packing)):
        items = [items]
    with tempfile.TemporaryDirectory(prefix="polyrsa-analyze-") as scratch:
        dirs = []
        for i, item in enumerate(items):
            if isinstance(item, Packing):
                dirs.append(item.save(os.path.join(scratch, f"packing-{i}")))
            else:
                dirs.append(os.fspath(item))
        text = _polyrsa.analyze(dirs, float(r_max), int(bins_per_diameter), int(points_per_decade))
    result = json.loads(text)
    # (density_profile: free and walled boxes only)
    for curve in ("g_r", "theta_t", "density_profile"):
        if isinstance(result.get(curve), dict):
            result[curve] = {
                k: (np.asarray(v, dtype=np.float64) if v is not None else None)
                for k, v in result[curve].items()
            }
    return result
