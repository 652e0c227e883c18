"""A mesh's signed distance sampled on a grid: clearance in constant time, conservative by a
documented bound (docs/obstacles.md#sampled-distance-grids).

The grid's nodes lie ``spacing`` apart (mm, the same on every axis) over the mesh's bounding box
grown by ``band`` on every side. Each node holds the exact signed distance (from the mesh's tree,
:mod:`contiplan.obstacles.bvh`) clamped to ``[-band, band]``, rounded to float32. Between nodes
the distance is interpolated trilinearly. Error bound: the signed distance ``d`` is 1-Lipschitz,
and so is its clamp ``c``; the interpolant is a convex combination ``sum_i w_i c(x_i)`` of the
cell's 8 corners, so ``|interp(x) - c(x)| <= sum_i w_i |x - x_i|``, which by Jensen (sqrt is
concave) is at most ``sqrt(sum_i w_i |x - x_i|^2) = h sqrt(sum_axes t(1 - t)) <= (sqrt 3 / 2) h``
(``t`` the position in the cell along an axis; the maximum, at a cell's centre, is reached by the
distance to a point there). float32 storage rounds each node by at most ``2^-24 |c|``; the bound
:func:`error_bound` adds ``2^-23`` times the largest ``|node|`` (the float64 arithmetic of the
interpolation is far below the second ``2^-24``).

Clearance uses ``interp - error`` (:func:`sdf_distance_kernel`): never more than the exact
distance (where ``d >= -band``; deeper inside it reports at least ``band - 2 error`` of
penetration), so a grid never calls a body clear that the exact tree would not. A value within
``error`` of the band's edge may be clamped: then (and outside the grid) the exact tree answers.

The grid is built by a compiled loop over its rows (parallel): each node asks the tree for the
nearest triangle within ``band`` only (cheap even deep inside the mesh); a node with none is
farther than ``band`` and takes the sign of the node before it on its row (two nodes ``spacing``
apart cannot lie ``band >= 2 spacing`` on opposite sides of the surface: ``d`` is 1-Lipschitz),
the row's first node lying outside the bounding box, so outside.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
from pathlib import Path
from typing import NamedTuple

import numpy as np
from numba import njit, prange

from contiplan.errors import FileFormatError, SceneError
from contiplan.obstacles.bvh import (
    MeshIndex,
    closest_triangle_kernel,
    kernel_arrays,
    pseudo_normal_kernel,
)
from contiplan.safe_io import atomic_write_bytes, read_npz

# Most nodes of one grid (float32: 256 MiB); a spacing that needs more is refused.
MAX_SDF_NODES = 1 << 26
# The band must hold at least this many spacings (the sign sweep needs band > spacing).
MIN_BAND_SPACINGS = 2.0
# Default band (mm) when the scene file gives none: distances up to it come from the grid.
DEFAULT_BAND_MM = 20.0
SDF_VERSION = 1
SDF_CACHE_SUFFIX = ".contiplan-sdf.npz"
# sqrt(3)/2: the interpolation's part of the bound, per unit of spacing
INTERPOLATION_FACTOR = math.sqrt(3.0) / 2.0
# float32 storage (2^-24 relative) plus as much again for the float64 interpolation
ROUNDING_FACTOR = 2.0**-23


class SDFGrid(NamedTuple):
    """A sampled signed distance field of one mesh.

    Attributes:
        values: Clamped signed distance at the nodes, shape (nx, ny, nz), float32, mm; node
            ``[i, j, k]`` lies at ``origin + (i, j, k) * spacing``.
        origin: The node ``[0, 0, 0]`` (3,), mm.
        spacing: Distance between neighbouring nodes, mm.
        band: Distances are clamped to ``[-band, band]``, mm.
        error: Bound of ``|interpolated - exact|`` where ``|exact| < band - error``, mm
            (:func:`error_bound`).
    """

    values: np.ndarray
    origin: np.ndarray
    spacing: float
    band: float
    error: float


def error_bound(spacing: float, largest: float) -> float:
    """Bound (mm) of the interpolated distance's error: ``(sqrt 3 / 2) spacing + 2^-23 largest``,
    ``largest`` the greatest ``|value|`` at a node (mm)."""
    return INTERPOLATION_FACTOR * spacing + ROUNDING_FACTOR * largest


def grid_layout(
    lower: np.ndarray, upper: np.ndarray, spacing: object, band: object, what: str
) -> tuple[float, float, np.ndarray, tuple[int, int, int]]:
    """Validated ``(spacing, band, origin, shape)`` of the grid over the box ``lower``-``upper``
    (each (3,), mm) grown by ``band`` (``None``: the larger of :data:`DEFAULT_BAND_MM` and
    :data:`MIN_BAND_SPACINGS` spacings).

    Raises:
        SceneError: ``spacing`` not a positive finite number, ``band`` not at least
            :data:`MIN_BAND_SPACINGS` spacings, or more than :data:`MAX_SDF_NODES` nodes.
    """
    values: list[float] = []
    for name, value in (("spacing", spacing), ("band", band)):
        if value is None and values:
            value = max(DEFAULT_BAND_MM, MIN_BAND_SPACINGS * values[0])
        try:
            number = math.nan if isinstance(value, bool) else float(value)  # type: ignore[arg-type]
        except (TypeError, ValueError):
            number = math.nan
        if not math.isfinite(number) or number <= 0.0:
            raise SceneError(f"{what}: sdf {name} must be a positive finite number, got {value!r}")
        values.append(number)
    step, width = values
    if width < MIN_BAND_SPACINGS * step:
        raise SceneError(
            f"{what}: sdf band must be at least {MIN_BAND_SPACINGS:g} spacings "
            f"({MIN_BAND_SPACINGS * step:g} mm), got {width:g} mm"
        )
    extent = np.asarray(upper, float) - np.asarray(lower, float) + 2.0 * width
    counts = [math.ceil(e / step) + 1 for e in extent]  # Python ints: no overflow
    if math.prod(counts) > MAX_SDF_NODES:
        raise SceneError(
            f"{what}: an sdf spacing of {step:g} mm needs {counts[0]} x {counts[1]} x "
            f"{counts[2]} nodes, more than the {MAX_SDF_NODES:,} allowed; use a larger spacing"
        )
    origin = np.asarray(lower, float) - width
    return step, width, origin, (counts[0], counts[1], counts[2])


def _mesh_layout(
    index: MeshIndex, signed: bool, spacing: object, band: object, what: str
) -> tuple[float, float, np.ndarray, tuple[int, int, int]]:
    """:func:`grid_layout` over the box of the mesh of ``index`` (its tree's root), refusing
    (SceneError) an open mesh that is ``signed``."""
    if signed and not index.closed:
        raise SceneError(f"{what}: a sampled distance grid needs a closed solid or a thin shell")
    root = index.arrays.nodes[0]
    return grid_layout(root[:3], root[3:6], spacing, band, what)


@njit(cache=True, parallel=True)
def _sample_kernel(bvh, signed, origin, spacing, band, values):
    """Fill ``values`` (nx, ny, nz) with the signed distance clamped to ``[-band, band]``, one
    (parallel) sweep per row along the first axis (see the module docstring)."""
    nx, ny, nz = values.shape
    limit = band * band
    for row in prange(ny * nz):
        j, k = row // nz, row % nz
        py, pz = origin[1] + j * spacing, origin[2] + k * spacing
        sign = 1.0  # node 0 lies outside the bounding box
        for i in range(nx):
            px = origin[0] + i * spacing
            d2, t, feature, bx, by, bz = closest_triangle_kernel(px, py, pz, bvh, 0, limit)
            if t < 0:
                values[i, j, k] = sign * band
                continue
            distance = np.sqrt(d2)
            if signed:
                nx_, ny_, nz_ = pseudo_normal_kernel(bvh, t, feature)
                if (px - bx) * nx_ + (py - by) * ny_ + (pz - bz) * nz_ < 0.0:
                    distance = -distance
            sign = 1.0 if distance >= 0.0 else -1.0
            values[i, j, k] = distance


def build_grid(index: MeshIndex, signed: bool, spacing: object, band: object,
               what: str = "mesh") -> SDFGrid:  # fmt: skip
    """Sample the signed distance of the mesh of ``index`` (its tree's root box) on a grid.

    Args:
        index: The mesh's index (:func:`contiplan.obstacles.bvh.build_index`).
        signed: Whether the mesh is a closed solid (signed by pseudo-normals); else a shell.
        spacing: Node spacing, mm (> 0).
        band: Distances clamped to ``[-band, band]``, mm (>= 2 spacings).
        what: Label for messages.

    Raises:
        SceneError: Bad ``spacing`` or ``band`` (see :func:`grid_layout`), or an open mesh
            that is ``signed``.
    """
    step, width, origin, shape = _mesh_layout(index, signed, spacing, band, what)
    values = np.empty(shape, np.float32)
    exact = np.empty(shape)  # float64 first: the float32 rounding is then exactly the cast's
    _sample_kernel(kernel_arrays(index.arrays), bool(signed), origin, step, width, exact)
    values[...] = exact
    return _grid(values, origin, step, width)


def _grid(values: np.ndarray, origin: np.ndarray, spacing: float, band: float) -> SDFGrid:
    values.setflags(write=False)
    origin = np.array(origin, float)
    origin.setflags(write=False)
    largest = float(np.abs(values).max()) if values.size else 0.0
    return SDFGrid(values, origin, spacing, band, error_bound(spacing, largest))


@njit(cache=True)
def sdf_distance_kernel(px, py, pz, values, mesh, first, bound, normal):
    """Conservative signed distance of ``p`` from a mesh's grid: ``interp - error`` (mm), or
    ``bound`` when that is no nearer.

    ``values`` is the scene's grids' nodes, flat (float32); ``mesh`` the mesh's row, whose
    columns from ``first`` on are the grid's offset in ``values``, its shape (3), origin (3),
    spacing, band and error. Returns ``(distance, status)``: ``status`` 0 when the grid answers
    (``normal`` (3,) then gets the interpolant's unit gradient if the distance is below
    ``bound``), 1 outside the grid, 2 where the grid cannot tell (a value that may be clamped
    at ``band``, or a bound below ``-band``): the exact tree must answer.
    """
    offset = int(mesh[first])
    nx, ny, nz = int(mesh[first + 1]), int(mesh[first + 2]), int(mesh[first + 3])
    h = mesh[first + 7]
    band, error = mesh[first + 8], mesh[first + 9]
    ux = (px - mesh[first + 4]) / h
    uy = (py - mesh[first + 5]) / h
    uz = (pz - mesh[first + 6]) / h
    if not (0.0 <= ux <= nx - 1 and 0.0 <= uy <= ny - 1 and 0.0 <= uz <= nz - 1):
        return bound, 1
    i, j, k = min(int(ux), nx - 2), min(int(uy), ny - 2), min(int(uz), nz - 2)
    tx, ty, tz = ux - i, uy - j, uz - k
    base = offset + (i * ny + j) * nz + k
    sy, sx = nz, ny * nz
    v000, v001 = float(values[base]), float(values[base + 1])
    v010, v011 = float(values[base + sy]), float(values[base + sy + 1])
    v100, v101 = float(values[base + sx]), float(values[base + sx + 1])
    v110, v111 = float(values[base + sx + sy]), float(values[base + sx + sy + 1])
    # along z, then y, then x; the gradient from the same partial interpolations
    a00, a01 = v000 + tz * (v001 - v000), v010 + tz * (v011 - v010)
    a10, a11 = v100 + tz * (v101 - v100), v110 + tz * (v111 - v110)
    b0, b1 = a00 + ty * (a01 - a00), a10 + ty * (a11 - a10)
    distance = b0 + tx * (b1 - b0) - error
    if distance + 2.0 * error >= band:
        return bound, 2  # maybe clamped: the distance may be larger than the grid tells
    if distance >= bound:
        # distance <= the exact one (where that is >= -band): nothing is nearer than bound
        return (bound, 0) if distance > -band else (bound, 2)
    gx = b1 - b0
    gy = (1.0 - tx) * (a01 - a00) + tx * (a11 - a10)
    c0 = (1.0 - ty) * (v001 - v000) + ty * (v011 - v010)
    c1 = (1.0 - ty) * (v101 - v100) + ty * (v111 - v110)
    gz = (1.0 - tx) * c0 + tx * c1
    norm = np.sqrt(gx * gx + gy * gy + gz * gz)
    if norm > 0.0:
        normal[0], normal[1], normal[2] = gx / norm, gy / norm, gz / norm
    else:
        normal[0], normal[1], normal[2] = 0.0, 0.0, 1.0
    return distance, 0


def sdf_cache_path(mesh_path: str | Path) -> Path:
    """Where the grid of ``mesh_path`` is cached: ``<mesh file>.contiplan-sdf.npz``."""
    mesh_path = Path(mesh_path)
    return mesh_path.with_name(mesh_path.name + SDF_CACHE_SUFFIX)


def _values_digest(values: np.ndarray) -> str:
    return hashlib.sha256(memoryview(np.ascontiguousarray(values)).cast("B")).hexdigest()


def read_cached_grid(path: str | Path, key: str, origin: np.ndarray,
                     shape: tuple[int, int, int]) -> np.ndarray | None:  # fmt: skip
    """The node values cached in ``path`` when written under ``key`` for a grid of ``shape``
    at ``origin`` (mm) and intact (their SHA-256); else ``None`` (missing, unreadable, stale,
    corrupt: the caller rebuilds)."""

    def check(headers: dict, metadata: dict) -> None:  # before any array is read
        header = headers.get("values")
        if set(headers) != {"values"} or header.shape != shape or header.dtype != np.float32:
            raise FileFormatError("not a grid of the expected shape")
        if metadata.get("key") != key:
            raise FileFormatError("made for other bytes or options")

    try:
        arrays, metadata = read_npz(path, "distance grid cache", check)
    except FileFormatError:
        return None
    values = np.ascontiguousarray(arrays["values"])
    if metadata.get("origin") != [float(v) for v in origin] or metadata.get(
        "digest"
    ) != _values_digest(values):
        return None
    return values if np.all(np.isfinite(values)) else None


def write_cached_grid(path: str | Path, key: str, grid: SDFGrid) -> bool:
    """Write ``grid``'s values to ``path`` under ``key``, atomically; ``False`` (nothing written)
    when the folder is not writable."""
    metadata = {"key": key, "origin": [float(v) for v in grid.origin],
                "digest": _values_digest(grid.values)}  # fmt: skip
    buffer = io.BytesIO()
    np.savez(buffer, metadata=np.array(json.dumps(metadata)), values=grid.values)
    try:
        atomic_write_bytes(path, buffer.getvalue())
    except FileFormatError:
        return False
    return True


def cached_grid(index: MeshIndex, signed: bool, spacing: object, band: object, what: str,
                where: Path | None, mesh_key: str) -> SDFGrid:  # fmt: skip
    """The mesh's grid from the cache ``where`` when written for ``mesh_key`` (the mesh index's
    key: file content and options) and these ``spacing``, ``band`` and sign, else built (and
    cached there when ``where`` is given and writable)."""
    step, width, origin, shape = _mesh_layout(index, signed, spacing, band, what)
    key = f"{mesh_key} sdf={SDF_VERSION} spacing={step!r} band={width!r} signed={bool(signed)}"
    if where is not None:
        values = read_cached_grid(where, key, origin, shape)
        if values is not None:
            return _grid(values, origin, step, width)
    grid = build_grid(index, signed, step, width, what)
    if where is not None:
        write_cached_grid(where, key, grid)
    return grid
