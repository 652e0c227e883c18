"""Inverse of the PCC model: the arcs through given joint points (docs/conventions.md#arc-fitting).

Segment i is the unique arc that leaves ``P_{i-1}`` along the end tangent of segment i-1 (the base
z axis for segment 1) and ends at ``P_i``. In that segment's base frame, with chord ``c``:
bending angle ``theta = 2 * angle(z, c)``, direction ``phi = atan2(c_y, c_x)`` and length
``L = |c| theta / (2 sin(theta / 2))`` (``|c|`` as theta -> 0).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from contiplan.kinematics.pcc import arc_terms_kernel, compose_arc_kernel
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
def fit_arc_terms_kernel(rotation, origin, target, previous_phi):
    """Arc from ``origin`` with tangent ``rotation[:, 2]`` to ``target``, with its trigonometry.

    Returns ``(L, phi, theta, cos phi, sin phi, cos theta, sin theta, sin(theta / 2))``;
    ``previous_phi`` is kept when the chord is along the tangent and phi is undefined. The
    sines and cosines come from the chord ``(x, y, z)`` in the segment's base frame, not from
    the angles (exact identities; they differ from ``cos(phi)`` etc. by round-off, ~1e-16):
    with ``l = |(x, y)|`` and ``theta = 2 atan2(l, z)``, ``(cos phi, sin phi) = (x, y) / l``,
    ``cos theta = (z^2 - l^2) / |c|^2``, ``sin theta = 2 l z / |c|^2``, ``sin(theta/2) = l / |c|``.
    """
    c0 = target[0] - origin[0]
    c1 = target[1] - origin[1]
    c2 = target[2] - origin[2]
    # chord in the segment's base frame: R^T c
    x = rotation[0, 0] * c0 + rotation[1, 0] * c1 + rotation[2, 0] * c2
    y = rotation[0, 1] * c0 + rotation[1, 1] * c1 + rotation[2, 1] * c2
    z = rotation[0, 2] * c0 + rotation[1, 2] * c1 + rotation[2, 2] * c2
    lateral = np.sqrt(x * x + y * y)
    lateral2 = lateral * lateral
    chord2 = lateral2 + z * z
    chord = np.sqrt(chord2)
    if chord < _TINY:
        return 0.0, previous_phi, 0.0, np.cos(previous_phi), np.sin(previous_phi), 1.0, 0.0, 0.0
    theta = 2.0 * np.arctan2(lateral, z)
    if lateral <= 1e-12 * chord:
        phi, cos_phi, sin_phi = previous_phi, np.cos(previous_phi), np.sin(previous_phi)
    else:
        phi, cos_phi, sin_phi = np.arctan2(y, x), x / lateral, y / lateral
    half, half_sine = 0.5 * theta, lateral / chord
    if half < 1e-4:
        length = chord * (1.0 + half * half / 6.0)
    elif half_sine < _TINY:
        length = np.inf
    else:
        length = chord * half / half_sine
    cos_theta, sin_theta = (z * z - lateral2) / chord2, 2.0 * lateral * z / chord2
    return length, phi, theta, cos_phi, sin_phi, cos_theta, sin_theta, half_sine


@njit(cache=True)
def fit_arc_kernel(rotation, origin, target, previous_phi):
    """Arc ``(L, phi, theta)`` from ``origin`` with tangent ``rotation[:, 2]`` to ``target``.

    ``previous_phi`` is kept when the chord is along the tangent and phi is undefined.
    """
    return fit_arc_terms_kernel(rotation, origin, target, previous_phi)[:3]


# inlined into its callers: a call passes every array with a reference count taken and given
# back (two atomic operations each), which inlined code mostly drops
@njit(cache=True, inline="always")
def fit_configuration_kernel(targets, length_min, length_max, theta_max, config, joints, frames,
                             limits):  # fmt: skip
    """Fit arcs through ``targets`` (n+1, 3) segment by segment, clamped to the limits.

    Each arc starts at the end frame of the already fitted (and clamped) chain, so a clamp moves
    every later joint. ``config`` (3n,) holds the previous configuration on entry (for phi where
    it is undefined) and the result on exit; ``joints`` (n+1, 3) and ``frames`` (n+1, 3, 3) get
    the chain of the result and ``limits`` (n,) a ``LIMIT_*`` bit mask per segment. The chain
    is composed from the fit's own sines (:func:`fit_arc_terms_kernel`), so it equals
    ``forward_kinematics(config)`` to round-off (~1e-13 mm), not bit for bit.
    """
    n = config.shape[0] // 3
    for k in range(3):  # in scalars: joints[0] = targets[0] would copy targets[0] first
        joints[0, k] = targets[0, k]
        for c in range(3):
            frames[0, k, c] = 0.0
        frames[0, k, k] = 1.0
    for i in range(n):
        length, phi, theta, cos_phi, sin_phi, cos_theta, sin_theta, half_sine = (
            fit_arc_terms_kernel(frames[i], joints[i], targets[i + 1], config[n + i])
        )
        code = 0
        if theta > theta_max[i]:
            theta = theta_max[i]
            cos_theta, sin_theta, half_sine = np.cos(theta), np.sin(theta), np.sin(0.5 * theta)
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
        arc = arc_terms_kernel(length, cos_phi, sin_phi, theta, cos_theta, sin_theta, half_sine)
        compose_arc_kernel(frames[i], joints[i], arc, frames[i + 1], joints[i + 1])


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
