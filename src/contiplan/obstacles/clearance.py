"""Clearance between the robot body and a scene (docs/conventions.md#scene-file), in numba.

The signed distance of a point to an obstacle is the distance to its surface, negative inside.
The clearance of a body point is that distance minus the radius of the segment it belongs to:
negative means contact. The body is the backbone sampled uniformly in arc length
(:data:`CLEARANCE_SAMPLES` points a segment, both ends included).

Meshes: the distance is exact, the closest point on the nearest triangle, found through the
mesh's bounding-volume hierarchy (:mod:`contiplan.obstacles.bvh`) in time that grows with
log(triangles); the whole mesh is skipped when its bounding box is already farther than the
best obstacle so far. A closed mesh is a solid whose inside is told by the angle-weighted
pseudo-normal of the closest feature; a mesh flagged solid that is not closed falls back to the
generalised winding number (O(triangles) a query); an open one is a thin shell. A mesh with a
sampled distance grid (:mod:`contiplan.obstacles.sdf`) is answered by the grid wherever it can,
conservatively (its distance minus the grid's error bound, its normal the interpolant's
gradient), and by the tree elsewhere.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from contiplan.kinematics.pcc import backbone_kernel
from contiplan.kinematics.robot import Robot
from contiplan.obstacles.bvh import (
    BVH_TRIANGLES,
    closest_feature_kernel,
    closest_triangle_kernel,
    pseudo_normal_kernel,
)
from contiplan.obstacles.scene import MESH_SDF, MESH_SDF_SPACING, Scene
from contiplan.obstacles.sdf import sdf_distance_kernel

# Backbone samples a segment for reported clearances (finer than the tracking metric's 20,
# because a clearance between samples can only be smaller).
CLEARANCE_SAMPLES = 50

_TINY = 1e-12
# far above the rounding of distances (~1e-13 mm), far below any clearance that matters
_CAP_MARGIN_MM = 1e-6


@njit(cache=True)
def closest_on_triangle_kernel(px, py, pz, tri):
    """Closest point (x, y, z) to ``p`` on the triangle ``tri`` (3, 3) (Ericson, 5.1.5)."""
    x, y, z, _ = closest_feature_kernel(px, py, pz, tri)
    return x, y, z


@njit(cache=True)
def winding_number_kernel(px, py, pz, triangles, start, end):
    """Generalised winding number of ``p`` w.r.t. triangles ``start:end`` (about 1 inside)."""
    total = 0.0
    for t in range(start, end):
        ax, ay, az = triangles[t, 0, 0] - px, triangles[t, 0, 1] - py, triangles[t, 0, 2] - pz
        bx, by, bz = triangles[t, 1, 0] - px, triangles[t, 1, 1] - py, triangles[t, 1, 2] - pz
        cx, cy, cz = triangles[t, 2, 0] - px, triangles[t, 2, 1] - py, triangles[t, 2, 2] - pz
        la = np.sqrt(ax * ax + ay * ay + az * az)
        lb = np.sqrt(bx * bx + by * by + bz * bz)
        lc = np.sqrt(cx * cx + cy * cy + cz * cz)
        det = ax * (by * cz - bz * cy) - ay * (bx * cz - bz * cx) + az * (bx * cy - by * cx)
        dab = ax * bx + ay * by + az * bz
        dac = ax * cx + ay * cy + az * cz
        dbc = bx * cx + by * cy + bz * cz
        total += 2.0 * np.arctan2(det, la * lb * lc + dab * lc + dac * lb + dbc * la)
    return total / (4.0 * np.pi)


@njit(cache=True)
def _set(normal, x, y, z):
    normal[0], normal[1], normal[2] = _unit(x, y, z)


@njit(cache=True)
def _unit(x, y, z):
    """``(x, y, z)`` normalised; +z for a zero vector."""
    norm = np.sqrt(x * x + y * y + z * z)
    if norm < _TINY:
        return 0.0, 0.0, 1.0
    return x / norm, y / norm, z / norm


@njit(cache=True)
def primitive_distance_kernel(px, py, pz, row, radius):
    """Signed distance (mm) of ``p`` to one packed primitive and the outward unit normal:
    ``(distance, nx, ny, nz)`` (scalars, so that the per-sample search allocates nothing)."""
    kind = int(row[0])
    if kind == 0:  # sphere
        dx, dy, dz = px - row[2], py - row[3], pz - row[4]
        nx, ny, nz = _unit(dx, dy, dz)
        return np.sqrt(dx * dx + dy * dy + dz * dz) - radius, nx, ny, nz
    if kind == 1:  # capsule
        ax, ay, az = row[2], row[3], row[4]
        ux, uy, uz = row[5] - ax, row[6] - ay, row[7] - az
        uu = ux * ux + uy * uy + uz * uz
        t = 0.0
        if uu > 0.0:
            t = ((px - ax) * ux + (py - ay) * uy + (pz - az) * uz) / uu
            t = min(1.0, max(0.0, t))
        dx, dy, dz = px - ax - t * ux, py - ay - t * uy, pz - az - t * uz
        nx, ny, nz = _unit(dx, dy, dz)
        return np.sqrt(dx * dx + dy * dy + dz * dz) - radius, nx, ny, nz
    # box: row = [2, index, center (3), half size (3)]
    qx, qy, qz = px - row[2], py - row[3], pz - row[4]
    ex, ey, ez = abs(qx) - row[5], abs(qy) - row[6], abs(qz) - row[7]
    if ex > 0.0 or ey > 0.0 or ez > 0.0:
        ox, oy, oz = max(ex, 0.0), max(ey, 0.0), max(ez, 0.0)
        nx, ny, nz = _unit(np.copysign(ox, qx), np.copysign(oy, qy), np.copysign(oz, qz))
        return np.sqrt(ox * ox + oy * oy + oz * oz), nx, ny, nz
    # inside: the nearest face is the one with the largest (least negative) excess
    if ex >= ey and ex >= ez:
        return ex, np.copysign(1.0, qx), 0.0, 0.0
    if ey >= ez:
        return ey, 0.0, np.copysign(1.0, qy), 0.0
    return ez, 0.0, 0.0, np.copysign(1.0, qz)


@njit(cache=True)
def mesh_distance_kernel(px, py, pz, bvh, mesh, bound, normal):
    """Signed distance of ``p`` to one packed mesh, or ``bound`` if it cannot be smaller.

    ``bvh`` holds the scene's mesh index (:func:`contiplan.obstacles.bvh.kernel_arrays`),
    ``mesh`` is a mesh row (:data:`~contiplan.obstacles.scene.MESH_COLUMNS`,) (a point cloud's
    radius, subtracted from the distance to the nearest point, in column 12; the sampled grid
    from column ``MESH_SDF`` on); ``normal`` gets the outward unit normal when the distance is
    below ``bound``.
    """
    if mesh[MESH_SDF_SPACING] > 0.0:
        d, status = sdf_distance_kernel(px, py, pz, bvh[2], mesh, MESH_SDF, bound, normal)
        if status == 0:
            return d
    ox = max(mesh[4] - px, 0.0, px - mesh[7])
    oy = max(mesh[5] - py, 0.0, py - mesh[8])
    oz = max(mesh[6] - pz, 0.0, pz - mesh[9])
    box_distance = np.sqrt(ox * ox + oy * oy + oz * oz)
    solid = mesh[3] > 0.5
    inside_box = box_distance == 0.0
    # Outside the box the distance is at least the box distance; inside a solid it may be
    # negative, so a solid mesh is searched without a bound when the point is inside its box.
    radius = mesh[12]
    if box_distance - radius >= bound and not (solid and inside_box):
        return bound
    limit = np.inf if (solid and inside_box) else (bound + radius) ** 2
    d2, t, feature, bx, by, bz = closest_triangle_kernel(px, py, pz, bvh, int(mesh[10]), limit)
    if t < 0:
        return bound
    distance = np.sqrt(d2)
    if solid and inside_box:
        if mesh[11] > 0.5:  # closed: the pseudo-normal of the closest feature tells the side
            nx, ny, nz = pseudo_normal_kernel(bvh, t, feature)
            inside = (px - bx) * nx + (py - by) * ny + (pz - bz) * nz < 0.0
        else:  # flagged solid but open: the winding number, O(triangles)
            start, end = int(mesh[1]), int(mesh[2])
            triangles = bvh[BVH_TRIANGLES]
            inside = abs(winding_number_kernel(px, py, pz, triangles, start, end)) > 0.5
        if inside:
            if -distance < bound:
                _set(normal, bx - px, by - py, bz - pz)
            return -distance
    if distance - radius >= bound:
        return bound
    _set(normal, px - bx, py - by, pz - bz)
    return distance - radius


@njit(cache=True)
def point_distance_kernel(px, py, pz, primitives, radii, bvh, meshes, bound, normal):
    """Signed distance of ``p`` to the nearest obstacle and that obstacle's index.

    Returns ``(distance, index)``; ``(bound, -1)`` when no obstacle is nearer than ``bound``.
    ``normal`` (3,) gets the outward unit normal of the nearest obstacle at its closest point.
    """
    best = bound
    best_index = -1
    for k in range(primitives.shape[0]):
        d, nx, ny, nz = primitive_distance_kernel(px, py, pz, primitives[k], radii[k])
        if d < best:
            best = d
            best_index = int(primitives[k, 1])
            normal[0], normal[1], normal[2] = nx, ny, nz
    for k in range(meshes.shape[0]):
        # writes ``normal`` only when it returns a distance below ``best``
        d = mesh_distance_kernel(px, py, pz, bvh, meshes[k], best, normal)
        if d < best:
            best = d
            best_index = int(meshes[k, 0])
    return best, best_index


@njit(cache=True)
def points_distance_kernel(points, primitives, radii, bvh, meshes, out, normals, index):
    """Signed distances (p,), outward normals (p, 3) and obstacle indices (p,) of ``points``."""
    for s in range(points.shape[0]):
        d, k = point_distance_kernel(points[s, 0], points[s, 1], points[s, 2], primitives,
                                     radii, bvh, meshes, np.inf, normals[s])  # fmt: skip
        out[s] = d
        index[s] = k


@njit(cache=True)
def body_clearance_kernel(config, segment_radii, samples_per_segment, primitives, radii,
                          bvh, meshes, samples, out):  # fmt: skip
    """Clearance (mm) of every backbone sample of ``config``; returns the smallest.

    ``samples`` (n*m, 3) is scratch space for the backbone, ``out`` (n*m,) gets the clearances.
    """
    n = config.shape[0] // 3
    m = samples_per_segment
    backbone_kernel(config, m, samples)
    normal = np.empty(3)
    smallest = np.inf
    for s in range(n * m):
        d, _ = point_distance_kernel(samples[s, 0], samples[s, 1], samples[s, 2], primitives,
                                     radii, bvh, meshes, np.inf, normal)  # fmt: skip
        out[s] = d - segment_radii[s // m]
        if out[s] < smallest:
            smallest = out[s]
    return smallest


@njit(cache=True)
def min_clearance_kernel(config, segment_radii, samples_per_segment, primitives, radii, bvh,
                         meshes, cap, samples):  # fmt: skip
    """``min(cap, smallest clearance)`` (mm) of the backbone samples of ``config``, exactly; each
    sample is searched only for obstacles nearer than that minimum so far (a bounded query,
    much cheaper on large meshes than :func:`body_clearance_kernel`'s full ones).

    ``samples`` (n*m, 3) is scratch space for the backbone.
    """
    n = config.shape[0] // 3
    m = samples_per_segment
    backbone_kernel(config, m, samples)
    normal = np.empty(3)
    smallest = cap
    for s in range(n * m):
        r = segment_radii[s // m]
        d, k = point_distance_kernel(samples[s, 0], samples[s, 1], samples[s, 2], primitives,
                                     radii, bvh, meshes, smallest + r, normal)  # fmt: skip
        if k >= 0:  # else d is the bound, and (smallest + r) - r may round below smallest
            smallest = min(smallest, d - r)
    return smallest


@njit(cache=True)
def keeps_clearance_kernel(config, reference, segment_radii, samples_per_segment, primitives,
                           radii, bvh, meshes, safe, samples):  # fmt: skip
    """Whether the body at ``config`` (3n,) has a clearance of at least the smaller of ``safe``
    (mm) and the body's clearance at ``reference`` (3n,), as the full per-sample clearances
    (:func:`body_clearance_kernel`) of both would tell, with bounded queries only:
    ``config``'s capped at ``safe`` first (most often enough), then, only when it is below,
    ``reference``'s capped at it.

    ``samples`` (n*m, 3) is scratch space for the backbone.
    """
    # The caps are raised by _CAP_MARGIN_MM so that a sample exactly at the cap is still found
    # through the rounding of ``cap + radius``; the minimum found is exact either way.
    clearance = min_clearance_kernel(config, segment_radii, samples_per_segment, primitives,
                                     radii, bvh, meshes, safe + _CAP_MARGIN_MM,
                                     samples)  # fmt: skip
    if clearance >= safe:
        return True
    # below safe: kept iff the reference is no clearer
    return min_clearance_kernel(reference, segment_radii, samples_per_segment, primitives,
                                radii, bvh, meshes, clearance + _CAP_MARGIN_MM,
                                samples) <= clearance  # fmt: skip


def point_distances(scene: Scene, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Signed distances of points to the nearest obstacle surface.

    Args:
        scene: The obstacles.
        points: Query points, shape (p, 3), mm.

    Returns:
        ``(distance, normal, index)``: signed distance (p,) in mm (negative inside, ``inf``
        in an empty scene), outward unit normal of the nearest obstacle at its closest point
        (p, 3), and that obstacle's index in ``scene.obstacles`` (p,), -1 when none.
    """
    points = np.ascontiguousarray(points, dtype=float).reshape(-1, 3)
    out = np.empty(len(points))
    normals = np.zeros((len(points), 3))
    index = np.empty(len(points), dtype=np.int64)
    points_distance_kernel(points, *scene.arrays, out, normals, index)
    return out, normals, index


def body_clearances(
    robot: Robot, config: np.ndarray, scene: Scene, samples_per_segment: int = CLEARANCE_SAMPLES
) -> np.ndarray:
    """Clearance of every backbone sample, shape (n*m,), mm (negative: contact).

    Args:
        robot: The robot (segment radii).
        config: Configuration ``[L.., phi.., theta..]`` (3n,).
        scene: The obstacles.
        samples_per_segment: Backbone samples m per segment (>= 2, both ends included).
    """
    if samples_per_segment < 2:
        raise ValueError("samples_per_segment must be at least 2")
    config = np.ascontiguousarray(config, dtype=float)
    samples = np.empty((robot.n * samples_per_segment, 3))
    out = np.empty(robot.n * samples_per_segment)
    body_clearance_kernel(config, robot.radius, samples_per_segment, *scene.arrays, samples, out)
    return out


def body_clearance(
    robot: Robot,
    config: np.ndarray,
    scene: Scene,
    samples_per_segment: int = CLEARANCE_SAMPLES,
    cap: float = np.inf,
) -> float:
    """Smallest clearance (mm) of the robot body at ``config`` (3n,) to ``scene``, or ``cap``
    (mm) if that is smaller: a finite cap spares the search of obstacles farther than it."""
    if samples_per_segment < 2:
        raise ValueError("samples_per_segment must be at least 2")
    config = np.ascontiguousarray(config, dtype=float)
    samples = np.empty((robot.n * samples_per_segment, 3))
    arrays = scene.arrays
    smallest = min_clearance_kernel(config, robot.radius, samples_per_segment, *arrays, float(cap),
                                    samples)  # fmt: skip
    return float(smallest)


def clearance_profile(
    robot: Robot, configs: np.ndarray, scene: Scene, samples_per_segment: int = CLEARANCE_SAMPLES
) -> np.ndarray:
    """Smallest body clearance of each configuration row of ``configs`` (k, 3n); shape (k,)."""
    configs = np.ascontiguousarray(configs, dtype=float).reshape(-1, 3 * robot.n)
    samples = np.empty((robot.n * samples_per_segment, 3))
    radii = robot.radius
    arrays = scene.arrays
    return np.array(
        [
            min_clearance_kernel(c, radii, samples_per_segment, *arrays, np.inf, samples)
            for c in configs
        ]
    )
