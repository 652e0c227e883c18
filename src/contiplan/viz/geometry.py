"""Drawing geometry: the deviation ribbon, tube and obstacle meshes.

Lengths in mm; nearest track points come from :mod:`contiplan.paths.polyline`. Meshes are
``(vertices (v, 3), faces (f, 3) int)`` triangle lists with outward-facing counter-clockwise
faces, shared by the figures and the 3D viewer.
"""

from __future__ import annotations

import numpy as np

from contiplan.paths.polyline import nearest_points
from contiplan.viz.shapes import (
    BROWSER_TRIANGLES,
    Box,
    Capsule,
    MeshShape,
    PointsShape,
    Shape,
    Sphere,
)

Mesh = tuple[np.ndarray, np.ndarray]


def deviation_ribbon(body: np.ndarray, track: np.ndarray) -> np.ndarray:
    """Quadrilaterals filling the gap between the body and the track it should lie on.

    Each backbone sample is joined to its nearest point of the track; consecutive pairs make a
    quad, so the ribbon's width at a sample is that sample's distance to the track (the largest
    width is the step's deviation ``d_k``).

    Args:
        body: Backbone samples, shape (s, 3) or (n, m, 3), mm, in order from base to tip.
        track: ``Gamma_k`` vertices, shape (v, 3), mm.

    Returns:
        Quads, shape (s-1, 4, 3): ``[b_j, b_{j+1}, c_{j+1}, c_j]``.
    """
    samples = np.asarray(body, dtype=float).reshape(-1, 3)
    nearest, _ = nearest_points(samples, track)
    return np.stack([samples[:-1], samples[1:], nearest[1:], nearest[:-1]], axis=1)


