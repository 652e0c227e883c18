"""Obstacle scenes: spheres, capsules, axis-aligned boxes, triangle meshes and point clouds
(docs/conventions.md#scene-file).

Every obstacle is a frozen value object validated on construction (the one obstacle model:
the drawings in :mod:`contiplan.viz` use these classes too); a :class:`Scene` holds them
with the ``safe_distance`` the posture adjustment keeps. Lengths in mm. A scene also packs its
obstacles into flat arrays (:attr:`Scene.arrays`) for the compiled clearance kernels. They hold
arrays, so they compare by identity; compare ``Scene.to_dict()`` for equal contents.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from contiplan.errors import ContiplanWarning, SceneError
from contiplan.obstacles.bvh import (
    NODE_COUNT,
    NODE_FIRST,
    BVHArrays,
    MeshIndex,
    build_index,
    build_point_index,
    check_index,
    empty_arrays,
    kernel_arrays,
)
from contiplan.obstacles.sdf import SDFGrid
from contiplan.paths.path import MAX_COORDINATE_MM

# Row layout of the primitive table handed to the kernels (8 columns): kind, obstacle index,
# then 6 numbers of geometry.
KIND_SPHERE, KIND_CAPSULE, KIND_BOX = 0, 1, 2
PRIMITIVE_COLUMNS = 8
# Row layout of the mesh table: obstacle index, first triangle, end triangle, solid flag,
# the bounding box min (3) and max (3), root node of its tree, closed flag, radius (0 for a
# mesh, the balls' radius for a point cloud); then its sampled distance grid (from column
# MESH_SDF on, spacing 0 when it has none): offset of its nodes in the stacked values, shape (3),
# origin (3), spacing, band, error (contiplan.obstacles.sdf.sdf_distance_kernel).
MESH_SDF = 13
MESH_SDF_SPACING = MESH_SDF + 7
MESH_COLUMNS = 23


def check_point(value: object, what: str) -> np.ndarray:
    """Validate a point: three finite numbers; returns a read-only array (3,)."""
    try:
        point = np.array(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise SceneError(f"{what} must be three numbers [x, y, z], got {value!r}") from None
    if point.shape != (3,):
        raise SceneError(f"{what} must be three numbers [x, y, z], got {point.size}")
    if not np.all(np.isfinite(point)):
        raise SceneError(f"{what} must be finite (no NaN or inf), got {value!r}")
    if not np.all(np.abs(point) <= MAX_COORDINATE_MM):
        raise SceneError(f"{what} must be at most {MAX_COORDINATE_MM:g} mm in size")
    point.setflags(write=False)
    return point


def check_size(value: object, what: str) -> float:
    """Validate a radius or size: a finite number >= 0 (mm)."""
    if isinstance(value, bool):
        raise SceneError(f"{what} must be a number, got {value!r}")
    try:
        number = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise SceneError(f"{what} must be a number, got {value!r}") from None
    if not math.isfinite(number):
        raise SceneError(f"{what} must be finite (no NaN or inf), got {value!r}")
    if number < 0:
        raise SceneError(f"{what} must be non-negative, got {number:g} mm")
    if number > MAX_COORDINATE_MM:
        raise SceneError(f"{what} must be at most {MAX_COORDINATE_MM:g} mm, got {number:g}")
    return number


@dataclass(frozen=True, eq=False)
class Sphere:
    """A solid ball.

    Attributes:
        center: Centre (3,), mm.
        radius: Radius, mm (>= 0).
        name: Label used in messages.
    """

    center: np.ndarray
    radius: float
    name: str = "sphere"

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", check_point(self.center, f"{self.name}: center"))
        object.__setattr__(self, "radius", check_size(self.radius, f"{self.name}: radius"))

    def row(self) -> list[float]:
        """Geometry for the kernel table: centre and radius."""
        return [*self.center, self.radius, 0.0, 0.0]

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned bounding box ``(lower, upper)``, each (3,), mm."""
        return self.center - self.radius, self.center + self.radius


