"""Inverse of the PCC model: the arcs through given joint points (docs/conventions.md#arc-fitting).

Segment i is the unique arc that leaves ``P_{i-1}`` along the end tangent of segment i-1 (the base
z axis for segment 1) and ends at ``P_i``. In that segment's base frame, with chord ``c``:
bending angle ``theta = 2 * angle(z, c)``, direction ``phi = atan2(c_y, c_x)`` and length
``L = |c| theta / (2 sin(theta / 2))`` (``|c|`` as theta -> 0).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from contiplan.kinematics.pcc import chain_step_kernel
from contiplan.kinematics.robot import Robot

# Limit flags written by the fitting kernel, one bit mask per segment.
LIMIT_NONE, LIMIT_LENGTH_MIN, LIMIT_LENGTH_MAX, LIMIT_THETA_MAX = 0, 1, 2, 4
LIMIT_NAMES = {LIMIT_LENGTH_MIN: "length_min", LIMIT_LENGTH_MAX: "length_max",
               LIMIT_THETA_MAX: "theta_max"}  # fmt: skip


def limit_names(flags: int) -> list[str]:
    """Names of the limits set in a segment's bit mask of ``LIMIT_*`` flags."""
    return [name for bit, name in LIMIT_NAMES.items() if flags & bit]


_TINY = 1e-12


@njit(cache=True)
def fit_arc_kernel(rotation, origin, target, previous_phi):
    """Arc ``(L, phi, theta)`` from ``origin`` with tangent ``rotation[:, 2]`` to ``target``.

    ``previous_phi`` is kept when the chord is along the tangent and phi is undefined.
    """
    c0 = target[0] - origin[0]
    c1 = target[1] - origin[1]
    c2 = target[2] - origin[2]
    # chord in the segment's base frame: R^T c
    x = rotation[0, 0] * c0 + rotation[1, 0] * c1 + rotation[2, 0] * c2
    y = rotation[0, 1] * c0 + rotation[1, 1] * c1 + rotation[2, 1] * c2
    z = rotation[0, 2] * c0 + rotation[1, 2] * c1 + rotation[2, 2] * c2
    lateral = np.sqrt(x * x + y * y)
    chord = np.sqrt(lateral * lateral + z * z)
    if chord < _TINY:
        return 0.0, previous_phi, 0.0
    theta = 2.0 * np.arctan2(lateral, z)
    phi = previous_phi if lateral <= 1e-12 * chord else np.arctan2(y, x)
    half = 0.5 * theta
    if half < 1e-4:
        length = chord * (1.0 + half * half / 6.0)
    elif np.sin(half) < _TINY:
        length = np.inf
    else:
        length = chord * half / np.sin(half)
    return length, phi, theta


@njit(cache=True)
def fit_configuration_kernel(targets, length_min, length_max, theta_max, config, joints, frames,
                             limits):  # fmt: skip
    """Fit arcs through ``targets`` (n+1, 3) segment by segment, clamped to the limits.

    Each arc starts at the end frame of the already fitted (and clamped) chain, so a clamp moves
    every later joint. ``config`` (3n,) holds the previous configuration on entry (for phi where
    it is undefined) and the result on exit; ``joints`` (n+1, 3) and ``frames`` (n+1, 3, 3) get
    the forward kinematics of the result and ``limits`` (n,) a ``LIMIT_*`` bit mask per segment.
    """
    n = config.shape[0] // 3
    joints[0, :] = targets[0]
    frames[0, :, :] = 0.0
    for k in range(3):
        frames[0, k, k] = 1.0
    for i in range(n):
        length, phi, theta = fit_arc_kernel(frames[i], joints[i], targets[i + 1], config[n + i])
        code = 0
        if theta > theta_max[i]:
            theta = theta_max[i]
            code |= 4
        if length > length_max[i]:
            length = length_max[i]
            code |= 2
        elif length < length_min[i]:
            length = length_min[i]
            code |= 1
        limits[i] = code
        config[i] = length
        config[n + i] = phi
        config[2 * n + i] = theta
        chain_step_kernel(frames[i], joints[i], length, phi, theta, frames[i + 1], joints[i + 1])


def fit_arc(
    start_rotation: np.ndarray, start_point: np.ndarray, end_point: np.ndarray
) -> tuple[float, float, float]:
    """The unconstrained arc from a start frame to an end point.

    Args:
        start_rotation: Rotation (3, 3) of the segment's base frame; its z column is the tangent.
        start_point: Start of the arc, (3,) mm.
        end_point: End of the arc, (3,) mm.

    Returns:
        ``(length_mm, phi_rad, theta_rad)`` with theta in [0, 2 pi] and phi in (-pi, pi].
    """
    return fit_arc_kernel(
        np.ascontiguousarray(start_rotation, dtype=float),
        np.ascontiguousarray(start_point, dtype=float),
        np.ascontiguousarray(end_point, dtype=float),
        0.0,
    )


def fit_configuration(
    robot: Robot, points: np.ndarray, previous_config: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Configuration whose joint points best pass through ``points`` within the robot's limits.

    Args:
        robot: The robot (limits).
        points: Target joint points ``P_0..P_n``, shape (n+1, 3), mm; ``P_0`` is the base.
        previous_config: Configuration (3n,) whose phi is kept for straight segments.

    Returns:
        ``(config, joints, limits)``: configuration (3n,), its joint points (n+1, 3), and per
        segment the limit that was clamped (``LIMIT_*`` codes, shape (n,)).
    """
    points = np.ascontiguousarray(points, dtype=float)
    n = robot.n
    if points.shape != (n + 1, 3):
        raise ValueError(f"points must have shape ({n + 1}, 3), got {points.shape}")
    config = (
        robot.initial_config()
        if previous_config is None
        else np.array(previous_config, dtype=float)
    )
    joints = np.empty((n + 1, 3))
    frames = np.empty((n + 1, 3, 3))
    limits = np.zeros(n, dtype=np.int64)
    fit_configuration_kernel(
        points, robot.length_min, robot.length_max, robot.theta_max, config, joints, frames, limits
    )
    return config, joints, limits
