"""Point clouds: a depth camera's points as sphere obstacles, thinned by a voxel grid.

The paper watches the cell with "multiple 3D cameras"; one camera gives 10⁴–10⁵ points a frame. Each
point becomes a sphere of one radius (:meth:`~cobot_avoidance.obstacles.Obstacles.from_points`),
and :func:`voxel_downsample` keeps one point per occupied cube of side ``voxel`` (the centroid of its
points, with their mean velocity), which bounds the count by the volume seen rather than by the
camera's resolution. Every point of a voxel lies within the voxel's diagonal, voxel·√3, of its
centroid, so a sphere of radius r + voxel·√3 at the centroid covers the voxel's spheres of radius r.

Scenario files read clouds from NumPy ``.npy`` files (:func:`read_points`), at most
:data:`MAX_POINTS` points each and in all, so that a file cannot exhaust the memory.

Units: m, m/s.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import InputError

#: Most points one cloud file may hold, and all of a scenario's clouds together (before any voxel
#: downsampling): 10⁶ points are 24 MB as float64, ten frames of a 10⁵-point camera.
MAX_POINTS = 1_000_000

#: Clouds of at least this many points get a :class:`CloudIndex` (below, the compiled step's plain pass
#: over every point is as fast).
INDEX_MIN_POINTS = 4096
#: Points per occupied voxel the index aims at (the voxel's side follows from the cloud's bounding box).
INDEX_POINTS_PER_BLOCK = 4


@dataclass(frozen=True)
class CloudIndex:
    """A cloud's points grouped by voxel, for the compiled step to skip the groups far from the arm.

    Built once per cloud by :meth:`~cobot_avoidance.obstacles.Obstacles.from_points` (with the cloud's
    arrays made read-only, so that it stays true); the step uses it only while those arrays are
    read-only, and its result is the same with or without it (``_kernel.c``, ``cloud_pairs``).

    Attributes:
        blocks: (B, 6) per occupied voxel: its centre c_b (3, in [m]), a radius R_b in [m]
            with |c_m − c_b| + r_m <= R_b for each of its points m (rounding included), the position
            of its first point in ``order`` and its number of points.
        order: (P,) the point indices, voxel by voxel (float64, exact).
    """

    blocks: np.ndarray
    order: np.ndarray


def cloud_index(points: np.ndarray, radii: np.ndarray) -> CloudIndex | None:
    """The :class:`CloudIndex` of finite (P, 3) points with radii (P,) >= 0 in [m], C-contiguous float64;
    ``None`` below :data:`INDEX_MIN_POINTS` points or without the compiled step (the only reader).

    The voxels are cubes of a grid over the cloud's bounding box, about :data:`INDEX_POINTS_PER_BLOCK`
    points each (``_kernel.c``, ``voxel_grid``: one pass to bound the cloud, a counting sort by voxel).
    """
    build = getattr(_compiled(), "cloud_index", None)
    if points.shape[0] < INDEX_MIN_POINTS or build is None:
        return None
    blocks, order = build(points, radii, INDEX_POINTS_PER_BLOCK)
    for a in (blocks, order):
        a.setflags(write=False)
    return CloudIndex(blocks, order)


def _compiled():
    """The compiled module, or ``None`` when it is not built."""
    try:
        from . import _kernel  # type: ignore[attr-defined]
    except ImportError:
        return None
    return _kernel


def voxel_downsample(points, voxel: float, velocities=None) -> tuple[np.ndarray, np.ndarray | None]:
    """One point per occupied voxel: the centroid of the points in it, and their mean velocity.

    The voxels are the cubes [i·voxel, (i+1)·voxel) × [j·voxel, ...) × [k·voxel, ...) of a grid fixed
    to the world origin, so the result does not depend on the order of the points; the voxels come
    out sorted by (i, j, k).

    Args:
        points: (P, 3) positions, in [m], finite.
        voxel: The cube's side, in [m], > 0.
        velocities: (P, 3) velocities, in [m/s], or ``None``.

    Returns:
        (V, 3) centroids, in [m], and (V, 3) mean velocities, in [m/s] (``None`` without velocities).

    Raises:
        InputError: on a shape that is not (P, 3), non-finite values, or a voxel that is not > 0.
    """
    p = _finite_points(points, "points", "m")
    voxel = _positive(voxel, "voxel")
    v = None if velocities is None else _finite_points(velocities, "velocities", "m/s")
    if v is not None and v.shape != p.shape:
        raise InputError("velocities", f"shape {v.shape} does not match points {p.shape}", "one velocity per point")
    if not p.shape[0]:
        return p.copy(), None if v is None else v.copy()
    extent = float(np.abs(p).max()) / voxel
    if extent >= 2.0**62:
        raise InputError("voxel", f"{voxel:g} m is too small for points up to {float(np.abs(p).max()):g} m from the "
                         "origin", "a voxel > |coordinate| / 2^62")
    cells = np.floor(p / voxel).astype(np.int64)
    _, inverse, counts = np.unique(_cell_keys(cells), return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)

    def mean(x: np.ndarray) -> np.ndarray:
        return np.stack([np.bincount(inverse, weights=x[:, i], minlength=counts.size) for i in range(3)],
                        axis=1) / counts[:, None]

    return mean(p), None if v is None else mean(v)


def _cell_keys(cells: np.ndarray) -> np.ndarray:
    """One sortable key per row of (P, 3) integer cells, ordered as the rows (i, j, k) are: the
    row-major index in the cells' bounding grid, or the rows themselves when that grid is too big."""
    lo = cells.min(axis=0)
    span = cells.max(axis=0) - lo + 1
    if float(np.prod(span.astype(float))) < 2.0**62:
        return np.ravel_multi_index(tuple((cells - lo).T), tuple(int(s) for s in span))
    return np.ascontiguousarray(cells).view([("i", np.int64), ("j", np.int64), ("k", np.int64)]).reshape(-1)