@dataclass(frozen=True, eq=False)
class Capsule:
    """The set of points within ``radius`` of the segment ``a``-``b``.

    Attributes:
        a: One end of the axis (3,), mm.
        b: The other end (3,), mm.
        radius: Radius, mm (>= 0).
        name: Label used in messages.
    """

    a: np.ndarray
    b: np.ndarray
    radius: float
    name: str = "capsule"

    def __post_init__(self) -> None:
        object.__setattr__(self, "a", check_point(self.a, f"{self.name}: a"))
        object.__setattr__(self, "b", check_point(self.b, f"{self.name}: b"))
        object.__setattr__(self, "radius", check_size(self.radius, f"{self.name}: radius"))

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned bounding box ``(lower, upper)``, each (3,), mm."""
        return np.minimum(self.a, self.b) - self.radius, np.maximum(self.a, self.b) + self.radius


@dataclass(frozen=True, eq=False)
class Box:
    """An axis-aligned solid box.

    Attributes:
        center: Centre (3,), mm.
        size: Edge lengths along x, y, z (3,), mm (each >= 0).
        name: Label used in messages.
    """

    center: np.ndarray
    size: np.ndarray
    name: str = "box"

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", check_point(self.center, f"{self.name}: center"))
        size = check_point(self.size, f"{self.name}: size")
        if np.any(size < 0):
            raise SceneError(f"{self.name}: size must be non-negative, got {size.tolist()} mm")
        object.__setattr__(self, "size", size)

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned bounding box ``(lower, upper)``, each (3,), mm."""
        return self.center - self.size / 2, self.center + self.size / 2


class MeshSource(NamedTuple):
    """Where a mesh was read from, so that a drawing can read it again.

    Attributes:
        file: The mesh file's absolute path.
        scale: Factor applied to the file's vertices first.
        translate: Offset (3,) added after scaling, mm.
        sha256: SHA-256 of the file's bytes (hex), to tell a changed file.
    """

    file: str
    scale: float
    translate: tuple[float, float, float]
    sha256: str


class CloudSource(NamedTuple):
    """Where a point cloud was read from, so that a drawing can read it again.

    Attributes:
        file: The point or occupancy file's absolute path.
        sha256: SHA-256 of the file's bytes (hex), to tell a changed file.
        table: The scene-file table it was read as: ``"points"`` or ``"voxels"``.
        options: What it was read with: ``scale`` and ``translate`` (points), or the
            ``spacing`` (3) and ``origin`` (3) used (voxels), mm.
    """

    file: str
    sha256: str
    table: str
    options: dict


