"""Obstacles for the drawings, read from the ``scene`` entry of a result file.

The viewer and the figures draw a plain tuple of the obstacle layer's own primitives
(:class:`contiplan.obstacles.scene.Sphere`, ``Capsule``, ``Box``: one model, one set of
validators) and of :class:`MeshShape`; :func:`shapes_from_scene` builds it from the ``scene``
entry a result file may carry (docs/conventions.md#scene-file: ``[[sphere]]`` with ``center``,
``radius``; ``[[capsule]]`` with ``a``, ``b``, ``radius``; ``[[box]]`` with ``center``, ``size``;
``[[mesh]]`` with ``file``, ``scale``, ``translate``, ``sha256``; ``[[pointcloud]]`` with
``file``, ``sha256``, ``table`` and its options), so hooking up another source of obstacles
means producing that list. A mesh or point cloud is read again from its file, once its bytes'
SHA-256 is checked against the result's (before anything is parsed), and decimated for drawing
(no spatial index is built); one whose file is missing, changed (another SHA-256) or not named
(files written before the field existed) is left out with one notice on stderr, never failing
the drawing. Lengths in mm.
"""

from __future__ import annotations

import hashlib
import math
import os
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from contiplan.errors import ContiplanError, FileFormatError, SceneError
from contiplan.obstacles.scene import Box, Capsule, Primitive, Sphere
from contiplan.safe_io import read_input_bytes

# Triangles kept for drawing a mesh: the browser viewer draws up to BROWSER_TRIANGLES,
# matplotlib (which sorts and draws every polygon on the CPU) up to FIGURE_TRIANGLES.
BROWSER_TRIANGLES = 20_000
FIGURE_TRIANGLES = 5_000
# Points kept for drawing a point cloud (each drawn as an octahedron of 8 triangles).
BROWSER_POINTS = BROWSER_TRIANGLES // 8
FIGURE_POINTS = FIGURE_TRIANGLES // 8


@dataclass(frozen=True, eq=False)
class MeshShape:
    """A mesh obstacle as drawn: an indexed triangle mesh, decimated when it was large.

    Attributes:
        vertices: Vertex positions, shape (v, 3), mm.
        faces: Vertex indices of each triangle, shape (f, 3).
        name: Label.
        triangles: Triangle count of the mesh file (before decimation).
        lower: Lower corner (3,) of the full mesh's bounding box, mm.
        upper: Upper corner (3,) of the full mesh's bounding box, mm.
    """

    vertices: np.ndarray
    faces: np.ndarray
    name: str
    triangles: int
    lower: np.ndarray
    upper: np.ndarray
    _drawn: dict[int, tuple[np.ndarray, np.ndarray]] = field(
        default_factory=dict, init=False, repr=False
    )

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned bounding box ``(lower, upper)`` of the full mesh, each (3,), mm."""
        return self.lower, self.upper

    def drawn(self, max_triangles: int) -> tuple[np.ndarray, np.ndarray]:
        """``(vertices (v, 3) mm, faces (f, 3))`` with at most ``max_triangles`` triangles
        (:func:`decimate`), computed once per budget (an animation draws it every frame)."""
        if max_triangles not in self._drawn:
            vertices, faces, _ = decimate(self.vertices, self.faces, max_triangles)
            self._drawn[max_triangles] = vertices, faces.astype(np.int32)
        return self._drawn[max_triangles]


@dataclass(frozen=True, eq=False)
class PointsShape:
    """A point cloud (or occupied voxels) as drawn: its balls' centres and radius.

    Attributes:
        points: The centres, shape (p, 3), mm.
        radius: The balls' radius, mm.
        name: Label.
        lower: Lower corner (3,) of the balls' bounding box, mm.
        upper: Upper corner (3,) of the balls' bounding box, mm.
    """

    points: np.ndarray
    radius: float
    name: str
    lower: np.ndarray
    upper: np.ndarray
    _drawn: dict[int, np.ndarray] = field(default_factory=dict, init=False, repr=False)

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned bounding box ``(lower, upper)`` of the balls, each (3,), mm."""
        return self.lower, self.upper

    def drawn(self, max_points: int) -> np.ndarray:
        """At most ``max_points`` of the points (:func:`thin_points`), computed once per budget."""
        if max_points not in self._drawn:
            self._drawn[max_points] = thin_points(self.points, max_points)
        return self._drawn[max_points]


