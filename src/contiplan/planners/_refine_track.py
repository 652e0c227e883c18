"""The growing reference curve ``Gamma_k`` of a streaming planner, with fast nearest-point queries.

``Gamma_k`` (docs/conventions.md#tracking-metric) grows only by one ``Q_k`` a step. The refine of
:mod:`contiplan.planners.pahf_refine` asks many times a step for the nearest point of every
backbone sample, so the search is organised around two facts:

- a sample's nearest edge moves little between two evaluations, so a *local* search (a small
  window around the last nearest edge, then a walk downhill along the polyline) finds it in a few
  edge tests; the answer is an edge of the polyline, so its distance is never below the exact one;
- an *exact* search is :func:`contiplan.paths.polyline.nearest_in_chunks_kernel`: the track is
  a :class:`~contiplan.paths.polyline.Polyline` whose chunk spheres are kept up to date as it
  grows (only the last chunk changes), and a chunk whose sphere is farther than the best
  distance found so far is skipped without testing its edges.

The edge test is the polyline family's :func:`~contiplan.paths.polyline.segment_residual_kernel`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from contiplan.paths.polyline import (
    chunk_spheres_kernel,
    nearest_in_chunks_kernel,
    polyline,
    segment_residual_kernel,
)

# Every pahf-refine kernel (here and in :mod:`contiplan.planners._refine_kernels`) is compiled
# with numpy's error model: a float division by zero would give inf or NaN instead of raising
# (none occurs: each divisor is checked or bounded away from 0). Without a division's zero test
# and its exception path, which holds the arrays in scope, numba prunes most reference counting
# of the small kernels (docs/pahf_refine.md); same results.
refine_jit = njit(cache=True, error_model="numpy")

# The family's edge test compiled inline into the local search's loops (a plain call there made
# the whole pahf-refine step 7 % slower; the function itself is the same).
_edge_test = njit(cache=True, inline="always", error_model="numpy")(segment_residual_kernel.py_func)

# Half-width (edges) of the window a local search starts with, before walking downhill.
_WINDOW = 1


@refine_jit
def local_nearest_kernel(samples, vertices, count, hints, dist2, residuals, bound=np.inf):
    """Nearest point of each sample (S, 3) on ``vertices[:count]`` by local search from ``hints``.

    ``hints`` (S,) holds each sample's last nearest edge and is updated; ``dist2`` (S,) and
    ``residuals`` (S, 3) (sample minus nearest point) are written. Each distance is that of a
    real point of the polyline, so it bounds the exact distance from above.

    With a finite ``bound`` (mm) the search stops at the first sample whose distance is not
    below it (``sqrt(dist2) < bound`` false; NaN included), leaving the later samples' values
    stale: a trial that must beat the bound cannot win then, and needs no more. Each sample's
    search is independent of the others', so the values written are the same either way.
    Returns whether every distance is below the bound (True for ``np.inf``).
    """
    bounded = bound < np.inf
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
            e2, ex, ey, ez = _edge_test(px, py, pz, vertices, v)
            if e2 < best:
                best, be, rx, ry, rz = e2, v, ex, ey, ez
        # Walk on while one of the next two edges is nearer (a zero-length or a collinear
        # edge may tie with the current one).
        if be == lo:
            v = lo - 1
            while v >= 0:
                e2, ex, ey, ez = _edge_test(px, py, pz, vertices, v)
                if e2 < best:
                    best, be, rx, ry, rz = e2, v, ex, ey, ez
                    v -= 1
                    continue
                if v >= 1:
                    e2, ex, ey, ez = _edge_test(px, py, pz, vertices, v - 1)
                    if e2 < best:
                        best, be, rx, ry, rz = e2, v - 1, ex, ey, ez
                        v -= 2
                        continue
                break
        if be == hi:
            v = hi + 1
            while v < edges:
                e2, ex, ey, ez = _edge_test(px, py, pz, vertices, v)
                if e2 < best:
                    best, be, rx, ry, rz = e2, v, ex, ey, ez
                    v += 1
                    continue
                if v + 1 < edges:
                    e2, ex, ey, ez = _edge_test(px, py, pz, vertices, v + 1)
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
        if bounded and not np.sqrt(best) < bound:
            return False
    return True


@refine_jit
def exact_max_kernel(samples, line, count, hints, dist2, residuals):
    """Exact ``max_s dist(samples[s], Gamma)^2`` from local-search values ``dist2`` (S,).

    ``dist2`` must hold upper bounds of the squared distances with their edges in ``hints``
    (as :func:`local_nearest_kernel` leaves them); ``line`` is ``Gamma_k``
    (:class:`~contiplan.paths.polyline.Polyline`, first ``count`` vertices). Samples are checked
    exactly in decreasing order of their bound until the bound falls to the exact maximum found
    so far (no other sample can exceed it); the checked samples' ``dist2``, ``hints`` and
    ``residuals`` (S, 3) are corrected.
    """
    vertices = line.vertices
    worst = 0.0
    # The samples in decreasing order of their bound (ties by index), picked one at a time:
    # few are checked before the bound falls to the maximum, so no sort (and no allocation).
    # ``after`` and ``after_index`` are the last pick; a checked sample's corrected value is
    # at most ``worst``, so picking it again ends the loop as it should.
    after, after_index = np.inf, -1
    while True:
        s, bound = -1, -1.0
        for t in range(dist2.shape[0]):
            value = dist2[t]
            if value > bound and (value < after or (value == after and t > after_index)):
                s, bound = t, value
        if s < 0 or bound <= worst:
            break
        after, after_index = bound, s
        best, be = nearest_in_chunks_kernel(samples[s, 0], samples[s, 1], samples[s, 2], line,
                                            count, dist2[s], hints[s], -1.0)  # fmt: skip
        if be != hints[s]:
            hints[s] = be
            dist2[s], residuals[s, 0], residuals[s, 1], residuals[s, 2] = segment_residual_kernel(
                samples[s, 0], samples[s, 1], samples[s, 2], vertices, be
            )
        worst = max(worst, best)
    return worst


class GrowingTrack:
    """``Gamma_k`` as a growing :class:`~contiplan.paths.polyline.Polyline`.

    Args:
        initial: The initial backbone part (r0, 3), mm; consecutive duplicate vertices
            (the shared joint points) are dropped, which changes no distance.

    Attributes:
        line: The polyline storage (capacity vertices, with its chunk spheres); the first
            ``count`` rows of ``line.vertices`` are ``Gamma_k``.
        count: Number of vertices of ``Gamma_k``.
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
        self.line = polyline(initial, max(256, 2 * self.count))

    @property
    def vertices(self) -> np.ndarray:
        """The vertex storage (capacity, 3), mm."""
        return self.line.vertices

    def append(self, point: np.ndarray) -> None:
        """Add ``Q_k`` (3,) to the end of the track."""
        if self.count == len(self.line.vertices):
            self.line = polyline(self.line.vertices, 2 * self.count)
        self.line.vertices[self.count] = point
        self.count += 1
        line = self.line
        chunk_spheres_kernel(line.vertices, self.count, self.count - 2, line.centers, line.radii)