@dataclass(frozen=True, eq=False)
class Mesh:
    """A triangle mesh: a solid when closed (watertight), else a thin shell.

    Its spatial index (:mod:`contiplan.obstacles.bvh`) is built on construction unless given.
    A mesh flagged ``solid`` that is not closed gets a :class:`ContiplanWarning`; its inside is
    then told by the generalised winding number, which visits every triangle.

    Attributes:
        triangles: Vertices of each triangle, shape (t, 3, 3), mm.
        solid: Whether points can be inside (closed mesh); clearance is then signed.
        name: Label used in messages (the file name when loaded).
        index: The spatial index; degenerate triangles are left out of it and counted.
        source: The file it was read from (set by
            :func:`contiplan.obstacles.loading.load_mesh`), else None.
        sdf: Its sampled distance grid (:mod:`contiplan.obstacles.sdf`): when given, the
            clearance kernels answer from it (conservatively) inside it, else from the tree.
    """

    triangles: np.ndarray
    solid: bool = True
    name: str = "mesh"
    index: MeshIndex | None = field(default=None, repr=False)
    source: MeshSource | None = None
    sdf: SDFGrid | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        try:
            triangles = np.array(self.triangles, dtype=float)
        except (TypeError, ValueError):
            raise SceneError(f"{self.name}: triangles must be numbers") from None
        if triangles.ndim != 3 or triangles.shape[1:] != (3, 3) or len(triangles) == 0:
            raise SceneError(
                f"{self.name}: triangles must have shape (t, 3, 3) with t >= 1, "
                f"got {triangles.shape}"
            )
        if not np.all(np.abs(triangles) <= MAX_COORDINATE_MM):  # NaN fails too
            raise SceneError(
                f"{self.name}: mesh vertices must be finite and at most "
                f"{MAX_COORDINATE_MM:g} mm in size"
            )
        triangles.setflags(write=False)
        index = self.index
        if index is not None and not check_index(index, triangles):
            raise SceneError(f"{self.name}: the given index does not fit the triangles")
        if index is None:
            index = build_index(triangles)
        if index.degenerate == len(triangles):
            raise SceneError(f"{self.name}: all {len(triangles)} triangles are degenerate")
        object.__setattr__(self, "triangles", triangles)
        object.__setattr__(self, "solid", bool(self.solid))
        object.__setattr__(self, "index", index)
        if self.sdf is not None:
            _check_grid(self.sdf, self.name, self.solid and not index.closed)
        if self.solid and not index.closed:
            warnings.warn(
                f"mesh {self.name} is flagged solid but not closed ({index.open_edges} edges "
                "not shared by exactly two triangles): its inside is told by the winding "
                "number, which visits every triangle a query",
                ContiplanWarning,
                stacklevel=2,
            )

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned bounding box ``(lower, upper)``, each (3,), mm."""
        flat = self.triangles.reshape(-1, 3)
        return flat.min(axis=0), flat.max(axis=0)


def _check_grid(grid: object, name: str, open_solid: bool) -> None:
    if not isinstance(grid, SDFGrid):
        raise SceneError(f"{name}: sdf must be an SDFGrid, got {type(grid).__name__}")
    values = grid.values
    shape_ok = isinstance(values, np.ndarray) and values.dtype == np.float32 and values.ndim == 3
    if not shape_ok or min(values.shape) < 2 or not np.all(np.isfinite(values)):
        raise SceneError(f"{name}: sdf values must be a finite float32 grid of >= 2 nodes an axis")
    if open_solid:
        raise SceneError(f"{name}: a sampled distance grid needs a closed solid or a thin shell")


@dataclass(frozen=True, eq=False)
class PointCloud:
    """The union of balls of one radius around scanned points (or occupied voxels' centres).

    Its signed distance is ``min |x - p_i| - radius``: exact outside the union; inside, the
    depth in the nearest ball (at most the depth in the union). Indexed like a mesh.

    Attributes:
        points: The points, shape (p, 3), mm.
        radius: Radius of every ball, mm (>= 0).
        name: Label used in messages (the file name when loaded).
        source: The file it was read from (set by the loaders), else None.
        index: The spatial index, built on construction.
    """

    points: np.ndarray
    radius: float
    name: str = "points"
    source: CloudSource | None = None
    index: MeshIndex = field(init=False, repr=False)

    def __post_init__(self) -> None:
        try:
            points = np.array(self.points, dtype=float)
        except (TypeError, ValueError):
            raise SceneError(f"{self.name}: points must be numbers") from None
        if points.ndim != 2 or points.shape[1] != 3 or len(points) == 0:
            raise SceneError(
                f"{self.name}: points must have shape (p, 3) with p >= 1, got {points.shape}"
            )
        if not np.all(np.abs(points) <= MAX_COORDINATE_MM):  # NaN fails too
            raise SceneError(
                f"{self.name}: points must be finite and at most {MAX_COORDINATE_MM:g} mm in size"
            )
        points.setflags(write=False)
        object.__setattr__(self, "points", points)
        object.__setattr__(self, "radius", check_size(self.radius, f"{self.name}: radius"))
        object.__setattr__(self, "index", build_point_index(points))

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned bounding box ``(lower, upper)`` of the balls, each (3,), mm."""
        return self.points.min(axis=0) - self.radius, self.points.max(axis=0) + self.radius


Primitive = Sphere | Capsule | Box
Obstacle = Sphere | Capsule | Box | Mesh | PointCloud


class SceneArrays(NamedTuple):
    """A scene packed for the compiled kernels.

    Attributes:
        primitives: One row per sphere, capsule or box, shape (k, 8), laid out as in
            :func:`pack_primitive`.
        capsule_radius: Radius of each primitive row, shape (k,), mm (0 for boxes).
        bvh: The meshes' and point clouds' indices stacked, as a plain tuple: the triangle
            records and tree nodes of :func:`contiplan.obstacles.bvh.kernel_arrays`, then the
            meshes' sampled distance grids' nodes, flat, float32 (empty when none has one).
        meshes: One row per mesh, shape (M, :data:`MESH_COLUMNS`): obstacle index, first and
            end triangle in ``bvh.triangles``, solid flag, bounding box min (3) and max (3),
            root node in the ``bvh`` node arrays, closed flag (1: signed by pseudo-normals),
            radius (point clouds), then the grid's columns (see :data:`MESH_SDF`).
    """

    primitives: np.ndarray
    capsule_radius: np.ndarray
    bvh: tuple[np.ndarray, ...]
    meshes: np.ndarray


def pack_primitive(obstacle: Primitive, index: int) -> tuple[list[float], float]:
    """Kernel row (8,) and radius of one primitive.

    Rows: sphere ``[0, index, c, 0, 0, 0]``; capsule ``[1, index, a, b]``; box
    ``[2, index, center, half_size]``. The radius (sphere, capsule) goes in a separate column
    array; a box has radius 0.
    """
    if isinstance(obstacle, Sphere):
        return [KIND_SPHERE, index, *obstacle.center, 0.0, 0.0, 0.0], obstacle.radius
    if isinstance(obstacle, Capsule):
        return [KIND_CAPSULE, index, *obstacle.a, *obstacle.b], obstacle.radius
    return [KIND_BOX, index, *obstacle.center, *(0.5 * obstacle.size)], 0.0


@dataclass(frozen=True, eq=False)
class Scene:
    """Obstacles and the clearance the posture adjustment keeps from them.

    Attributes:
        obstacles: The obstacles, in file order.
        safe_distance: Clearance (mm, >= 0) below which a control point is pushed away.
        name: A label for reports (the file stem when loaded).
        file: The scene file's absolute path when loaded from one, else None.
    """

    obstacles: tuple[Obstacle, ...] = ()
    safe_distance: float = 5.0
    name: str = "scene"
    file: str | None = None
    arrays: SceneArrays = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        obstacles = tuple(self.obstacles)
        for obstacle in obstacles:
            if not isinstance(obstacle, Sphere | Capsule | Box | Mesh | PointCloud):
                raise SceneError(
                    "an obstacle is a Sphere, Capsule, Box, Mesh or PointCloud, got "
                    f"{type(obstacle).__name__}"
                )
        object.__setattr__(self, "obstacles", obstacles)
        object.__setattr__(self, "safe_distance", check_size(self.safe_distance, "safe_distance"))
        object.__setattr__(self, "arrays", _pack(obstacles))

    def __len__(self) -> int:
        return len(self.obstacles)

    def describe(self, index: int) -> str:
        """Name of obstacle ``index`` for messages, e.g. ``"sphere 'post' (#2)"``."""
        obstacle = self.obstacles[index]
        kind = type(obstacle).__name__.lower()
        if obstacle.name in ("", kind):
            return f"{kind} #{index + 1}"
        return f"{kind} '{obstacle.name}' (#{index + 1})"

    def to_dict(self) -> dict:
        """JSON-ready scene as in docs/conventions.md#scene-file: ``safe_distance``, ``name``,
        ``file`` (when loaded from one) and ``sphere`` / ``capsule`` / ``box`` lists; meshes are
        listed by name, triangle count, solid flag, the number of degenerate triangles left out
        of the index, its sampled grid's ``sdf`` spacing, band and error bound (mm) when it has
        one and, when read from a file, its ``file``, ``scale``, ``translate`` and ``sha256``;
        point clouds (``pointcloud``) by point count and radius and, when read from a file,
        its ``file``, ``sha256``, ``table`` (points or voxels) and the options it was read with.
        """
        data: dict = {"name": self.name, "safe_distance": self.safe_distance}
        if self.file is not None:
            data["file"] = self.file
        for obstacle in self.obstacles:
            if isinstance(obstacle, Sphere):
                entry = {"center": obstacle.center.tolist(), "radius": obstacle.radius}
            elif isinstance(obstacle, Capsule):
                entry = {"a": obstacle.a.tolist(), "b": obstacle.b.tolist(),
                         "radius": obstacle.radius}  # fmt: skip
            elif isinstance(obstacle, Box):
                entry = {"center": obstacle.center.tolist(), "size": obstacle.size.tolist()}
            elif isinstance(obstacle, PointCloud):
                entry = {"points": len(obstacle.points), "radius": obstacle.radius}
                source = obstacle.source
                if source is not None:
                    entry |= {"file": source.file, "sha256": source.sha256,
                              "table": source.table, **source.options}  # fmt: skip
            else:
                entry = {"triangles": len(obstacle.triangles), "solid": obstacle.solid,
                         "degenerate": obstacle.index.degenerate}  # fmt: skip
                if obstacle.sdf is not None:
                    entry["sdf"] = {"spacing": obstacle.sdf.spacing, "band": obstacle.sdf.band,
                                    "error": obstacle.sdf.error}  # fmt: skip
                if obstacle.source is not None:
                    entry |= obstacle.source._asdict()
                    entry["translate"] = list(obstacle.source.translate)
            entry["name"] = obstacle.name
            data.setdefault(type(obstacle).__name__.lower(), []).append(entry)
        return data


def _pack(obstacles: tuple[Obstacle, ...]) -> SceneArrays:
    rows, radii, indices, mesh_rows, grids = [], [], [], [], []
    start = node = grid_offset = 0
    for index, obstacle in enumerate(obstacles):
        if isinstance(obstacle, Mesh | PointCloud):
            bvh = obstacle.index.arrays
            end = start + len(bvh.triangles)
            cloud = isinstance(obstacle, PointCloud)
            solid = 0.0 if cloud else float(obstacle.solid)
            radius = obstacle.radius if cloud else 0.0
            grid = None if cloud else obstacle.sdf
            sdf_columns = [0.0] * (MESH_COLUMNS - MESH_SDF)
            if grid is not None:
                sdf_columns = [grid_offset, *grid.values.shape, *grid.origin, grid.spacing,
                               grid.band, grid.error]  # fmt: skip
                grids.append(grid.values.reshape(-1))
                grid_offset += grid.values.size
            mesh_rows.append([index, start, end, solid, *bvh.nodes[0, :6], node,
                              float(obstacle.index.closed), radius, *sdf_columns])  # fmt: skip
            indices.append((bvh, start, node))
            start, node = end, node + len(bvh.nodes)
        else:
            row, radius = pack_primitive(obstacle, index)
            rows.append(row)
            radii.append(radius)
    primitives = np.array(rows, dtype=float).reshape(-1, PRIMITIVE_COLUMNS)
    meshes = np.array(mesh_rows, dtype=float).reshape(-1, MESH_COLUMNS)
    radii_array = np.array(radii, dtype=float)
    for array in (primitives, meshes, radii_array):
        array.setflags(write=False)
    values = grids[0] if len(grids) == 1 else np.concatenate([np.zeros(0, np.float32), *grids])
    bvh = (*kernel_arrays(_stack(indices)), values)
    return SceneArrays(primitives, radii_array, bvh, meshes)


def _stack(indices: list[tuple[BVHArrays, int, int]]) -> BVHArrays:
    """One tree array set for all meshes: child and leaf rows shifted by each mesh's offsets."""
    if not indices:
        return empty_arrays()
    if len(indices) == 1:
        return indices[0][0]  # no copy of a large mesh's index
    node_blocks = []
    for bvh, triangle_offset, node_offset in indices:
        nodes = bvh.nodes.copy()
        nodes[:, NODE_FIRST] += np.where(nodes[:, NODE_COUNT] > 0, triangle_offset, node_offset)
        node_blocks.append(nodes)
    fields = {
        name: np.concatenate([getattr(bvh, name) for bvh, _, _ in indices])
        for name in BVHArrays._fields
        if name != "nodes"
    }
    stacked = BVHArrays(**fields, nodes=np.concatenate(node_blocks))
    for array in stacked:
        array.setflags(write=False)
    return stacked
