"""The per-step head-following objective shared by the search-based planners (optimal, PSO).

At step k, ``d_k`` (docs/conventions.md#tracking-metric) is the largest distance of a sample to the
reference curve ``Gamma_k`` (initial backbone, then ``initial tip -> Q_1 -> .. -> Q_k``). The
search-based planners minimise it with the tip on ``Q_k``. This module has the pieces they share:

- :func:`nearest_residuals_kernel`: squared distance of every sample to ``Gamma_k`` and the
  residual vector to its nearest point, whose product with the samples' Jacobian is the exact
  gradient of the squared distance (the nearest point moves along ``Gamma_k``, orthogonally to
  the residual, so its motion does not contribute);
- :func:`bounded_deviation_kernel`: ``d_k`` computed with an early exit once it exceeds a bound
  (a swarm only needs to know whether a particle beats its best);
- :func:`project_tip_kernel`: the configuration whose last segment is refitted to end on
  ``Q_k`` (the exact tip constraint for the first n-1 segments given), clamped to the limits.

The samples are those of :mod:`contiplan.metrics` (m per segment, uniform in arc length) less the
base point and the repeated joint points, which change neither the maximum nor the tip.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from contiplan.kinematics.arcfit import fit_arc_kernel
from contiplan.kinematics.pcc import chain_step_kernel
from contiplan.metrics import SAMPLES_PER_SEGMENT, reference_track, segment_residual_kernel


@njit(cache=True)
def nearest_residuals_kernel(samples, vertices, count, dist2, residuals):
    """Squared distances (S,) and residuals (S, 3) of ``samples`` (S, 3) to a polyline.

    The polyline is ``vertices[:count]`` (count >= 2); ``residuals[s]`` is ``samples[s]`` minus
    its nearest polyline point.
    """
    for s in range(samples.shape[0]):
        px0, py0, pz0 = samples[s, 0], samples[s, 1], samples[s, 2]
        best = np.inf
        bx, by, bz = 0.0, 0.0, 0.0
        for v in range(count - 1):
            e2, ex, ey, ez = segment_residual_kernel(px0, py0, pz0, vertices, v)
            if e2 < best:
                best = e2
                bx, by, bz = ex, ey, ez
        dist2[s] = best
        residuals[s, 0] = bx
        residuals[s, 1] = by
        residuals[s, 2] = bz


CHUNK_EDGES = 8

# A bending component (theta cos phi or theta sin phi, rad) moves the body about a segment
# length per rad: the optimisers weigh it as mm of displacement at this lever arm.
BEND_LEVER_MM = 50.0


@njit(cache=True)
def polyline_chunks_kernel(vertices, count, chunk, centers, radii):
    """Bounding spheres of runs of ``chunk`` consecutive edges of ``vertices[:count]``.

    Fills ``centers`` (C, 3) and ``radii`` (C,), C = ceil((count - 1) / chunk): a sphere holds
    its edges' end points, hence (being convex) the edges themselves.
    """
    edges = count - 1
    for j in range((edges + chunk - 1) // chunk):
        first = j * chunk
        last = min(first + chunk, edges)  # vertices first..last
        cx, cy, cz = 0.0, 0.0, 0.0
        for v in range(first, last + 1):
            cx += vertices[v, 0]
            cy += vertices[v, 1]
            cz += vertices[v, 2]
        size = last - first + 1
        cx, cy, cz = cx / size, cy / size, cz / size
        radius2 = 0.0
        for v in range(first, last + 1):
            dx, dy, dz = vertices[v, 0] - cx, vertices[v, 1] - cy, vertices[v, 2] - cz
            radius2 = max(radius2, dx * dx + dy * dy + dz * dz)
        centers[j, 0], centers[j, 1], centers[j, 2] = cx, cy, cz
        radii[j] = np.sqrt(radius2)


@njit(cache=True)
def nearest_residuals_chunked_kernel(samples, vertices, count, centers, radii, chunk, dist2,
                                     residuals):  # fmt: skip
    """:func:`nearest_residuals_kernel` skipping edge runs whose bounding sphere is farther.

    ``centers`` and ``radii`` come from :func:`polyline_chunks_kernel` with the same ``chunk``.
    Each sample first scans the run that held the previous sample's nearest point.
    """
    edges = count - 1
    chunks = (edges + chunk - 1) // chunk
    hint = 0
    for s in range(samples.shape[0]):
        px0, py0, pz0 = samples[s, 0], samples[s, 1], samples[s, 2]
        best = np.inf
        best_chunk = hint
        bx, by, bz = 0.0, 0.0, 0.0
        for step in range(chunks + 1):
            j = hint if step == 0 else step - 1
            if step > 0 and j == hint:
                continue
            dx, dy, dz = px0 - centers[j, 0], py0 - centers[j, 1], pz0 - centers[j, 2]
            gap = np.sqrt(dx * dx + dy * dy + dz * dz) - radii[j]
            if gap > 0.0 and gap * gap >= best:
                continue
            for v in range(j * chunk, min(j * chunk + chunk, edges)):
                e2, ex, ey, ez = segment_residual_kernel(px0, py0, pz0, vertices, v)
                if e2 < best:
                    best = e2
                    best_chunk = j
                    bx, by, bz = ex, ey, ez
        hint = best_chunk
        dist2[s] = best
        residuals[s, 0] = bx
        residuals[s, 1] = by
        residuals[s, 2] = bz


@njit(cache=True)
def bounded_deviation_kernel(samples, vertices, count, centers, radii, chunk, bound):
    """``d_k^2`` of ``samples`` (S, 3) to ``vertices[:count]``, or any value > ``bound^2``.

    Exact whenever the true value is at most ``bound`` (mm). ``centers`` and ``radii`` are the
    edge runs' bounding spheres (:func:`polyline_chunks_kernel` with the same ``chunk``). A first
    pass bounds each sample's distance from above by the run that held the previous sample's
    nearest point (consecutive samples are close on ``Gamma_k``). Then the samples are scanned in
    decreasing order of that bound, stopping when it falls below the maximum found so far (no
    later sample can raise it); a scan skips runs whose sphere is farther than its best, and
    stops as soon as the sample is nearer than the maximum.
    """
    bound2 = bound * bound
    edges = count - 1
    chunks = (edges + chunk - 1) // chunk
    total = samples.shape[0]
    upper = np.empty(total)
    home = np.empty(total, dtype=np.int64)  # the first pass scanned runs home-1..home+1
    hint = 0
    for s in range(total):
        px, py, pz = samples[s, 0], samples[s, 1], samples[s, 2]
        best = np.inf
        best_chunk = hint
        for j in range(max(0, hint - 1), min(chunks, hint + 2)):
            for v in range(j * chunk, min(j * chunk + chunk, edges)):
                e2 = segment_residual_kernel(px, py, pz, vertices, v)[0]
                if e2 < best:
                    best = e2
                    best_chunk = j
        upper[s] = best
        home[s] = hint  # the centre of the runs scanned so far
        hint = best_chunk
    order = np.argsort(-upper)
    worst = 0.0
    for index in range(total):
        s = order[index]
        if upper[s] <= worst:
            break
        px, py, pz = samples[s, 0], samples[s, 1], samples[s, 2]
        best = upper[s]
        lo, hi = max(0, home[s] - 1), min(chunks, home[s] + 2)
        for j in range(chunks):
            if lo <= j < hi:
                continue
            dx, dy, dz = px - centers[j, 0], py - centers[j, 1], pz - centers[j, 2]
            gap = np.sqrt(dx * dx + dy * dy + dz * dz) - radii[j]
            if gap > 0.0 and gap * gap >= best:
                continue
            for v in range(j * chunk, min(j * chunk + chunk, edges)):
                e2 = segment_residual_kernel(px, py, pz, vertices, v)[0]
                if e2 < best:
                    best = e2
            if best <= worst:
                break
        if best > worst:
            worst = best
            if worst > bound2:
                return worst
    return worst


@njit(cache=True)
def project_tip_kernel(config, target, length_min, length_max, theta_max, rotation, origin):
    """Refit the last segment of ``config`` (3n,) in place so that the tip lands on ``target``.

    The first n-1 segments are kept; the last is the arc from their end frame to ``target``,
    clamped to the limits. ``rotation`` (3, 3) and ``origin`` (3,) are work arrays. Returns the
    remaining tip error (mm): 0 up to round-off unless a limit was clamped.
    """
    n = config.shape[0] // 3
    rotation[:, :] = 0.0
    for k in range(3):
        rotation[k, k] = 1.0
        origin[k] = 0.0
    next_r = np.empty((3, 3))
    next_o = np.empty(3)
    for i in range(n - 1):
        chain_step_kernel(rotation, origin, config[i], config[n + i], config[2 * n + i],
                          next_r, next_o)  # fmt: skip
        rotation[:, :] = next_r
        origin[:] = next_o
    last = n - 1
    length, phi, theta = fit_arc_kernel(rotation, origin, target, config[n + last])
    clamped = False
    if theta > theta_max[last]:
        theta = theta_max[last]
        clamped = True
    if length > length_max[last]:
        length = length_max[last]
        clamped = True
    elif length < length_min[last]:
        length = length_min[last]
        clamped = True
    config[last] = length
    config[n + last] = phi
    config[2 * n + last] = theta
    if not clamped:
        return 0.0
    chain_step_kernel(rotation, origin, length, phi, theta, next_r, next_o)
    ex, ey, ez = next_o[0] - target[0], next_o[1] - target[1], next_o[2] - target[2]
    return np.sqrt(ex * ex + ey * ey + ez * ez)


class StepReference(NamedTuple):
    """``Gamma_k`` as the kernels take it.

    Attributes:
        vertices: Its vertices (count, 3), mm: initial backbone, then ``Q_1..Q_k``.
        count: Number of vertices.
        centers: Bounding-sphere centres (C, 3) of runs of :data:`CHUNK_EDGES` edges, mm.
        radii: Their radii (C,), mm.
    """

    vertices: np.ndarray
    count: int
    centers: np.ndarray
    radii: np.ndarray


def step_reference(initial_backbone: np.ndarray, track_points: list[np.ndarray]) -> StepReference:
    """``Gamma_k`` from the initial backbone (r0, 3) and the points received ``Q_1..Q_k``."""
    vertices = np.vstack([initial_backbone, *track_points]) if track_points else initial_backbone
    vertices = np.ascontiguousarray(vertices, dtype=float)
    count = len(vertices)
    chunks = (count - 1 + CHUNK_EDGES - 1) // CHUNK_EDGES
    centers = np.empty((chunks, 3))
    radii = np.empty(chunks)
    polyline_chunks_kernel(vertices, count, CHUNK_EDGES, centers, radii)
    return StepReference(vertices, count, centers, radii)


def initial_backbone(
    initial_config: np.ndarray, samples_per_segment: int = SAMPLES_PER_SEGMENT
) -> np.ndarray:
    """The initial backbone part of ``Gamma_k`` (r0, 3), as :mod:`contiplan.metrics` builds it."""
    vertices, count = reference_track(initial_config, np.empty((0, 3)), samples_per_segment)
    return vertices[:count]