Shape = Sphere | Capsule | Box | MeshShape | PointsShape

_BUILDERS = {
    "sphere": lambda t: Sphere(t["center"], t["radius"], str(t.get("name", "sphere"))),
    "capsule": lambda t: Capsule(t["a"], t["b"], t["radius"], str(t.get("name", "capsule"))),
    "box": lambda t: Box(t["center"], t["size"], str(t.get("name", "box"))),
}
# Plural table names are accepted too, as a JSON writer may name its lists.
_ALIASES = {"sphere": "sphere", "spheres": "sphere", "capsule": "capsule", "capsules": "capsule"}
_ALIASES |= {"box": "box", "boxes": "box", "mesh": "mesh", "meshes": "mesh"}
_ALIASES |= {"pointcloud": "pointcloud", "pointclouds": "pointcloud"}


def thin_points(points: np.ndarray, max_points: int) -> np.ndarray:
    """At most ``max_points`` of ``points`` (p, 3): the first point in each cubic cell of the
    bounding box, ``n`` cells along its longest edge, ``n`` shrinking from
    ``ceil(max_points ** (1/2))`` (scans are surfaces) until the count fits."""
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    if len(points) <= max_points:
        return points
    lower = points.min(axis=0)
    extent = float((points.max(axis=0) - lower).max()) or 1.0
    cells = math.ceil(math.sqrt(max_points))
    while True:
        keys = np.minimum(np.floor((points - lower) / (extent / cells)), cells - 1)
        keys = keys.astype(np.int64)
        _, first = np.unique((keys[:, 0] * cells + keys[:, 1]) * cells + keys[:, 2],
                             return_index=True)  # fmt: skip
        if len(first) <= max_points or cells == 1:
            return points[np.sort(first)]
        cells = min(cells - 1, max(1, int(cells * math.sqrt(max_points / len(first)))))


def decimate(
    vertices: np.ndarray, faces: np.ndarray, max_triangles: int
) -> tuple[np.ndarray, np.ndarray, float]:
    """At most ``max_triangles`` triangles of a mesh, by vertex clustering.

    The bounding box is cut into cubic cells, ``n`` along its longest edge; the vertices in a
    cell merge into their mean, triangles whose corners fall in fewer than three cells vanish,
    and repeated triangles are dropped. ``n`` starts at ``ceil(sqrt(max_triangles))`` and
    shrinks (by the square root of the excess, a surface's triangle count growing as ``n**2``,
    and by at least one) until the count fits. Every kept vertex lies in a cell of the vertices
    it replaces, so the box shrinks by less than a cell on each side, unless a whole part
    smaller than a cell collapses.

    Args:
        vertices: Shape (v, 3), mm.
        faces: Shape (f, 3), vertex indices.
        max_triangles: Most triangles kept (>= 1).

    Returns:
        ``(vertices, faces, cell)``: the mesh unchanged with cell 0 when it has at most
        ``max_triangles`` triangles, else the clustered mesh (only referenced vertices) and
        the cell edge, mm.
    """
    vertices = np.asarray(vertices, dtype=float).reshape(-1, 3)
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    if len(faces) <= max_triangles:
        return vertices, faces, 0.0
    lower = vertices.min(axis=0)
    extent = float((vertices.max(axis=0) - lower).max()) or 1.0
    cells = math.ceil(math.sqrt(max_triangles))
    while True:
        cell = extent / cells
        keys = np.minimum(np.floor((vertices - lower) / cell), cells - 1).astype(np.int64)
        # one integer per cell: a 1-D unique is far faster than unique rows
        _, cluster = np.unique((keys[:, 0] * cells + keys[:, 1]) * cells + keys[:, 2],
                               return_inverse=True)  # fmt: skip
        cluster = cluster.reshape(-1)
        merged = cluster[faces]
        distinct = (
            (merged[:, 0] != merged[:, 1])
            & (merged[:, 1] != merged[:, 2])
            & (merged[:, 0] != merged[:, 2])
        )
        merged = merged[distinct]
        _, first = np.unique(np.sort(merged, axis=1), axis=0, return_index=True)
        merged = merged[np.sort(first)]
        if len(merged) <= max_triangles or cells == 1:
            break
        cells = min(cells - 1, max(1, int(cells * math.sqrt(max_triangles / len(merged)))))
    counts = np.bincount(cluster)
    means = np.stack(
        [np.bincount(cluster, vertices[:, axis]) / np.maximum(counts, 1) for axis in range(3)], -1
    )
    used, new_faces = np.unique(merged, return_inverse=True)
    return means[used], new_faces.reshape(-1, 3), cell


