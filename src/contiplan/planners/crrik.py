"""CRRIK: continuum-robot reaching inverse kinematics (after Wu et al., J. Intell. Robot. Syst.
2022), with extensible segments.

Only the paper's abstract is available: CRRIK is derived from FABRIK, its forward iteration
follows "the physical process of pulling a rope with a fixed end", and the joint limits (and
obstacle avoidance) are applied in the backward iteration. Built from that (docs/baselines.md
gives every choice and why):

* The chain is the joint points ``P_0..P_n``; segment i is a piece of rope of the segment's
  current arc length ``L_i`` between ``P_{i-1}`` and ``P_i``.
* Forward iteration (tip to base): the tip is put on ``Q_k`` and the rope is pulled from there
  while its other end is held. A rope transmits tension only: a piece whose ends are closer than
  its length is slack and leaves its proximal end where it is; a piece pulled beyond its length is
  taut, and drags its proximal end along the line to the distance ``L_i``. So
  ``P'_{i-1} = P_{i-1}`` if ``|P_{i-1} - P'_i| <= L_i``, else
  ``P'_{i-1} = P'_i + L_i (P_{i-1} - P'_i) / |P_{i-1} - P'_i|``.
* Backward iteration (base to tip): the base is fixed again and each segment becomes the
  constant-curvature arc that leaves ``P''_{i-1}`` along the previous end tangent and ends on
  ``P'_i``, with its bending angle clamped to ``theta_max`` and its length to
  ``[length_min, length_max]`` (the joint limits); the later segments start from the clamped
  chain. Obstacle avoidance would enter here as well; no scene is handled yet.

The iterations repeat until the tip is within ``tolerance_mm`` of ``Q_k`` or ``max_iterations``
is spent; the best iterate is returned. Warm-started from the previous step's configuration.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from contiplan.planners.iterative import (
    IterativeTipPlanner,
    backward_fit_kernel,
    restore_best_kernel,
    tip_error_kernel,
)
from contiplan.planners.registry import register


@njit(cache=True)
def rope_pull_kernel(joints, config, target, length_max, out):
    """CRRIK forward iteration: fill ``out`` (n+1, 3) with the pulled joints ``P'_0..P'_n``.

    ``joints`` (n+1, 3) and ``config`` (3n,) describe the current chain; ``target`` (3,) is
    where the tip is pulled to. Pieces of rope (segments) pull only when taut.
    """
    n = config.shape[0] // 3
    for k in range(3):
        out[n, k] = target[k]
    for i in range(n, 0, -1):
        vx = joints[i - 1, 0] - out[i, 0]
        vy = joints[i - 1, 1] - out[i, 1]
        vz = joints[i - 1, 2] - out[i, 2]
        distance = np.sqrt(vx * vx + vy * vy + vz * vz)
        rope = config[i - 1]
        if rope >= length_max[i - 1] - 1e-9:
            # Fully paid out: the piece is taut at its present span.
            cx = joints[i, 0] - joints[i - 1, 0]
            cy = joints[i, 1] - joints[i - 1, 1]
            cz = joints[i, 2] - joints[i - 1, 2]
            rope = np.sqrt(cx * cx + cy * cy + cz * cz)
        if distance <= rope:
            for k in range(3):
                out[i - 1, k] = joints[i - 1, k]
        else:
            scale = rope / distance
            out[i - 1, 0] = out[i, 0] + scale * vx
            out[i - 1, 1] = out[i, 1] + scale * vy
            out[i - 1, 2] = out[i, 2] + scale * vz


@njit(cache=True)
def crrik_step_kernel(joints, frames, config, target, length_min, length_max, theta_max,
                      tolerance, max_iterations, pulled, best_config, limits):  # fmt: skip
    """CRRIK iterations from the current chain; returns ``(tip_error_mm, iterations)``.

    Works in place on ``joints`` (n+1, 3), ``frames`` (n+1, 3, 3) and ``config`` (3n,), which hold
    the best iterate on return; ``pulled`` (n+1, 3), ``best_config`` (3n,) and ``limits`` (n,)
    are scratch space.
    """
    # The start (the previous step's configuration) is the first candidate.
    error = best = tip_error_kernel(joints, target)
    best_config[:] = config
    iterations = 0
    while iterations < max_iterations:
        rope_pull_kernel(joints, config, target, length_max, pulled)
        error, best = backward_fit_kernel(pulled, target, length_min, length_max, theta_max,
                                          config, joints, frames, limits, best,
                                          best_config)  # fmt: skip
        iterations += 1
        if error <= tolerance:
            break
    restore_best_kernel(error, best, config, best_config, joints, frames)
    return best, iterations


@register
class CRRIK(IterativeTipPlanner):
    """CRRIK (rope-pulling forward iteration, limits in the backward iteration), extensible.

    Args:
        robot: The robot.
        tolerance_mm: Tip tolerance (mm, > 0) at which an update stops iterating; also the
            tolerance ``track()`` judges reach by. Default 1e-3.
        max_iterations: Forward-and-backward iterations allowed per update (>= 1); default
            1000.
    """

    name = "crrik"
    _step_kernel = staticmethod(crrik_step_kernel)
