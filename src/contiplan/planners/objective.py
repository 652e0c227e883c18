"""The per-step head-following objective shared by the search-based planners (optimal, PSO).

At step k the deviation ``d_k`` (SPEC 4) is the largest distance from a backbone sample to the
reference curve ``Gamma_k`` (initial backbone, then ``initial tip -> Q_1 -> .. -> Q_k``). The
search-based planners minimise it with the tip on ``Q_k``. This module has the pieces they share:

- :class:`StepReference`: ``Gamma_k`` with the chunk spheres of
  :mod:`contiplan.paths.polyline`, whose kernels give the squared distance of every sample and
  the residual to its nearest point (its product with the samples' Jacobian is the exact
  gradient of the squared distance: the nearest point moves along ``Gamma_k``, orthogonally to
  the residual, so its motion does not contribute), and ``d_k`` with an early exit once it
  exceeds a bound (a swarm only needs to know whether a particle beats its best);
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
from contiplan.metrics import SAMPLES_PER_SEGMENT, reference_track
from contiplan.paths.polyline import Polyline, polyline

# A bending component (theta cos phi or theta sin phi, rad) moves the body about a segment
# length per rad: the optimisers weigh it as mm of displacement at this lever arm.
BEND_LEVER_MM = 50.0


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
        centers: Chunk sphere centres (:class:`contiplan.paths.polyline.Polyline`), mm.
        radii: Their radii, mm.
    """

    vertices: np.ndarray
    count: int
    centers: np.ndarray
    radii: np.ndarray

    @property
    def line(self) -> Polyline:
        """The polyline record of the chunked kernels."""
        return Polyline(self.vertices, self.centers, self.radii)


def step_reference(initial_backbone: np.ndarray, track_points: list[np.ndarray]) -> StepReference:
    """``Gamma_k`` from the initial backbone (r0, 3) and the points received ``Q_1..Q_k``."""
    vertices = np.vstack([initial_backbone, *track_points]) if track_points else initial_backbone
    line = polyline(vertices)
    return StepReference(line.vertices, len(vertices), line.centers, line.radii)


def initial_backbone(
    initial_config: np.ndarray, samples_per_segment: int = SAMPLES_PER_SEGMENT
) -> np.ndarray:
    """The initial backbone part of ``Gamma_k`` (r0, 3), as :mod:`contiplan.metrics` builds it."""
    vertices, count = reference_track(initial_config, np.empty((0, 3)), samples_per_segment)
    return vertices[:count]
