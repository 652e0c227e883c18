"""FABRIK for continuum robots (FABRIKc, SPEC 7) with extensible segments.

Each constant-curvature segment i is replaced by two virtual links of equal length
``l_i = (L_i / theta_i) tan(theta_i / 2)`` (``L_i / 2`` at theta 0) that meet at a virtual joint
``J_i``: the links are the tangents of the arc at its two ends, so the chain
``P_0, J_1, P_1, J_2, .., J_n, P_n`` is straight through every ``P_i`` (tangent continuity) and
bends at ``J_i`` by exactly ``theta_i``. One FABRIK iteration on that chain:

* Forward reaching (tip to base): ``P'_n = Q_k``; for i = n..1 the virtual joint ``J'_i`` goes on
  the line from ``P'_i`` towards the old ``J_n`` (last segment) or straight on through ``P'_i``
  (tangent continuity), and ``P'_{i-1}`` goes from ``J'_i`` towards the old ``P_{i-1}``, its
  direction projected into the cone of half-angle ``theta_max`` (bending limit). Both links are
  then given the length ``L_i tan(theta/2)/theta`` of the new angle with the segment's current
  ``L_i``, so the segment stays one CC arc of unchanged length (the FABRIKc link-length update).
* Backward reaching (base to tip): ``P''_0 = P_0``, the first link along z. The segments are
  extensible, so the virtual-link length is free within what the length limits allow: each
  ``J''_i`` is placed on the tangent at the length that makes the segment end on ``P'_i``
  (the constant-curvature arc through it), then theta and L are clamped to the limits
  (:func:`~contiplan.kinematics.arcfit.fit_configuration_kernel`).

The iteration repeats until the tip is within ``tolerance_mm`` of ``Q_k`` or ``max_iterations``
is spent; the best iterate (smallest tip error) is returned. The solver is warm-started from the
previous step's configuration (the driver shared with CRRIK is
:mod:`contiplan.planners.iterative`). See docs/baselines.md.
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

# Virtual links are infinite at theta = pi; the forward pass keeps the virtual-joint angle just
# below it so the chain stays finite (the backward pass still allows theta_max).
VIRTUAL_THETA_CAP = np.pi - 1e-3
_TINY = 1e-12


@njit(cache=True)
def virtual_link_factor_kernel(theta):
    """``tan(theta/2) / theta`` (the virtual-link length per mm of arc), 1/2 at theta 0."""
    if theta < 1e-4:
        return 0.5 + theta * theta / 24.0
    return np.tan(0.5 * theta) / theta


@njit(cache=True)
def forward_reaching_kernel(joints, frames, config, target, theta_max, out):
    """FABRIKc forward reaching: fill ``out`` (n+1, 3) with ``P'_0..P'_n`` (``P'_n = target``).

    ``joints`` (n+1, 3), ``frames`` (n+1, 3, 3) and ``config`` (3n,) describe the current chain.
    """
    n = config.shape[0] // 3
    for k in range(3):
        out[n, k] = target[k]
    # d: unit direction from P'_i to J'_i. For the last segment towards the old virtual joint.
    length = config[n - 1]
    link = length * virtual_link_factor_kernel(config[3 * n - 1])
    dx = joints[n - 1, 0] + link * frames[n - 1, 0, 2] - target[0]
    dy = joints[n - 1, 1] + link * frames[n - 1, 1, 2] - target[1]
    dz = joints[n - 1, 2] + link * frames[n - 1, 2, 2] - target[2]
    norm = np.sqrt(dx * dx + dy * dy + dz * dz)
    if norm < _TINY:
        dx, dy, dz = -frames[n, 0, 2], -frames[n, 1, 2], -frames[n, 2, 2]
    else:
        dx, dy, dz = dx / norm, dy / norm, dz / norm
    for i in range(n, 0, -1):
        length = config[i - 1]
        theta = config[2 * n + i - 1]
        link = length * virtual_link_factor_kernel(theta)
        jx = out[i, 0] + link * dx
        jy = out[i, 1] + link * dy
        jz = out[i, 2] + link * dz
        # e: unit direction from J'_i towards the old proximal end P_{i-1}.
        ex = joints[i - 1, 0] - jx
        ey = joints[i - 1, 1] - jy
        ez = joints[i - 1, 2] - jz
        norm = np.sqrt(ex * ex + ey * ey + ez * ez)
        if norm < _TINY:
            ex, ey, ez = dx, dy, dz
        else:
            ex, ey, ez = ex / norm, ey / norm, ez / norm
        # Bending limit: the virtual-joint angle is angle(e, d) (0 for a straight segment).
        limit = min(theta_max[i - 1], VIRTUAL_THETA_CAP)
        cos_angle = ex * dx + ey * dy + ez * dz
        if cos_angle < np.cos(limit):
            wx = ex - cos_angle * dx
            wy = ey - cos_angle * dy
            wz = ez - cos_angle * dz
            wn = np.sqrt(wx * wx + wy * wy + wz * wz)
            if wn < _TINY:
                # e opposite to d: bend in the segment's current plane (any plane is as good).
                wx, wy, wz = frames[i - 1, 0, 0], frames[i - 1, 1, 0], frames[i - 1, 2, 0]
                dot = wx * dx + wy * dy + wz * dz
                wx, wy, wz = wx - dot * dx, wy - dot * dy, wz - dot * dz
                wn = np.sqrt(wx * wx + wy * wy + wz * wz)
            c, s = np.cos(limit), np.sin(limit)
            ex = c * dx + s * wx / wn
            ey = c * dy + s * wy / wn
            ez = c * dz + s * wz / wn
            cos_angle = c
        angle = np.arccos(min(1.0, max(-1.0, cos_angle)))
        # Equal virtual links of the new angle for the segment's current length.
        link = length * virtual_link_factor_kernel(angle)
        jx = out[i, 0] + link * dx
        jy = out[i, 1] + link * dy
        jz = out[i, 2] + link * dz
        out[i - 1, 0] = jx + link * ex
        out[i - 1, 1] = jy + link * ey
        out[i - 1, 2] = jz + link * ez
        # Tangent continuity: the next link continues straight on through P'_{i-1}.
        dx, dy, dz = ex, ey, ez


@njit(cache=True)
def fabrik_step_kernel(joints, frames, config, target, length_min, length_max, theta_max,
                       tolerance, max_iterations, reached, best_config, limits):  # fmt: skip
    """FABRIKc iterations from the current chain; returns ``(tip_error_mm, iterations)``.

    Works in place on ``joints`` (n+1, 3), ``frames`` (n+1, 3, 3) and ``config`` (3n,), which hold
    the best iterate on return; ``reached`` (n+1, 3), ``best_config`` (3n,) and ``limits`` (n,)
    are scratch space.
    """
    # The start (the previous step's configuration) is the first candidate.
    error = best = tip_error_kernel(joints, target)
    best_config[:] = config
    iterations = 0
    while iterations < max_iterations:
        forward_reaching_kernel(joints, frames, config, target, theta_max, reached)
        error, best = backward_fit_kernel(reached, target, length_min, length_max, theta_max,
                                          config, joints, frames, limits, best,
                                          best_config)  # fmt: skip
        iterations += 1
        if error <= tolerance:
            break
    restore_best_kernel(error, best, config, best_config, joints, frames)
    return best, iterations


@register
class FABRIK(IterativeTipPlanner):
    """FABRIKc with extensible segments, warm-started from the previous configuration.

    Args:
        robot: The robot.
        tolerance_mm: Tip tolerance (mm, > 0) at which an update stops iterating; also the
            tolerance ``track()`` judges reach by. Default 1e-3.
        max_iterations: Forward-and-backward iterations allowed per update (>= 1); default
            1000.
    """

    name = "fabrik"
    _step_kernel = staticmethod(fabrik_step_kernel)
