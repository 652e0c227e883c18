"""Obstacle scenes: spheres, capsules, axis-aligned boxes and triangle meshes (SPEC 6 and 8).

Every obstacle is a frozen value object validated on construction (the one obstacle model:
the drawings in :mod:`contiplan.viz` use these classes too); a :class:`Scene` holds them
with the ``safe_distance`` the posture adjustment keeps. Lengths in mm. A scene also packs its
obstacles into flat arrays (:attr:`Scene.arrays`) for the compiled clearance kernels. They hold
arrays, so they compare by identity; compare ``Scene.to_dict()`` for equal contents.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from contiplan.errors import SceneError

# Row layout of the primitive table handed to the kernels (8 columns): kind, obstacle index,
# then 6 numbers of geometry.
KIND_SPHERE, KIND_CAPSULE, KIND_BOX = 0, 1, 2
PRIMITIVE_COLUMNS = 8
# Row layout of the mesh table: obstacle index, first triangle, end triangle, solid flag,
# then the bounding box min (3) and max (3).
MESH_COLUMNS = 10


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


@dataclass(frozen=True, eq=False)
class Mesh:
    """A triangle mesh: a solid when closed (watertight), else a thin shell.

    Attributes:
        triangles: Vertices of each triangle, shape (t, 3, 3), mm.
        solid: Whether points can be inside (closed mesh); clearance is then signed.
        name: Label used in messages (the file name when loaded).
    """

    triangles: np.ndarray
    solid: bool = True
    name: str = "mesh"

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
        if not np.all(np.isfinite(triangles)):
            raise SceneError(f"{self.name}: mesh vertices must be finite (no NaN or inf)")
        triangles.setflags(write=False)
        object.__setattr__(self, "triangles", triangles)
        object.__setattr__(self, "solid", bool(self.solid))

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned bounding box ``(lower, upper)``, each (3,), mm."""
        flat = self.triangles.reshape(-1, 3)
        return flat.min(axis=0), flat.max(axis=0)


Primitive = Sphere | Capsule | Box
Obstacle = Sphere | Capsule | Box | Mesh


class SceneArrays(NamedTuple):
    """A scene packed for the compiled kernels.

    Attributes:
        primitives: One row per sphere, capsule or box, shape (k, 8), laid out as in
            :func:`pack_primitive`.
        capsule_radius: Radius of each primitive row, shape (k,), mm (0 for boxes).
        triangles: All mesh triangles stacked, shape (T, 3, 3), mm.
        meshes: One row per mesh, shape (M, 10): obstacle index, first and end triangle,
            solid flag, bounding box min (3) and max (3).
    """

    primitives: np.ndarray
    capsule_radius: np.ndarray
    triangles: np.ndarray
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
    """

    obstacles: tuple[Obstacle, ...] = ()
    safe_distance: float = 5.0
    name: str = "scene"
    arrays: SceneArrays = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        obstacles = tuple(self.obstacles)
        for obstacle in obstacles:
            if not isinstance(obstacle, Sphere | Capsule | Box | Mesh):
                raise SceneError(
                    f"an obstacle is a Sphere, Capsule, Box or Mesh, got {type(obstacle).__name__}"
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
        """JSON-ready scene in the TOML file's layout (SPEC 8): ``safe_distance``, ``name`` and
        ``sphere`` / ``capsule`` / ``box`` lists; meshes are listed by name and triangle count.
        """
        data: dict = {"name": self.name, "safe_distance": self.safe_distance}
        for obstacle in self.obstacles:
            if isinstance(obstacle, Sphere):
                entry = {"center": obstacle.center.tolist(), "radius": obstacle.radius}
            elif isinstance(obstacle, Capsule):
                entry = {"a": obstacle.a.tolist(), "b": obstacle.b.tolist(),
                         "radius": obstacle.radius}  # fmt: skip
            elif isinstance(obstacle, Box):
                entry = {"center": obstacle.center.tolist(), "size": obstacle.size.tolist()}
            else:
                entry = {"triangles": len(obstacle.triangles), "solid": obstacle.solid}
            entry["name"] = obstacle.name
            data.setdefault(type(obstacle).__name__.lower(), []).append(entry)
        return data


def _pack(obstacles: tuple[Obstacle, ...]) -> SceneArrays:
    rows, radii, triangle_blocks, mesh_rows = [], [], [], []
    start = 0
    for index, obstacle in enumerate(obstacles):
        if isinstance(obstacle, Mesh):
            tris = obstacle.triangles
            flat = tris.reshape(-1, 3)
            end = start + len(tris)
            mesh_rows.append([index, start, end, float(obstacle.solid),
                              *flat.min(axis=0), *flat.max(axis=0)])  # fmt: skip
            triangle_blocks.append(tris)
            start = end
        else:
            row, radius = pack_primitive(obstacle, index)
            rows.append(row)
            radii.append(radius)
    primitives = np.array(rows, dtype=float).reshape(-1, PRIMITIVE_COLUMNS)
    triangles = (
        np.ascontiguousarray(np.concatenate(triangle_blocks)) if triangle_blocks
        else np.zeros((0, 3, 3))
    )  # fmt: skip
    meshes = np.array(mesh_rows, dtype=float).reshape(-1, MESH_COLUMNS)
    packed = SceneArrays(primitives, np.array(radii, dtype=float), triangles, meshes)
    for array in packed:
        array.setflags(write=False)
    return packed
