"""The growing reference curve ``Gamma_k`` of a streaming planner, with fast nearest-point queries.

``Gamma_k`` (docs/conventions.md#tracking-metric) grows only by one ``Q_k`` a step. The refine of
:mod:`contiplan.planners.pahf_refine` asks many times a step for the nearest point of every
backbone sample, so the search is organised around two facts:

- a sample's nearest edge moves little between two evaluations, so a *local* search (a small
  window around the last nearest edge, then a walk downhill along the polyline) finds it in a few
  edge tests; the answer is an edge of the polyline, so its distance is never below the exact one;
- for an *exact* search the edges are grouped in chunks of ``CHUNK`` consecutive edges, each
  bounded by a sphere (kept up to date as the track grows: only the last chunk changes); a chunk
  whose sphere is farther than the best distance found so far cannot hold the nearest point and
  is skipped without testing its edges.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from contiplan.metrics import segment_residual_kernel

# Edges a chunk; 8 keeps the sphere tight on a 2 mm track and the chunk count small.
CHUNK = 8

# Half-width (edges) of the window a local search starts with, before walking downhill.
_WINDOW = 1


@njit(cache=True)
def local_nearest_kernel(samples, vertices, count, hints, dist2, residuals):
    """Nearest point of each sample (S, 3) on ``vertices[:count]`` by local search from ``hints``.

    ``hints`` (S,) holds each sample's last nearest edge and is updated; ``dist2`` (S,) and
    ``residuals`` (S, 3) (sample minus nearest point) are written. Each distance is that of a
    real point of the polyline, so it bounds the exact distance from above.
    """
    edges = count - 1
    for s in range(samples.shape[0]):
        px, py, pz = samples[s, 0], samples[s, 1], samples[s, 2]
        h = min(max(hints[s], 0), edges - 1)
        lo = max(0, h - _WINDOW)
        hi = min(edges - 1, h + _WINDOW)
        best = np.inf
        be = lo
        rx, ry, rz = 0.0, 0.0, 0.0
        for v in range(lo, hi + 1):
            e2, ex, ey, ez = segment_residual_kernel(px, py, pz, vertices, v)
            if e2 < best:
                best, be, rx, ry, rz = e2, v, ex, ey, ez
        # Walk on while one of the next two edges is nearer (a zero-length or a collinear
        # edge may tie with the current one).
        if be == lo:
            v = lo - 1
            while v >= 0:
                e2, ex, ey, ez = segment_residual_kernel(px, py, pz, vertices, v)
                if e2 < best:
                    best, be, rx, ry, rz = e2, v, ex, ey, ez
                    v -= 1
                    continue
                if v >= 1:
                    e2, ex, ey, ez = segment_residual_kernel(px, py, pz, vertices, v - 1)
                    if e2 < best:
                        best, be, rx, ry, rz = e2, v - 1, ex, ey, ez
                        v -= 2
                        continue
                break
        if be == hi:
            v = hi + 1
            while v < edges:
                e2, ex, ey, ez = segment_residual_kernel(px, py, pz, vertices, v)
                if e2 < best:
                    best, be, rx, ry, rz = e2, v, ex, ey, ez
                    v += 1
                    continue
                if v + 1 < edges:
                    e2, ex, ey, ez = segment_residual_kernel(px, py, pz, vertices, v + 1)
                    if e2 < best:
                        best, be, rx, ry, rz = e2, v + 1, ex, ey, ez
                        v += 2
                        continue
                break
        hints[s] = be
        dist2[s] = best
        residuals[s, 0] = rx
        residuals[s, 1] = ry
        residuals[s, 2] = rz


@njit(cache=True)
def _exact_one(px, py, pz, vertices, edges, centers, radii, best, be):
    """Exact nearest edge of one point, starting from the bound ``best`` at edge ``be``."""
    chunks = (edges + CHUNK - 1) // CHUNK
    reach = np.sqrt(best)
    for c in range(chunks):
        cx, cy, cz = px - centers[c, 0], py - centers[c, 1], pz - centers[c, 2]
        # The chunk can hold a nearer point only if its sphere comes within sqrt(best).
        limit = radii[c] + reach
        if cx * cx + cy * cy + cz * cz >= limit * limit:
            continue
        for v in range(c * CHUNK, min(edges, (c + 1) * CHUNK)):
            e2 = segment_residual_kernel(px, py, pz, vertices, v)[0]
            if e2 < best:
                best, be = e2, v
                reach = np.sqrt(best)
    return best, be


@njit(cache=True)
def exact_max_kernel(samples, vertices, count, centers, radii, hints, dist2, residuals):
    """Exact ``max_s dist(samples[s], Gamma)^2`` from local-search values ``dist2`` (S,).

    ``dist2`` must hold upper bounds of the squared distances with their edges in ``hints``
    (as :func:`local_nearest_kernel` leaves them). Samples are checked exactly in decreasing
    order of their bound until the bound falls to the exact maximum found so far (no other
    sample can exceed it); the checked samples' ``dist2``, ``hints`` and ``residuals`` (S, 3)
    are corrected.
    """
    edges = count - 1
    order = np.argsort(-dist2)
    worst = 0.0
    for index in range(order.shape[0]):
        s = order[index]
        if dist2[s] <= worst:
            break
        best, be = _exact_one(samples[s, 0], samples[s, 1], samples[s, 2], vertices, edges,
                              centers, radii, dist2[s], hints[s])  # fmt: skip
        if be != hints[s]:
            hints[s] = be
            dist2[s], residuals[s, 0], residuals[s, 1], residuals[s, 2] = segment_residual_kernel(
                samples[s, 0], samples[s, 1], samples[s, 2], vertices, be
            )
        worst = max(worst, best)
    return worst


@njit(cache=True)
def update_chunks_kernel(vertices, count, first_edge, centers, radii):
    """Recompute the bounding spheres of the chunks holding edges ``first_edge..count-2``.

    A chunk's sphere is centred on the bounding box of its vertices and reaches the farthest of
    them, so it contains every point of its edges (a ball is convex).
    """
    edges = count - 1
    if edges <= 0:
        return
    for c in range(max(0, first_edge) // CHUNK, (edges + CHUNK - 1) // CHUNK):
        first = c * CHUNK
        last = min(edges, (c + 1) * CHUNK)  # last vertex of the chunk
        lo = np.empty(3)
        hi = np.empty(3)
        for k in range(3):
            lo[k] = vertices[first, k]
            hi[k] = vertices[first, k]
        for v in range(first + 1, last + 1):
            for k in range(3):
                lo[k] = min(lo[k], vertices[v, k])
                hi[k] = max(hi[k], vertices[v, k])
        for k in range(3):
            centers[c, k] = 0.5 * (lo[k] + hi[k])
        reach = 0.0
        for v in range(first, last + 1):
            dx = vertices[v, 0] - centers[c, 0]
            dy = vertices[v, 1] - centers[c, 1]
            dz = vertices[v, 2] - centers[c, 2]
            reach = max(reach, dx * dx + dy * dy + dz * dz)
        radii[c] = np.sqrt(reach)


class GrowingTrack:
    """``Gamma_k`` as a growing vertex array with chunk spheres.

    Args:
        initial: The initial backbone part (r0, 3), mm; consecutive duplicate vertices
            (the shared joint points) are dropped, which changes no distance.

    Attributes:
        vertices: Vertex storage (capacity, 3); the first ``count`` rows are ``Gamma_k``.
        count: Number of vertices of ``Gamma_k``.
        centers: Chunk sphere centres (capacity / CHUNK + 1, 3), mm.
        radii: Chunk sphere radii, mm.
    """

    def __init__(self, initial: np.ndarray) -> None:
        initial = np.asarray(initial, dtype=float).reshape(-1, 3)
        keep = np.ones(len(initial), dtype=bool)
        keep[1:] = np.any(np.diff(initial, axis=0) != 0.0, axis=1)
        initial = initial[keep]
        if len(initial) < 2:
            # A degenerate initial backbone: one point, repeated so that there is one edge.
            initial = np.vstack([initial[:1], initial[:1]])
        self.count = len(initial)
        self._allocate(max(256, 2 * self.count))
        self.vertices[: self.count] = initial
        update_chunks_kernel(self.vertices, self.count, 0, self.centers, self.radii)

    def _allocate(self, capacity: int) -> None:
        vertices = np.zeros((capacity, 3))
        centers = np.zeros((capacity // CHUNK + 1, 3))
        radii = np.zeros(capacity // CHUNK + 1)
        if hasattr(self, "vertices"):
            vertices[: self.count] = self.vertices[: self.count]
            chunks = len(self.radii)
            centers[:chunks] = self.centers
            radii[:chunks] = self.radii
        self.vertices, self.centers, self.radii = vertices, centers, radii

    def append(self, point: np.ndarray) -> None:
        """Add ``Q_k`` (3,) to the end of the track."""
        if self.count == len(self.vertices):
            self._allocate(2 * len(self.vertices))
        self.vertices[self.count] = point
        self.count += 1
        update_chunks_kernel(self.vertices, self.count, self.count - 2, self.centers, self.radii)
