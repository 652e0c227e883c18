"""Distances from points to a polyline: the one kernel family every part of contiplan uses.

The tracking metric (:mod:`contiplan.metrics`), the search-based planners' objective
(:mod:`contiplan.planners.objective`), the dataset's runs (:mod:`contiplan.learning.tracking`),
the random-scene generator and the drawings all ask the same question: how far is a point from
the polyline ``vertices[:count]`` (mm), and where is its nearest point. All answers are exact
and come from one edge test, :func:`segment_residual_kernel`; the faster searches only skip edges
that provably cannot be nearer, so they return the same squared distances to the last bit (the
minimum of a set does not depend on the order it is taken in; a tie between two edges at exactly
the same distance may report either edge's residual). The kernels on an :func:`edge_table` are
the exception: cheaper arithmetic, accurate to round-off, for bounds with a margin only.

Edges are grouped in chunks of :data:`CHUNK` consecutive edges, each inside a bounding sphere
(:class:`Polyline`); a chunk whose sphere is farther than the best distance found so far is
skipped. Spheres are valid for any prefix ``count`` of the vertices they were built for, since a
sphere holding a whole chunk holds every part of it.

Conventions: ``vertices`` (v, 3) in mm, C-contiguous float64; ``count >= 1`` vertices are used
(one vertex: the distance to that point); ``dist2`` are squared distances (mm^2); a residual is
the point minus its nearest polyline point (mm).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

# Edges a chunk: 8 keeps a sphere tight on a 2 mm track and the number of chunks small.
CHUNK = 8

# Edges past the hint that window_nearest_kernel and edge_window_kernel try.
_AHEAD = 3

# Sphere radii are widened by this (relative, then absolute in mm) so that round-off in the
# skip test can never drop a chunk holding a nearer edge: ~1e-16 relative errors, mm scales.
_RADIUS_SLACK = 1e-12
_RADIUS_SLACK_MM = 1e-9


class Polyline(NamedTuple):
    """A polyline with the bounding spheres of its chunks, as the chunked kernels take it.

    Attributes:
        vertices: Vertices (v, 3), mm.
        centers: Sphere centres (ceil((v - 1) / CHUNK), 3), mm; chunk c holds the edges
            ``c * CHUNK .. c * CHUNK + CHUNK - 1``.
        radii: Sphere radii (same count,), mm.
    """

    vertices: np.ndarray
    centers: np.ndarray
    radii: np.ndarray


@njit(cache=True)
def segment_residual_kernel(px, py, pz, vertices, v):
    """Nearest point of the edge ``vertices[v] -> vertices[v + 1]`` to the point ``(px, py, pz)``.

    Returns:
        ``(dist2, ex, ey, ez)``: the squared distance (mm^2) and the residual, the point minus
        its projection onto the edge (clamped to the end points), mm.
    """
    ax, ay, az = vertices[v, 0], vertices[v, 1], vertices[v, 2]
    dx, dy, dz = vertices[v + 1, 0] - ax, vertices[v + 1, 1] - ay, vertices[v + 1, 2] - az
    qx, qy, qz = px - ax, py - ay, pz - az
    dd = dx * dx + dy * dy + dz * dz
    t = 0.0
    if dd > 0.0:
        t = (qx * dx + qy * dy + qz * dz) / dd
        t = min(1.0, max(0.0, t))
    ex, ey, ez = qx - t * dx, qy - t * dy, qz - t * dz
    return ex * ex + ey * ey + ez * ez, ex, ey, ez


@njit(cache=True)
def nearest_edge_kernel(px, py, pz, vertices, count):
    """Exact nearest edge of ``vertices[:count]`` to a point, testing every edge.

    Returns:
        ``(dist2, edge, ex, ey, ez)``: squared distance (mm^2), the first nearest edge (-1 for a
        one-vertex polyline, measured to that vertex) and the residual (mm).
    """
    if count == 1:
        ex, ey, ez = px - vertices[0, 0], py - vertices[0, 1], pz - vertices[0, 2]
        return ex * ex + ey * ey + ez * ez, -1, ex, ey, ez
    best, edge = np.inf, 0
    bx, by, bz = 0.0, 0.0, 0.0
    for v in range(count - 1):
        e2, ex, ey, ez = segment_residual_kernel(px, py, pz, vertices, v)
        if e2 < best:
            best, edge, bx, by, bz = e2, v, ex, ey, ez
    return best, edge, bx, by, bz


@njit(cache=True)
def nearest_points_kernel(points, vertices, count, dist2, residuals):
    """Squared distances (S,) and residuals (S, 3) of ``points`` (S, 3), testing every edge."""
    for s in range(points.shape[0]):
        e2, _, ex, ey, ez = nearest_edge_kernel(points[s, 0], points[s, 1], points[s, 2],
                                                vertices, count)  # fmt: skip
        dist2[s] = e2
        residuals[s, 0], residuals[s, 1], residuals[s, 2] = ex, ey, ez


@njit(cache=True)
def max_distance_kernel(points, vertices, count):
    """``max_s dist(points[s], vertices[:count])`` (mm) of ``points`` (S, 3), every edge tested."""
    worst = 0.0
    for s in range(points.shape[0]):
        e2 = nearest_edge_kernel(points[s, 0], points[s, 1], points[s, 2], vertices, count)[0]
        worst = max(worst, e2)
    return np.sqrt(worst)


@njit(cache=True)
def chunk_spheres_kernel(vertices, count, first_edge, centers, radii):
    """(Re)compute the spheres of the chunks holding edges ``first_edge .. count - 2``.

    A sphere is centred on the bounding box of its chunk's vertices and reaches the farthest of
    them (widened by the round-off slack), so it holds every point of the chunk's edges.
    """
    edges = count - 1
    for c in range(max(0, first_edge) // CHUNK, (edges + CHUNK - 1) // CHUNK):
        first, last = c * CHUNK, min(edges, (c + 1) * CHUNK)  # vertices first..last
        lo0, lo1, lo2 = vertices[first, 0], vertices[first, 1], vertices[first, 2]
        hi0, hi1, hi2 = lo0, lo1, lo2
        for v in range(first + 1, last + 1):
            lo0, hi0 = min(lo0, vertices[v, 0]), max(hi0, vertices[v, 0])
            lo1, hi1 = min(lo1, vertices[v, 1]), max(hi1, vertices[v, 1])
            lo2, hi2 = min(lo2, vertices[v, 2]), max(hi2, vertices[v, 2])
        cx, cy, cz = 0.5 * (lo0 + hi0), 0.5 * (lo1 + hi1), 0.5 * (lo2 + hi2)
        reach2 = 0.0
        for v in range(first, last + 1):
            dx, dy, dz = vertices[v, 0] - cx, vertices[v, 1] - cy, vertices[v, 2] - cz
            reach2 = max(reach2, dx * dx + dy * dy + dz * dz)
        centers[c, 0], centers[c, 1], centers[c, 2] = cx, cy, cz
        radii[c] = np.sqrt(reach2) * (1.0 + _RADIUS_SLACK) + _RADIUS_SLACK_MM


def polyline(vertices: np.ndarray, capacity: int | None = None) -> Polyline:
    """A :class:`Polyline` of ``vertices`` (v, 3) mm, with room for ``capacity`` >= v vertices.

    The rows past ``v`` (zeros) are storage for a growing polyline: write a vertex there, then
    call :func:`chunk_spheres_kernel` from the edge it ends.
    """
    vertices = np.asarray(vertices, dtype=float).reshape(-1, 3)
    capacity = max(len(vertices), capacity or 0)
    storage = np.zeros((capacity, 3))
    storage[: len(vertices)] = vertices
    chunks = max(1, (capacity - 1 + CHUNK - 1) // CHUNK)
    line = Polyline(storage, np.zeros((chunks, 3)), np.zeros(chunks))
    chunk_spheres_kernel(line.vertices, len(vertices), 0, line.centers, line.radii)
    return line


@njit(cache=True)
def _chunk_may_be_nearer(px, py, pz, line, c, root):
    """Whether chunk ``c`` of ``line`` can hold a point nearer than ``root`` (mm)."""
    dx, dy, dz = px - line.centers[c, 0], py - line.centers[c, 1], pz - line.centers[c, 2]
    reach = line.radii[c] + root
    return dx * dx + dy * dy + dz * dz < reach * reach


@njit(cache=True)
def _scan_chunk(px, py, pz, vertices, edges, c, best, edge):
    """``(best, edge)`` improved by the edges of chunk ``c`` (first nearest edge kept)."""
    for v in range(c * CHUNK, min(edges, c * CHUNK + CHUNK)):
        e2 = segment_residual_kernel(px, py, pz, vertices, v)[0]
        if e2 < best:
            best, edge = e2, v
    return best, edge


@njit(cache=True)
def nearest_in_chunks_kernel(px, py, pz, line, count, best, edge, stop2):
    """Exact nearest edge of a point on ``line.vertices[:count]`` (count >= 2), by chunks.

    Starts from the bound ``best`` (mm^2: the distance to edge ``edge``, or inf); the chunk
    holding ``edge`` and its two neighbours are scanned first, then every other chunk whose
    sphere comes nearer than the best so far, in order. Returns as soon as the best is at most
    ``stop2`` (mm^2; -1 for the exact nearest edge).

    Returns:
        ``(dist2, edge)``: the best squared distance (mm^2) and its edge.
    """
    edges = count - 1
    chunks = (edges + CHUNK - 1) // CHUNK
    home = min(max(edge, 0), edges - 1) // CHUNK
    root = np.sqrt(best)
    for step in range(chunks + 3):
        if step < 3:  # home, home - 1, home + 1
            c = home + (0, -1, 1)[step]
            if c < 0 or c >= chunks:
                continue
        else:
            c = step - 3
            if home - 1 <= c <= home + 1:
                continue
        if _chunk_may_be_nearer(px, py, pz, line, c, root):
            before = best
            best, edge = _scan_chunk(px, py, pz, line.vertices, edges, c, best, edge)
            if best <= stop2:
                break
            if best < before:
                root = np.sqrt(best)
    return best, edge


@njit(cache=True)
def nearest_points_chunked_kernel(points, line, count, dist2, residuals):
    """:func:`nearest_points_kernel` by chunks (count >= 2): the same squared distances.

    Each point starts from the edge nearest to the point before it (consecutive samples of a
    body are close on the polyline).
    """
    edge = 0
    for s in range(points.shape[0]):
        px, py, pz = points[s, 0], points[s, 1], points[s, 2]
        best = segment_residual_kernel(px, py, pz, line.vertices, edge)[0]
        best, edge = nearest_in_chunks_kernel(px, py, pz, line, count, best, edge, -1.0)
        dist2[s], ex, ey, ez = segment_residual_kernel(px, py, pz, line.vertices, edge)
        residuals[s, 0], residuals[s, 1], residuals[s, 2] = ex, ey, ez


@njit(cache=True)
def bounded_max_kernel(points, line, count, bound2):
    """``max_s dist(points[s], line.vertices[:count])^2``, or any value > ``bound2`` (mm^2).

    Exact whenever the true value is at most ``bound2``. A first pass bounds each point's
    distance from above by the chunks around the one that held the previous point's nearest
    edge; then the points are checked exactly in decreasing order of that bound until it falls
    to the maximum found so far (no later point can raise it). A check stops as soon as the point
    is nearer than that maximum; the first exact value above ``bound2`` is returned at once.
    """
    edges = count - 1
    chunks = (edges + CHUNK - 1) // CHUNK
    total = points.shape[0]
    upper = np.empty(total)
    upper_edge = np.empty(total, dtype=np.int64)
    home = 0
    for s in range(total):
        best, edge = np.inf, home * CHUNK
        for c in range(max(0, home - 1), min(chunks, home + 2)):
            best, edge = _scan_chunk(points[s, 0], points[s, 1], points[s, 2], line.vertices,
                                     edges, c, best, edge)  # fmt: skip
        upper[s], upper_edge[s] = best, home * CHUNK  # the window was centred on ``home``
        home = edge // CHUNK
    order = np.argsort(-upper)
    worst = 0.0
    for index in range(total):
        s = order[index]
        if upper[s] <= worst:
            break
        best = nearest_in_chunks_kernel(points[s, 0], points[s, 1], points[s, 2], line, count,
                                        upper[s], upper_edge[s], worst)[0]  # fmt: skip
        if best > worst:
            worst = best
            if worst > bound2:
                return worst
    return worst


@njit(cache=True)
def window_nearest_kernel(px, py, pz, vertices, count, edge):
    """Nearest of the edge ``edge`` and the :data:`_AHEAD` after it (count >= 2).

    An upper bound of the point's distance: a body's next sample is usually a few edges further
    along the track than the previous one. Returns ``(dist2, edge)``, mm^2.
    """
    edge = min(edge, count - 2)
    best = segment_residual_kernel(px, py, pz, vertices, edge)[0]
    for v in range(edge + 1, min(count - 1, edge + 1 + _AHEAD)):
        e2 = segment_residual_kernel(px, py, pz, vertices, v)[0]
        if e2 < best:
            best, edge = e2, v
    return best, edge


def edge_table(vertices: np.ndarray) -> np.ndarray:
    """Per edge of ``vertices`` (v, 3), shape (v-1, 9): ``[a (3), b - a (3), 1 / |b - a|^2
    (0 for a zero-length edge), |b - a|, arc length of the polyline up to a]``, mm.

    For the cheap kernels (:func:`edge_window_kernel`, :func:`edge_at_arc_kernel`), which trade
    the exact edge test's arithmetic for speed.
    """
    vertices = np.asarray(vertices, dtype=float).reshape(-1, 3)
    start, step = vertices[:-1], np.diff(vertices, axis=0)
    length2 = np.einsum("ij,ij->i", step, step)
    inverse = np.divide(1.0, length2, out=np.zeros_like(length2), where=length2 > 0.0)
    length = np.sqrt(length2)
    arc = np.concatenate([[0.0], np.cumsum(length)[:-1]])
    return np.ascontiguousarray(np.column_stack([start, step, inverse, length, arc]))


@njit(cache=True)
def _cheap_edge_test(px, py, pz, edges, v):
    """``(dist2, t)`` of a point to edge ``v`` of an :func:`edge_table` (t: foot parameter)."""
    qx, qy, qz = px - edges[v, 0], py - edges[v, 1], pz - edges[v, 2]
    dx, dy, dz = edges[v, 3], edges[v, 4], edges[v, 5]
    t = min(1.0, max(0.0, (qx * dx + qy * dy + qz * dz) * edges[v, 6]))
    ex, ey, ez = qx - t * dx, qy - t * dy, qz - t * dz
    return ex * ex + ey * ey + ez * ez, t


@njit(cache=True)
def edge_window_kernel(px, py, pz, edges, count, edge):
    """:func:`window_nearest_kernel` on an :func:`edge_table`: fewer operations, no division.

    The squared distances agree with the exact edge test's to round-off (a few units in the
    last place of the coordinates' scale), so they serve as bounds with a margin well above it,
    never as results. Returns ``(dist2, edge)``, mm^2.
    """
    edge = min(edge, count - 2)
    best, found = np.inf, edge
    for v in range(edge, min(count - 1, edge + 1 + _AHEAD)):
        e2 = _cheap_edge_test(px, py, pz, edges, v)[0]
        if e2 < best:
            best, found = e2, v
    return best, found


@njit(cache=True)
def edge_at_arc_kernel(px, py, pz, edges, count, edge, arc):
    """Cheap distance bound of a point expected near arc length ``arc`` (mm) of the polyline.

    Walks from ``edge`` to the edge holding ``arc`` and tests it, and its neighbour when the foot
    falls on an end (as :func:`edge_window_kernel`: round-off accurate, for bounds only).
    Returns ``(dist2, edge, foot_arc)``: mm^2, the edge, the arc length of the foot (mm).
    """
    last = count - 2
    v = min(edge, last)
    while v < last and edges[v + 1, 8] <= arc:
        v += 1
    while v > 0 and edges[v, 8] > arc:
        v -= 1
    best, t = _cheap_edge_test(px, py, pz, edges, v)
    side = v + 1 if t >= 1.0 else v - 1 if t <= 0.0 else -1
    if 0 <= side <= last:
        e2, t2 = _cheap_edge_test(px, py, pz, edges, side)
        if e2 < best:
            best, v, t = e2, side, t2
    return best, v, edges[v, 8] + t * edges[v, 7]


def nearest_points(points: np.ndarray, vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Nearest point of a polyline to each of ``points``.

    Args:
        points: Query points, shape (s, 3), mm.
        vertices: Polyline vertices, shape (v, 3), v >= 1, mm.

    Returns:
        ``(nearest, residual)``: the nearest polyline points and ``points - nearest``, both
        (s, 3), mm (the distances are the residuals' norms).
    """
    points = np.ascontiguousarray(points, dtype=float).reshape(-1, 3)
    vertices = np.ascontiguousarray(vertices, dtype=float).reshape(-1, 3)
    if len(vertices) == 0:
        raise ValueError("a polyline needs at least one vertex")
    dist2 = np.empty(len(points))
    residuals = np.empty((len(points), 3))
    nearest_points_kernel(points, vertices, len(vertices), dist2, residuals)
    return points - residuals, residuals