def mesh_shape(entry: Mapping[str, Any], base_dir: str | os.PathLike = ".") -> MeshShape | None:
    """The mesh a result file's ``[[mesh]]`` entry names, read and decimated for drawing.

    The entry's ``file`` (absolute, or relative to ``base_dir``) is read with
    :func:`contiplan.obstacles.loading.load_mesh` with its ``scale`` and ``translate``; it is
    drawn only when its SHA-256 equals the entry's ``sha256``. Otherwise (no ``file``, a file
    that is missing, unreadable or changed, trimesh missing) one notice goes to stderr.

    Returns:
        The mesh, decimated to :data:`BROWSER_TRIANGLES`, or None when it is left out.
    """
    from contiplan.obstacles.loading import check_transform, parse_mesh

    name = str(entry.get("name", "mesh"))
    content, path = _checked_bytes(entry, base_dir, "mesh", name)
    if content is None:
        return None
    try:
        scale, offset = check_transform(name, entry.get("scale", 1.0),
                                   entry.get("translate", (0.0, 0.0, 0.0)))  # fmt: skip
        triangles = parse_mesh(content, path, scale, offset)
    except ContiplanError as exc:
        return _left_out("mesh", name, str(exc))
    vertices = triangles.reshape(-1, 3)
    faces = np.arange(len(vertices)).reshape(-1, 3)
    if len(faces) <= BROWSER_TRIANGLES:  # shared corners once (decimating merges them anyway)
        vertices, faces = np.unique(vertices, axis=0, return_inverse=True)
    lower, upper = vertices.min(axis=0), vertices.max(axis=0)
    vertices, faces, _ = decimate(vertices, faces.reshape(-1, 3), BROWSER_TRIANGLES)
    return MeshShape(vertices, faces, name, len(triangles), lower, upper)


def points_shape(entry: Mapping[str, Any], base_dir: str | os.PathLike = ".") -> PointsShape | None:
    """The point cloud a result file's ``[[pointcloud]]`` entry names, read as its ``table``
    (``points`` or ``voxels``) with its options, thinned to :data:`BROWSER_POINTS`; left out
    with a notice as :func:`mesh_shape` says."""
    from contiplan.obstacles.loading import check_transform, parse_points, parse_voxels

    name = str(entry.get("name", "points"))
    content, path = _checked_bytes(entry, base_dir, "point cloud", name)
    if content is None:
        return None
    try:
        if entry.get("table") == "voxels":
            points, radius, _, _ = parse_voxels(content, path, entry.get("spacing"),
                                                entry.get("origin"), name)  # fmt: skip
        else:
            scale, offset = check_transform(name, entry.get("scale", 1.0),
                                       entry.get("translate", (0.0, 0.0, 0.0)))  # fmt: skip
            points = parse_points(content, path) * scale + offset
            radius = float(entry.get("radius", 0.0))
    except (ContiplanError, TypeError, ValueError) as exc:
        return _left_out("point cloud", name, str(exc))
    lower, upper = points.min(axis=0) - radius, points.max(axis=0) + radius
    return PointsShape(thin_points(points, BROWSER_POINTS), radius, name, lower, upper)


def _checked_bytes(
    entry: Mapping[str, Any], base_dir: str | os.PathLike, kind: str, name: str
) -> tuple[bytes | None, Path]:
    """The bytes of the entry's ``file`` when their SHA-256 is the entry's ``sha256`` (or it
    names none), else ``None`` after a notice."""
    file = entry.get("file")
    if not isinstance(file, str):
        _left_out(kind, name, "the result file does not name its file (written before "
                  "obstacle files were drawn)")  # fmt: skip
        return None, Path()
    path = Path(base_dir) / file  # an absolute file stays as it is
    try:
        content = read_input_bytes(path, "mesh file")
    except ContiplanError as exc:
        _left_out(kind, name, str(exc))
        return None, path
    digest, expected = hashlib.sha256(content).hexdigest(), entry.get("sha256")
    if expected is not None and digest != expected:
        _left_out(kind, name, f"{path} changed since the run (SHA-256 {digest[:12]}..., the result "
                  f"file names {str(expected)[:12]}...)")  # fmt: skip
        return None, path
    return content, path