def read_points(path: Path, field: str, budget: int = MAX_POINTS) -> np.ndarray:
    """The (P, 3) float array of a ``.npy`` file, in [m], checked before it is loaded.

    The header is read first: a file that is not a ``.npy`` array of (P, 3) real numbers, or holds
    more than ``budget`` points (at most :data:`MAX_POINTS`), is refused without loading its data.
    Pickled objects are never loaded.

    Raises:
        InputError: naming ``field``, for a missing file, another format, another shape or type, too
            many points, or NaN/inf values.
    """
    allowed = f"a .npy file of a (P, 3) array of points in m, P <= {budget:,}, relative to the scenario file"
    if not path.is_file():
        raise InputError(field, f"{path} " + ("is a directory" if path.is_dir() else "does not exist"), allowed)
    try:
        with open(path, "rb") as f:
            version = np.lib.format.read_magic(f)
            header = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
            shape, _, dtype = header(f)
    except (ValueError, OSError) as exc:
        raise InputError(field, f"{path.name} is not a NumPy .npy file ({exc})", allowed) from None
    if dtype.kind not in "fiu":
        raise InputError(field, f"{path.name} holds {dtype} values", allowed)
    if len(shape) != 2 or shape[1] != 3:
        hint = " (transposed? one row per point)" if len(shape) == 2 and shape[0] == 3 else ""
        raise InputError(field, f"{path.name} has shape {shape}{hint}", allowed)
    if shape[0] > budget:
        raise InputError(field, f"{path.name} holds {shape[0]:,} points, more than the {budget:,} left", allowed
                         + " (all clouds together), or downsample it first (cobot_avoidance.clouds.voxel_downsample)")
    try:
        points = np.load(path, allow_pickle=False).astype(float, copy=False)
    except (ValueError, OSError) as exc:
        raise InputError(field, f"{path.name} could not be read ({exc})", allowed) from None
    bad = ~np.isfinite(points).all(axis=1)
    if bad.any():
        raise InputError(field, f"{path.name} holds NaN or inf (row {int(np.argmax(bad))})",
                         "finite points: drop a camera's invalid pixels first")
    return np.ascontiguousarray(points)


def _finite_points(values, field: str, unit: str) -> np.ndarray:
    try:
        a = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise InputError(field, "must be numbers", f"a (P, 3) array in {unit}") from None
    if a.ndim == 1 and a.shape[0] == 0:
        a = a.reshape(0, 3)
    if a.ndim != 2 or a.shape[1] != 3:
        hint = " (transposed? one row per point)" if a.ndim == 2 and a.shape[0] == 3 else ""
        raise InputError(field, f"has shape {a.shape}{hint}", f"a (P, 3) array in {unit}")
    if not np.isfinite(a).all():
        raise InputError(f"{field}[{int(np.argmax(~np.isfinite(a).all(axis=1)))}]", "holds NaN or inf",
                         f"finite values in {unit}")
    return np.ascontiguousarray(a)


def _positive(value, field: str) -> float:
    if isinstance(value, bool):
        raise InputError(field, "must be a number, got a boolean", "a length > 0 m")
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InputError(field, f"must be a number, got {type(value).__name__}", "a length > 0 m") from None
    if not (x > 0.0 and np.isfinite(x)):
        raise InputError(field, f"must be > 0 and finite, got {x:g}", "a length > 0 m")
    return x
