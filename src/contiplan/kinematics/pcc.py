"""Forward kinematics of piecewise-constant-curvature (PCC) robots (paper Eqs. 1-2, corrected).

Segment i, in the frame at the end of segment i-1:
``T_i = Trans(p_i) Rz(phi_i) Ry(theta_i) Rz(-phi_i)`` with
``p_i = (L_i / theta_i) [cos phi_i (1 - cos theta_i), sin phi_i (1 - cos theta_i), sin theta_i]``,
which tends to ``[0, 0, L_i]`` as ``theta_i -> 0``; near 0 a series replaces the quotient.

Lengths in mm, angles in rad. The compiled kernels (``*_kernel``) work in place on
preallocated arrays for the per-step planners; the plain functions allocate and are what the
rest of the code calls.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

# Below this bending angle the series of sin(t)/t and (1-cos t)/t are exact to double precision.
_SERIES_THETA = 1e-4


@njit(cache=True, fastmath=False)
def arc_coefficients_kernel(theta: float) -> tuple[float, float]:
    """``(sin(theta)/theta, (1-cos(theta))/theta)``, continuous through theta = 0."""
    if abs(theta) < _SERIES_THETA:
        t2 = theta * theta
        return 1.0 - t2 / 6.0 + t2 * t2 / 120.0, theta / 2.0 - theta * t2 / 24.0
    half_sine = np.sin(0.5 * theta)
    # 2 sin^2(t/2) / t instead of (1 - cos t) / t: no cancellation just above the series range
    return np.sin(theta) / theta, 2.0 * half_sine * half_sine / theta


@njit(cache=True)
def segment_local_kernel(length, phi, theta, rotation, position):
    """Fill ``rotation`` (3, 3) and ``position`` (3,) of one segment in its base frame."""
    cp, sp = np.cos(phi), np.sin(phi)
    ct, st = np.cos(theta), np.sin(theta)
    sinc, cosc = arc_coefficients_kernel(theta)
    rotation[0, 0] = cp * cp * ct + sp * sp
    rotation[0, 1] = cp * sp * (ct - 1.0)
    rotation[0, 2] = cp * st
    rotation[1, 0] = cp * sp * (ct - 1.0)
    rotation[1, 1] = sp * sp * ct + cp * cp
    rotation[1, 2] = sp * st
    rotation[2, 0] = -cp * st
    rotation[2, 1] = -sp * st
    rotation[2, 2] = ct
    position[0] = length * cp * cosc
    position[1] = length * sp * cosc
    position[2] = length * sinc


class ArcTerms(NamedTuple):
    """What composing a segment takes: its length (mm) and the trigonometry of its angles.

    ``sinc``, ``cosc`` are :func:`arc_coefficients_kernel`'s ``sin(theta)/theta`` and
    ``(1 - cos(theta))/theta``; :func:`arc_terms_kernel` builds them from known sines.
    """

    length: float
    cos_phi: float
    sin_phi: float
    cos_theta: float
    sin_theta: float
    sinc: float
    cosc: float


@njit(cache=True)
def arc_terms_kernel(length, cos_phi, sin_phi, theta, cos_theta, sin_theta, half_sine):
    """:class:`ArcTerms` of a segment whose sines are known (``half_sine = sin(theta/2)``).

    The coefficients with :func:`arc_coefficients_kernel`'s arithmetic and series.
    """
    if abs(theta) < _SERIES_THETA:
        sinc, cosc = arc_coefficients_kernel(theta)
    else:
        sinc, cosc = sin_theta / theta, 2.0 * half_sine * half_sine / theta
    return ArcTerms(length, cos_phi, sin_phi, cos_theta, sin_theta, sinc, cosc)


@njit(cache=True)
def compose_arc_kernel(frame_rotation, frame_origin, arc, out_rotation, out_origin):
    """Compose one segment (:class:`ArcTerms`) onto a frame: its end frame into the ``out_*``.

    The segment's local frame is :func:`segment_local_kernel`'s, in scalars (no work arrays:
    this runs several times a planner step), with the same arithmetic in the same order.
    """
    length, cp, sp, ct, st, sinc, cosc = arc
    r01 = cp * sp * (ct - 1.0)
    r00, r02 = cp * cp * ct + sp * sp, cp * st
    r10, r11, r12 = r01, sp * sp * ct + cp * cp, sp * st
    r20, r21, r22 = -cp * st, -sp * st, ct
    p0, p1, p2 = length * cp * cosc, length * sp * cosc, length * sinc
    for row in range(3):
        a0, a1, a2 = frame_rotation[row, 0], frame_rotation[row, 1], frame_rotation[row, 2]
        out_origin[row] = frame_origin[row] + a0 * p0 + a1 * p1 + a2 * p2
        # 0.0 + first term, as a sum started at zero: keeps the sign of a zero entry
        out_rotation[row, 0] = 0.0 + a0 * r00 + a1 * r10 + a2 * r20
        out_rotation[row, 1] = 0.0 + a0 * r01 + a1 * r11 + a2 * r21
        out_rotation[row, 2] = 0.0 + a0 * r02 + a1 * r12 + a2 * r22


@njit(cache=True)
def chain_step_kernel(frame_rotation, frame_origin, length, phi, theta, out_rotation, out_origin):
    """Compose the segment ``(length, phi, theta)`` onto a frame (:func:`compose_arc_kernel`)."""
    sinc, cosc = arc_coefficients_kernel(theta)
    arc = ArcTerms(length, np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta), sinc, cosc)
    compose_arc_kernel(frame_rotation, frame_origin, arc, out_rotation, out_origin)


@njit(cache=True)
def forward_kinematics_kernel(config, joints, frames):
    """Joint points (n+1, 3) and frames (n+1, 3, 3) of ``config`` (3n,), base at the origin."""
    n = config.shape[0] // 3
    joints[0, :] = 0.0
    frames[0, :, :] = 0.0
    for k in range(3):
        frames[0, k, k] = 1.0
    for i in range(n):
        chain_step_kernel(
            frames[i], joints[i], config[i], config[n + i], config[2 * n + i],
            frames[i + 1], joints[i + 1],
        )  # fmt: skip


@njit(cache=True)
def backbone_kernel(config, samples_per_segment, out):
    """Backbone samples (n*m, 3), m per segment uniform in arc length, both ends included."""
    n = config.shape[0] // 3
    rotation = np.eye(3)
    origin = np.zeros(3)
    local_r = np.empty((3, 3))
    local_p = np.empty(3)
    next_r = np.empty((3, 3))
    next_p = np.empty(3)
    m = samples_per_segment
    for i in range(n):
        length, phi, theta = config[i], config[n + i], config[2 * n + i]
        for j in range(m):
            u = j / (m - 1)
            segment_local_kernel(length * u, phi, theta * u, local_r, local_p)
            for row in range(3):
                acc = origin[row]
                for col in range(3):
                    acc += rotation[row, col] * local_p[col]
                out[i * m + j, row] = acc
        chain_step_kernel(rotation, origin, length, phi, theta, next_r, next_p)
        rotation[:, :] = next_r
        origin[:] = next_p


def segment_transform(length: float, phi: float, theta: float) -> np.ndarray:
    """Homogeneous transform (4, 4) of one segment in the frame at its base (paper Eq. 1)."""
    transform = np.eye(4)
    rotation = np.empty((3, 3))
    position = np.empty(3)
    segment_local_kernel(float(length), float(phi), float(theta), rotation, position)
    transform[:3, :3] = rotation
    transform[:3, 3] = position
    return transform


def forward_kinematics(config: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Joint points and frames of a configuration.

    Args:
        config: ``[L.., phi.., theta..]``, shape (3n,), mm and rad.

    Returns:
        ``(joints, frames)``: joint points ``P_0..P_n`` shape (n+1, 3) in mm, and the frame
        rotations at those points, shape (n+1, 3, 3) (``frames[0]`` is the identity).
    """
    config = np.ascontiguousarray(config, dtype=float)
    n = config.shape[0] // 3
    joints = np.empty((n + 1, 3))
    frames = np.empty((n + 1, 3, 3))
    forward_kinematics_kernel(config, joints, frames)
    return joints, frames


def joint_points(config: np.ndarray) -> np.ndarray:
    """Joint points ``P_0..P_n`` (n+1, 3) in mm of a configuration (3n,)."""
    return forward_kinematics(config)[0]


def tip_transform(config: np.ndarray) -> np.ndarray:
    """Homogeneous transform (4, 4) of the tip frame ``T_0^n`` (paper Eq. 2)."""
    joints, frames = forward_kinematics(config)
    transform = np.eye(4)
    transform[:3, :3] = frames[-1]
    transform[:3, 3] = joints[-1]
    return transform


def backbone_points(config: np.ndarray, samples_per_segment: int = 20) -> np.ndarray:
    """Backbone samples (n*m, 3) in mm, m = ``samples_per_segment`` >= 2 per segment.

    Samples are uniform in arc length and include both ends of every segment, so joint points
    appear twice (end of one segment, start of the next).
    """
    if samples_per_segment < 2:
        raise ValueError("samples_per_segment must be at least 2")
    config = np.ascontiguousarray(config, dtype=float)
    n = config.shape[0] // 3
    out = np.empty((n * samples_per_segment, 3))
    backbone_kernel(config, samples_per_segment, out)
    return out
