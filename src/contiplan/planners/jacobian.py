"""Jacobian pseudo-inverse IK with the length variables (Xu et al.; docs/conventions.md#baselines).

Damped least squares on the tip position over the whole configuration
``C = [L.., phi.., theta..]`` (3n variables), warm-started from the previous step:
``dC = J^T (J J^T + lambda^2 I)^-1 (Q_k - P_n(C))``, with ``J = dP_n / dC`` (3, 3n) computed
analytically (:func:`tip_jacobian`). The update itself moves each segment's bending in the
coordinates ``(u, v) = theta (cos phi, sin phi)`` (columns ``J_u = cos phi J_theta - sin phi
J_phi / theta``, ``J_v = sin phi J_theta + cos phi J_phi / theta``): in ``(phi, theta)`` a
straight segment could never leave its bending plane, since ``J_phi = 0`` at theta = 0. After
each update the configuration is projected onto the limits: theta is clamped to
``[0, theta_max]`` and L to ``[length_min, length_max]``. The update repeats until the tip is
within ``tolerance_mm`` or ``max_iterations`` is spent; the best iterate is returned.

The analytic Jacobian: with ``R_{i-1}`` the frame at ``P_{i-1}``, ``R_i`` segment i's own
rotation and ``q_i = R_{0..i}^T (P_n - P_i)`` the rest of the robot seen from segment i's end,
``dP_n/dx = R_{i-1} (dp_i/dx + (dR_i/dx) q_i)`` for x in {L_i, phi_i, theta_i}. The arc
coefficients ``sin(t)/t``, ``(1-cos t)/t`` and their derivatives use series near theta = 0, so
the Jacobian is finite and continuous through the straight configuration.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit

from contiplan.kinematics.pcc import forward_kinematics_kernel
from contiplan.kinematics.robot import Robot
from contiplan.planners.base import JointStatePlanner, StepResult
from contiplan.planners.options import check_count, check_positive, iterative_step_result
from contiplan.planners.registry import register

DEFAULT_DAMPING = 1.0
DEFAULT_TOLERANCE_MM = 1e-3
DEFAULT_MAX_ITERATIONS = 100

# Below this angle the series are used; their truncation error is below 1e-13 there.
_SERIES_THETA = 1e-2
# Smallest bending angle at which the update's Jacobian is evaluated (rad).
_THETA_FLOOR = 1e-7


@njit(cache=True)
def arc_derivatives_kernel(theta):
    """``(s, g, ds, dg)``: ``s = sin(t)/t``, ``g = (1-cos t)/t`` and their t-derivatives."""
    if abs(theta) < _SERIES_THETA:
        t2 = theta * theta
        s = 1.0 - t2 / 6.0 + t2 * t2 / 120.0 - t2 * t2 * t2 / 5040.0
        g = theta * (0.5 - t2 / 24.0 + t2 * t2 / 720.0 - t2 * t2 * t2 / 40320.0)
        ds = theta * (-1.0 / 3.0 + t2 / 30.0 - t2 * t2 / 840.0)
        dg = 0.5 - t2 / 8.0 + t2 * t2 / 144.0 - t2 * t2 * t2 / 5760.0
        return s, g, ds, dg
    st, ct = np.sin(theta), np.cos(theta)
    s = st / theta
    g = (1.0 - ct) / theta
    ds = (theta * ct - st) / (theta * theta)
    dg = (theta * st - (1.0 - ct)) / (theta * theta)
    return s, g, ds, dg


@njit(cache=True)
def tip_jacobian_kernel(config, joints, frames, jac):
    """Fill ``jac`` (3, 3n) with ``d P_n / d C``; ``joints``/``frames`` must be FK of ``config``."""
    n = config.shape[0] // 3
    q = np.empty(3)
    local = np.empty(3)
    for i in range(n):
        length, phi, theta = config[i], config[n + i], config[2 * n + i]
        cp, sp = np.cos(phi), np.sin(phi)
        ct, st = np.cos(theta), np.sin(theta)
        c2p, s2p = cp * cp - sp * sp, 2.0 * sp * cp
        s, g, ds, dg = arc_derivatives_kernel(theta)
        # q = R_{0..i}^T (P_n - P_i): the distal chain in segment i's end frame.
        for r in range(3):
            acc = 0.0
            for k in range(3):
                acc += frames[i + 1, k, r] * (joints[n, k] - joints[i + 1, k])
            q[r] = acc
        q0, q1, q2 = q[0], q[1], q[2]
        for var in range(3):
            if var == 0:  # d/dL: p_i is linear in L, R_i does not depend on L
                local[0] = cp * g
                local[1] = sp * g
                local[2] = s
            elif var == 1:  # d/dphi
                local[0] = -length * sp * g + (s2p * (1.0 - ct) * q0 + c2p * (ct - 1.0) * q1
                                               - sp * st * q2)  # fmt: skip
                local[1] = length * cp * g + (c2p * (ct - 1.0) * q0 - s2p * (1.0 - ct) * q1
                                              + cp * st * q2)  # fmt: skip
                local[2] = sp * st * q0 - cp * st * q1
            else:  # d/dtheta
                local[0] = length * cp * dg + (-cp * cp * st * q0 - cp * sp * st * q1
                                               + cp * ct * q2)  # fmt: skip
                local[1] = length * sp * dg + (-cp * sp * st * q0 - sp * sp * st * q1
                                               + sp * ct * q2)  # fmt: skip
                local[2] = length * ds + (-cp * ct * q0 - sp * ct * q1 - st * q2)
            column = var * n + i
            for r in range(3):
                jac[r, column] = (
                    frames[i, r, 0] * local[0]
                    + frames[i, r, 1] * local[1]
                    + frames[i, r, 2] * local[2]
                )


@njit(cache=True)
def project_config_kernel(config, length_min, length_max, theta_max):
    """Project ``config`` (3n,) onto the limits in place (theta < 0 becomes phi + pi)."""
    n = config.shape[0] // 3
    for i in range(n):
        theta = config[2 * n + i]
        if theta < 0.0:
            theta = -theta
            phi = config[n + i] + np.pi
            config[n + i] = phi - 2.0 * np.pi * np.floor((phi + np.pi) / (2.0 * np.pi))
        config[2 * n + i] = min(theta, theta_max[i])
        config[i] = min(max(config[i], length_min[i]), length_max[i])


@njit(cache=True)
def dls_step_kernel(joints, frames, config, target, length_min, length_max, theta_max, damping,
                    tolerance, max_iterations, jac, best_config):  # fmt: skip
    """Damped-least-squares iterations; returns ``(tip_error_mm, iterations)``.

    Works in place on ``joints`` (n+1, 3), ``frames`` (n+1, 3, 3) and ``config`` (3n,), which hold
    the best iterate on return; ``jac`` (3, 3n) and ``best_config`` (3n,) are scratch space.
    """
    n = config.shape[0] // 3
    m = 3 * n
    lam2 = damping * damping
    regular = np.empty(m)
    forward_kinematics_kernel(config, joints, frames)
    ex = target[0] - joints[n, 0]
    ey = target[1] - joints[n, 1]
    ez = target[2] - joints[n, 2]
    error = np.sqrt(ex * ex + ey * ey + ez * ez)
    best = error
    best_config[:] = config
    iterations = 0
    while error > tolerance and iterations < max_iterations:
        # Bending enters as (u, v) = theta (cos phi, sin phi): d/dphi vanishes on a straight
        # segment, which would pin its bending plane; d/du, d/dv do not. The Jacobian is taken
        # with theta at least _THETA_FLOOR (a tip offset of ~L * 1e-7 mm) so J_phi / theta is
        # its finite limit there.
        for i in range(n):
            regular[i] = config[i]
            regular[n + i] = config[n + i]
            regular[2 * n + i] = max(config[2 * n + i], _THETA_FLOOR)
        tip_jacobian_kernel(regular, joints, frames, jac)
        for i in range(n):
            cp, sp = np.cos(config[n + i]), np.sin(config[n + i])
            theta = regular[2 * n + i]
            for r in range(3):
                j_phi, j_theta = jac[r, n + i], jac[r, 2 * n + i]
                jac[r, n + i] = cp * j_theta - sp * j_phi / theta
                jac[r, 2 * n + i] = sp * j_theta + cp * j_phi / theta
        # A = J J^T + lambda^2 I (3x3, symmetric), solved by its adjugate.
        a00 = lam2
        a01 = 0.0
        a02 = 0.0
        a11 = lam2
        a12 = 0.0
        a22 = lam2
        for c in range(m):
            j0, j1, j2 = jac[0, c], jac[1, c], jac[2, c]
            a00 += j0 * j0
            a01 += j0 * j1
            a02 += j0 * j2
            a11 += j1 * j1
            a12 += j1 * j2
            a22 += j2 * j2
        c00 = a11 * a22 - a12 * a12
        c01 = a02 * a12 - a01 * a22
        c02 = a01 * a12 - a02 * a11
        c11 = a00 * a22 - a02 * a02
        c12 = a01 * a02 - a00 * a12
        c22 = a00 * a11 - a01 * a01
        det = a00 * c00 + a01 * c01 + a02 * c02
        y0 = (c00 * ex + c01 * ey + c02 * ez) / det
        y1 = (c01 * ex + c11 * ey + c12 * ez) / det
        y2 = (c02 * ex + c12 * ey + c22 * ez) / det
        for i in range(n):
            config[i] += jac[0, i] * y0 + jac[1, i] * y1 + jac[2, i] * y2
            theta, phi = config[2 * n + i], config[n + i]
            u = theta * np.cos(phi) + jac[0, n + i] * y0 + jac[1, n + i] * y1 + jac[2, n + i] * y2
            v = theta * np.sin(phi) + jac[0, 2 * n + i] * y0 + jac[1, 2 * n + i] * y1
            v += jac[2, 2 * n + i] * y2
            config[2 * n + i] = np.sqrt(u * u + v * v)
            if config[2 * n + i] > 0.0:
                config[n + i] = np.arctan2(v, u)
        project_config_kernel(config, length_min, length_max, theta_max)
        forward_kinematics_kernel(config, joints, frames)
        iterations += 1
        ex = target[0] - joints[n, 0]
        ey = target[1] - joints[n, 1]
        ez = target[2] - joints[n, 2]
        error = np.sqrt(ex * ex + ey * ey + ez * ez)
        if error < best:
            best = error
            best_config[:] = config
    if error != best:  # the last iterate is not the best (or is NaN): restore
        config[:] = best_config
        forward_kinematics_kernel(config, joints, frames)
    return best, iterations


def tip_jacobian(config: np.ndarray) -> np.ndarray:
    """Jacobian of the tip position with respect to the configuration.

    Args:
        config: ``[L.., phi.., theta..]``, shape (3n,), mm and rad.

    Returns:
        ``d P_n / d C``, shape (3, 3n): columns for L are dimensionless (mm/mm), for phi and
        theta in mm/rad.
    """
    config = np.ascontiguousarray(config, dtype=float)
    n = config.shape[0] // 3
    joints = np.empty((n + 1, 3))
    frames = np.empty((n + 1, 3, 3))
    forward_kinematics_kernel(config, joints, frames)
    jac = np.empty((3, 3 * n))
    tip_jacobian_kernel(config, joints, frames, jac)
    return jac


@register
class JacobianDLS(JointStatePlanner):
    """Damped-least-squares tip IK over all of C, warm-started, limits by projection.

    Args:
        robot: The robot.
        damping: lambda of the damped least squares (mm, > 0); default 1.0.
        tolerance_mm: Tip tolerance (mm, > 0) at which an update stops iterating; also the
            tolerance ``track()`` judges reach by. Default 1e-3.
        max_iterations: Updates allowed per step (>= 1); default 100.
    """

    name = "jacobian"

    def __init__(
        self,
        robot: Robot,
        damping: float = DEFAULT_DAMPING,
        tolerance_mm: float = DEFAULT_TOLERANCE_MM,
        max_iterations: int = DEFAULT_MAX_ITERATIONS,
    ) -> None:
        self.damping = check_positive(damping, "damping")
        self.tolerance_mm = check_positive(tolerance_mm, "tolerance_mm")
        self.max_iterations = check_count(max_iterations, "max_iterations")
        self.tip_tolerance_mm = self.tolerance_mm
        n = robot.n
        self._jac = np.empty((3, 3 * n))
        self._best = np.empty(3 * n)
        self.iterations_ = 0
        super().__init__(robot)

    @property
    def params(self) -> dict[str, Any]:
        return {
            "damping": self.damping,
            "tolerance_mm": self.tolerance_mm,
            "max_iterations": self.max_iterations,
        }

    def _step(self, target: np.ndarray) -> StepResult:
        tip_error, self.iterations_ = dls_step_kernel(
            self._joints, self._frames, self._config, target, self._length_min,
            self._length_max, self._theta_max, self.damping, self.tolerance_mm,
            self.max_iterations, self._jac, self._best,
        )  # fmt: skip
        return iterative_step_result(self, tip_error, self.tolerance_mm)