def _perpendicular(direction: np.ndarray) -> np.ndarray:
    """A unit vector perpendicular to the unit vector ``direction`` (3,)."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(direction[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    normal = np.cross(direction, helper)
    return normal / np.linalg.norm(normal)


def tube_mesh(centerline: np.ndarray, radius: float, sides: int = 16, caps: bool = True) -> Mesh:
    """A tube of ``radius`` mm around a centreline (m, 3), m >= 2, with rotation-minimising rings.

    Consecutive repeated points are dropped. Returns ``(vertices, faces)``; with ``caps`` the
    two ends are closed by fans around their centre points.
    """
    line = np.asarray(centerline, dtype=float).reshape(-1, 3)
    keep = np.concatenate([[True], np.linalg.norm(np.diff(line, axis=0), axis=1) > 1e-9])
    line = line[keep]
    if len(line) < 2:
        raise ValueError("a tube needs a centreline with at least two distinct points")
    tangents = np.gradient(line, axis=0)
    tangents /= np.linalg.norm(tangents, axis=1, keepdims=True)
    normal = _perpendicular(tangents[0])
    angles = np.linspace(0.0, 2 * np.pi, sides, endpoint=False)
    rings = []
    for j, tangent in enumerate(tangents):
        if j:
            # Double reflection (Wang et al. 2008) carries the normal along without twist.
            v1 = line[j] - line[j - 1]
            c1 = v1 @ v1
            r_l = normal - (2 / c1) * (v1 @ normal) * v1
            t_l = tangents[j - 1] - (2 / c1) * (v1 @ tangents[j - 1]) * v1
            v2 = tangent - t_l
            c2 = v2 @ v2
            normal = r_l - (2 / c2) * (v2 @ r_l) * v2 if c2 > 1e-18 else r_l
            normal -= (normal @ tangent) * tangent
            normal /= np.linalg.norm(normal)
        binormal = np.cross(tangent, normal)
        ring = line[j] + radius * (
            np.cos(angles)[:, None] * normal + np.sin(angles)[:, None] * binormal
        )
        rings.append(ring)
    vertices = np.concatenate(rings)
    m = len(line)
    j, s = np.meshgrid(np.arange(m - 1), np.arange(sides), indexing="ij")
    a = j * sides + s
    b = j * sides + (s + 1) % sides
    c = a + sides
    d = b + sides
    faces = np.concatenate([np.stack([a, b, d], -1), np.stack([a, d, c], -1)]).reshape(-1, 3)
    if caps:
        first, last = len(vertices), len(vertices) + 1
        vertices = np.vstack([vertices, line[0], line[-1]])
        ring = np.arange(sides)
        start_fan = np.stack([np.full(sides, first), (ring + 1) % sides, ring], -1)
        end = (m - 1) * sides
        end_fan = np.stack([np.full(sides, last), end + ring, end + (ring + 1) % sides], -1)
        faces = np.vstack([faces, start_fan, end_fan])
    return vertices, faces.astype(np.int32)


def sphere_mesh(center: np.ndarray, radius: float, rings: int = 12, sectors: int = 24) -> Mesh:
    """A UV sphere around ``center`` (3,) mm; returns ``(vertices, faces)``."""
    polar = np.linspace(0.0, np.pi, rings + 1)[1:-1]
    azimuth = np.linspace(0.0, 2 * np.pi, sectors, endpoint=False)
    p, a = np.meshgrid(polar, azimuth, indexing="ij")
    body = np.stack([np.sin(p) * np.cos(a), np.sin(p) * np.sin(a), np.cos(p)], -1).reshape(-1, 3)
    unit = np.vstack([body, [0.0, 0.0, 1.0], [0.0, 0.0, -1.0]])
    top, bottom = len(body), len(body) + 1
    faces = []
    s = np.arange(sectors)
    for r in range(rings - 2):
        a0, a1 = r * sectors + s, r * sectors + (s + 1) % sectors
        b0, b1 = a0 + sectors, a1 + sectors
        faces += [np.stack([a0, b0, b1], -1), np.stack([a0, b1, a1], -1)]
    faces.append(np.stack([np.full(sectors, top), s, (s + 1) % sectors], -1))
    last = (rings - 2) * sectors
    faces.append(np.stack([np.full(sectors, bottom), last + (s + 1) % sectors, last + s], -1))
    return np.asarray(center, dtype=float) + radius * unit, np.vstack(faces).astype(np.int32)


def box_mesh(center: np.ndarray, size: np.ndarray) -> Mesh:
    """An axis-aligned box: ``center`` (3,) and edge lengths ``size`` (3,) mm."""
    corners = np.array([[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)])
    vertices = np.asarray(center, dtype=float) + corners * np.asarray(size, dtype=float)
    faces = np.array(
        [
            [0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5],  # x = -/+
            [0, 4, 5], [0, 5, 1], [2, 3, 7], [2, 7, 6],  # y = -/+
            [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3],  # z = -/+
        ],
        dtype=np.int32,
    )  # fmt: skip
    return vertices, faces


def merge_meshes(meshes: list[Mesh]) -> Mesh:
    """One mesh from several (faces re-indexed)."""
    vertices, faces, offset = [], [], 0
    for v, f in meshes:
        vertices.append(v)
        faces.append(f + offset)
        offset += len(v)
    return np.vstack(vertices), np.vstack(faces).astype(np.int32)


def shape_mesh(shape: Shape, max_triangles: int = BROWSER_TRIANGLES) -> Mesh:
    """Triangle mesh of an obstacle (a capsule as a tube with two spheres; a mesh decimated to
    at most ``max_triangles``, see :func:`contiplan.viz.shapes.decimate`; a point cloud as
    octahedra, see :func:`points_mesh`)."""
    if isinstance(shape, MeshShape):
        return shape.drawn(max_triangles)
    if isinstance(shape, PointsShape):
        return points_mesh(shape, max_triangles)
    if isinstance(shape, Sphere):
        return sphere_mesh(shape.center, shape.radius)
    if isinstance(shape, Capsule):
        ends = [sphere_mesh(shape.a, shape.radius), sphere_mesh(shape.b, shape.radius)]
        if np.linalg.norm(shape.b - shape.a) < 1e-9:
            return ends[0]
        line = np.linspace(shape.a, shape.b, 2)
        return merge_meshes([tube_mesh(line, shape.radius, sides=24, caps=False), *ends])
    if isinstance(shape, Box):
        return box_mesh(shape.center, shape.size)
    raise TypeError(f"not an obstacle primitive: {shape!r}")


_OCTAHEDRON = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float)
_OCTAHEDRON_FACES = np.array([[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4],
                              [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]])  # fmt: skip


def points_mesh(shape: PointsShape, max_triangles: int = BROWSER_TRIANGLES) -> Mesh:
    """A point cloud as octahedra of its balls' radius (of 1/200 of its box when the radius is
    0) at most ``max_triangles // 8`` of its points
    (:func:`contiplan.viz.shapes.thin_points`)."""
    points = shape.drawn(max(1, max_triangles // len(_OCTAHEDRON_FACES)))
    lower, upper = shape.bounds
    size = shape.radius or float(np.max(upper - lower)) / 200.0 or 1.0
    vertices = (points[:, None, :] + size * _OCTAHEDRON).reshape(-1, 3)
    offsets = np.arange(len(points))[:, None, None] * len(_OCTAHEDRON)
    return vertices, (_OCTAHEDRON_FACES + offsets).reshape(-1, 3)


def shape_outline_xy(shape: Shape) -> np.ndarray:
    """The top-view outline (convex hull of the projection on the xy plane), shape (h, 2), mm."""
    if isinstance(shape, Sphere):
        angle = np.linspace(0.0, 2 * np.pi, 64, endpoint=False)
        return shape.center[:2] + shape.radius * np.stack([np.cos(angle), np.sin(angle)], -1)
    vertices, _ = shape_mesh(shape)
    xy = vertices[:, :2]
    from scipy.spatial import ConvexHull, QhullError

    try:
        return xy[ConvexHull(xy).vertices]
    except QhullError:  # a degenerate projection (a vertical capsule of radius 0, a flat box)
        return xy[[np.argmin(xy[:, 0]), np.argmax(xy[:, 0])]]