def _left_out(kind: str, name: str, why: str) -> None:
    print(f"contiplan: {kind} {name!r} is not drawn: {why}", file=sys.stderr)
    return None


def _shape_from_table(kind: str, table: object, base_dir: str | os.PathLike) -> Shape | None:
    if not isinstance(table, Mapping):
        raise FileFormatError(f"scene {kind} entry must be a table, got {table!r}")
    if kind == "mesh":
        return mesh_shape(table, base_dir)
    if kind == "pointcloud":
        return points_shape(table, base_dir)
    try:
        return _BUILDERS[kind](table)
    except KeyError as exc:
        raise FileFormatError(f"scene {kind} entry is missing {exc.args[0]!r}") from None
    except SceneError as exc:  # in a result file, a bad obstacle is a malformed file
        raise FileFormatError(f"scene {kind} entry: {exc}") from None


def shapes_from_scene(scene: object, base_dir: str | os.PathLike = ".") -> tuple[Shape, ...]:
    """Obstacles to draw from a scene description.

    Accepted layouts: the scene file's tables, ``{"sphere": [...], "capsule": [...], "box": [...],
    "mesh": [...]}`` (plural names too), or a list of entries each with a ``"type"`` (or
    ``"kind"``) key. Unknown top-level keys (``safe_distance``, a name) are ignored. Meshes are
    read as :func:`mesh_shape` says (relative files against ``base_dir``); one that cannot be
    drawn is left out.

    Raises:
        FileFormatError: An entry is malformed.
    """
    if scene is None:
        return ()
    shapes: list[Shape | None] = []
    if isinstance(scene, Mapping):
        if "obstacles" in scene:
            return shapes_from_scene(scene["obstacles"], base_dir)
        for key, tables in scene.items():
            kind = _ALIASES.get(str(key))
            if kind is None:
                continue
            if isinstance(tables, Mapping):
                tables = [tables]
            if not isinstance(tables, Sequence):
                raise FileFormatError(f"scene {key!r} must be a list of tables")
            shapes.extend(_shape_from_table(kind, t, base_dir) for t in tables)
        return tuple(s for s in shapes if s is not None)
    if isinstance(scene, Sequence) and not isinstance(scene, str):
        for entry in scene:
            if not isinstance(entry, Mapping):
                raise FileFormatError(f"scene entry must be a table, got {entry!r}")
            kind = _ALIASES.get(str(entry.get("type", entry.get("kind", ""))).lower())
            if kind is None:
                raise FileFormatError(
                    f"scene entry of unknown type {entry.get('type', entry.get('kind'))!r}"
                    " (known: sphere, capsule, box, mesh, pointcloud)"
                )
            shapes.append(_shape_from_table(kind, entry, base_dir))
        return tuple(s for s in shapes if s is not None)
    raise FileFormatError(f"a scene must be a table or a list, got {type(scene).__name__}")


def safe_distance_from_scene(scene: object) -> float | None:
    """The scene's ``safe_distance`` (mm) when it gives one."""
    if isinstance(scene, Mapping) and isinstance(scene.get("safe_distance"), int | float):
        value = float(scene["safe_distance"])
        return value if math.isfinite(value) else None
    return None


def shapes_bounds(shapes: Sequence[Shape]) -> tuple[np.ndarray, np.ndarray] | None:
    """Bounding box ``(lower, upper)`` (each (3,), mm) of all shapes, or None when empty."""
    if not shapes:
        return None
    lowers, uppers = zip(*(s.bounds for s in shapes), strict=True)
    return np.min(lowers, axis=0), np.max(uppers, axis=0)


def shape_to_dict(shape: Primitive) -> dict[str, Any]:
    """JSON-ready entry of a primitive with a ``type`` key (the list layout of
    :func:`shapes_from_scene`)."""
    if isinstance(shape, Sphere):
        return {"type": "sphere", "center": shape.center.tolist(), "radius": shape.radius}
    if isinstance(shape, Capsule):
        return {
            "type": "capsule",
            "a": shape.a.tolist(),
            "b": shape.b.tolist(),
            "radius": shape.radius,
        }
    return {"type": "box", "center": shape.center.tolist(), "size": shape.size.tolist()}
