"""Curvature-vector coordinates of a PCC robot and the Jacobian of its backbone samples.

The paper's ``(L, phi, theta)`` per segment is singular at ``theta = 0`` (phi undefined, and the
bound ``theta >= 0`` makes a straight segment a corner of the search space). Optimisers work
better in the coordinates ``q = [L_1..L_n, kx_1..kx_n, ky_1..ky_n]`` with
``kx = theta cos phi``, ``ky = theta sin phi``: the segment transform is an analytic function of
``(L, kx, ky)`` everywhere (the exponential map of the bending vector ``omega = (-ky, kx, 0)``),
and ``theta <= theta_max`` becomes ``kx^2 + ky^2 <= theta_max^2``.

With ``theta = |k|``, ``f(theta) = (1 - cos theta) / theta^2`` and ``g(theta) = sin theta / theta``
(both even and smooth; a series is used near 0):

- ``p = L [kx f, ky f, g]`` (the segment's end point in its base frame), and
- ``R = I + g K1 + f K2`` with ``K1 = [omega]x`` and ``K2 = [omega]x^2``,

which is the segment transform of docs/conventions.md#forward-kinematics. Lengths in mm, bending
components in rad.
"""

from __future__ import annotations

import numpy as np
from numba import njit

# Below this bending angle the series of f, g, F = f'/theta, G = g'/theta are used (exact to
# about 1e-16; the closed forms lose digits to cancellation as theta -> 0).
_SERIES_THETA = 2e-2


@njit(cache=True, inline="always")
def bend_functions_sin_cos_kernel(t, s, c):
    """``(f, g, F, G)`` of :func:`bend_functions_kernel` at ``t`` (rad) from ``s = sin t``,
    ``c = cos t`` (the series below :data:`_SERIES_THETA` use ``t`` alone)."""
    if t < _SERIES_THETA:
        t2 = t * t
        f = 0.5 - t2 / 24.0 + t2 * t2 / 720.0
        g = 1.0 - t2 / 6.0 + t2 * t2 / 120.0
        big_f = -1.0 / 12.0 + t2 / 180.0 - t2 * t2 / 6720.0
        big_g = -1.0 / 3.0 + t2 / 30.0 - t2 * t2 / 840.0
        return f, g, big_f, big_g
    t2 = t * t
    f = (1.0 - c) / t2
    g = s / t
    big_f = (t * s - 2.0 * (1.0 - c)) / (t2 * t2)
    big_g = (t * c - s) / (t2 * t)
    return f, g, big_f, big_g


@njit(cache=True)
def bend_functions_kernel(theta):
    """``(f, g, F, G)`` at ``theta`` (rad): see the module docstring; ``F = f'/theta``."""
    if theta < _SERIES_THETA:
        return bend_functions_sin_cos_kernel(theta, 0.0, 1.0)  # sin and cos are not needed
    return bend_functions_sin_cos_kernel(theta, np.sin(theta), np.cos(theta))


@njit(cache=True, inline="always")
def segment_curvature_kernel(length, kx, ky, rotation, position, d_rotation, d_position):
    """Local transform of one segment and its partials with respect to ``(L, kx, ky)``.

    Fills ``rotation`` (3, 3), ``position`` (3,), ``d_rotation`` (3, 3, 3) and ``d_position``
    (3, 3), the last index of the partials being the parameter (0: L, 1: kx, 2: ky).
    """
    theta = np.sqrt(kx * kx + ky * ky)
    f, g, big_f, big_g = bend_functions_kernel(theta)
    # R = I + g K1 + f K2 with K1 = [omega]x, K2 = [omega]x^2 for omega = (-ky, kx, 0):
    # K1 = [[0, 0, kx], [0, 0, ky], [-kx, -ky, 0]],
    # K2 = [[-kx^2, -kx ky, 0], [-kx ky, -ky^2, 0], [0, 0, -theta^2]].
    # d f / d kx = F kx (F = f'/theta, d theta / d kx = kx / theta), and likewise for g.
    kxx, kxy, kyy = kx * kx, kx * ky, ky * ky
    rotation[0, 0] = 1.0 - f * kxx
    rotation[0, 1] = -f * kxy
    rotation[0, 2] = g * kx
    rotation[1, 0] = -f * kxy
    rotation[1, 1] = 1.0 - f * kyy
    rotation[1, 2] = g * ky
    rotation[2, 0] = -g * kx
    rotation[2, 1] = -g * ky
    rotation[2, 2] = 1.0 - f * (kxx + kyy)
    gx, gy = big_g * kx, big_g * ky  # d g / d kx, d g / d ky
    fx, fy = big_f * kx, big_f * ky  # d f / d kx, d f / d ky
    for r in range(3):
        for c in range(3):
            d_rotation[r, c, 0] = 0.0
    # d/dkx of (g K1 + f K2)
    d_rotation[0, 0, 1] = -fx * kxx - f * 2.0 * kx
    d_rotation[0, 1, 1] = -fx * kxy - f * ky
    d_rotation[0, 2, 1] = gx * kx + g
    d_rotation[1, 0, 1] = -fx * kxy - f * ky
    d_rotation[1, 1, 1] = -fx * kyy
    d_rotation[1, 2, 1] = gx * ky
    d_rotation[2, 0, 1] = -gx * kx - g
    d_rotation[2, 1, 1] = -gx * ky
    d_rotation[2, 2, 1] = -fx * (kxx + kyy) - f * 2.0 * kx
    # d/dky
    d_rotation[0, 0, 2] = -fy * kxx
    d_rotation[0, 1, 2] = -fy * kxy - f * kx
    d_rotation[0, 2, 2] = gy * kx
    d_rotation[1, 0, 2] = -fy * kxy - f * kx
    d_rotation[1, 1, 2] = -fy * kyy - f * 2.0 * ky
    d_rotation[1, 2, 2] = gy * ky + g
    d_rotation[2, 0, 2] = -gy * kx
    d_rotation[2, 1, 2] = -gy * ky - g
    d_rotation[2, 2, 2] = -fy * (kxx + kyy) - f * 2.0 * ky
    position[0] = length * kx * f
    position[1] = length * ky * f
    position[2] = length * g
    d_position[0, 0] = kx * f
    d_position[1, 0] = ky * f
    d_position[2, 0] = g
    d_position[0, 1] = length * (f + kx * kx * big_f)
    d_position[1, 1] = length * kx * ky * big_f
    d_position[2, 1] = length * kx * big_g
    d_position[0, 2] = length * kx * ky * big_f
    d_position[1, 2] = length * (f + ky * ky * big_f)
    d_position[2, 2] = length * ky * big_g


@njit(cache=True)
def chain_kernel(q, local_r, local_p, local_dr, local_dp, world_r, world_o):
    """Segment transforms and partials (see ``segment_curvature_kernel``) and world frames.

    ``q`` (3n,) curvature coordinates; fills ``local_r`` (n, 3, 3), ``local_p`` (n, 3),
    ``local_dr`` (n, 3, 3, 3), ``local_dp`` (n, 3, 3), ``world_r`` (n+1, 3, 3) and ``world_o``
    (n+1, 3) (the frame at the base of each segment, then the tip frame).
    """
    n = q.shape[0] // 3
    world_r[0, :, :] = 0.0
    world_o[0, :] = 0.0
    for k in range(3):
        world_r[0, k, k] = 1.0
    for i in range(n):
        chain_segment_kernel(q, i, local_r, local_p, local_dr, local_dp, world_r, world_o)


@njit(cache=True, inline="always")
def chain_segment_kernel(q, i, local_r, local_p, local_dr, local_dp, world_r, world_o):
    """Segment ``i`` of :func:`chain_kernel`: its transform and partials, and the world frame at
    its end from the one at its base (``world_r[i]``, ``world_o[i]``, already set)."""
    n = q.shape[0] // 3
    segment_curvature_kernel(q[i], q[n + i], q[2 * n + i], local_r[i], local_p[i], local_dr[i],
                             local_dp[i])  # fmt: skip
    for r in range(3):
        acc = world_o[i, r]
        for c in range(3):
            acc += world_r[i, r, c] * local_p[i, c]
            value = 0.0
            for k in range(3):
                value += world_r[i, r, k] * local_r[i, k, c]
            world_r[i + 1, r, c] = value
        world_o[i + 1, r] = acc


@njit(cache=True)
def backbone_jacobian_kernel(q, samples_per_segment, samples, jacobian):
    """Backbone samples and their Jacobian with respect to ``q = [L.., kx.., ky..]`` (3n,).

    Per segment the samples are at arc fractions ``u = j / (m - 1)``, j = 1..m-1 (the base and
    the repeated joint points are left out), so ``samples`` has shape (n (m-1), 3), the last row
    being the tip, and ``jacobian`` has shape (n (m-1), 3, 3n).
    """
    n = q.shape[0] // 3
    m = samples_per_segment
    per = m - 1
    # Full-segment local transforms and partials, then world frames at every joint.
    local_r = np.empty((n, 3, 3))
    local_p = np.empty((n, 3))
    local_dr = np.empty((n, 3, 3, 3))
    local_dp = np.empty((n, 3, 3))
    world_r = np.empty((n + 1, 3, 3))
    world_o = np.empty((n + 1, 3))
    chain_kernel(q, local_r, local_p, local_dr, local_dp, world_r, world_o)
    sample_r = np.empty((3, 3))
    sample_p = np.empty(3)
    sample_dr = np.empty((3, 3, 3))
    sample_dp = np.empty((3, 3))
    w = np.empty(3)
    w_next = np.empty(3)
    jacobian[:, :, :] = 0.0
    for i in range(n):
        for j in range(1, m):
            u = j / (m - 1)
            s = i * per + j - 1
            segment_curvature_kernel(u * q[i], u * q[n + i], u * q[2 * n + i], sample_r, sample_p,
                                     sample_dr, sample_dp)  # fmt: skip
            for r in range(3):
                acc = world_o[i, r]
                for c in range(3):
                    acc += world_r[i, r, c] * sample_p[c]
                samples[s, r] = acc
                # Own parameters enter scaled by u (the sample is the arc (uL, u kx, u ky)).
                for a in range(3):
                    value = 0.0
                    for c in range(3):
                        value += world_r[i, r, c] * sample_dp[c, a]
                    jacobian[s, r, a * n + i] = u * value
            # Earlier segments: w is the sample in the frame at the end of segment jj.
            for c in range(3):
                w[c] = sample_p[c]
            for jj in range(i - 1, -1, -1):
                for a in range(3):
                    for r in range(3):
                        local = local_dp[jj, r, a]
                        for c in range(3):
                            local += local_dr[jj, r, c, a] * w[c]
                        w_next[r] = local
                    for r in range(3):
                        value = 0.0
                        for c in range(3):
                            value += world_r[jj, r, c] * w_next[c]
                        jacobian[s, r, a * n + jj] = value
                for r in range(3):
                    acc = local_p[jj, r]
                    for c in range(3):
                        acc += local_r[jj, r, c] * w[c]
                    w_next[r] = acc
                for c in range(3):
                    w[c] = w_next[c]


def curvature_from_config(config: np.ndarray) -> np.ndarray:
    """``[L.., kx.., ky..]`` (3n,) from ``[L.., phi.., theta..]`` (3n,)."""
    config = np.asarray(config, dtype=float)
    n = config.shape[-1] // 3
    lengths, phis, thetas = config[..., :n], config[..., n : 2 * n], config[..., 2 * n :]
    return np.concatenate([lengths, thetas * np.cos(phis), thetas * np.sin(phis)], axis=-1)


def config_from_curvature(q: np.ndarray, previous_config: np.ndarray | None = None) -> np.ndarray:
    """``[L.., phi.., theta..]`` (3n,) from ``[L.., kx.., ky..]`` (3n,).

    Where a segment is straight (``theta = 0``) phi is undefined; it is taken from
    ``previous_config`` (3n,) when given, else 0.
    """
    q = np.asarray(q, dtype=float)
    n = q.shape[-1] // 3
    kx, ky = q[..., n : 2 * n], q[..., 2 * n :]
    thetas = np.hypot(kx, ky)
    phis = np.arctan2(ky, kx)
    if previous_config is not None:
        phis = np.where(thetas > 0.0, phis, np.asarray(previous_config)[..., n : 2 * n])
    return np.concatenate([q[..., :n], phis, thetas], axis=-1)


def backbone_jacobian(
    q: np.ndarray, samples_per_segment: int = 20
) -> tuple[np.ndarray, np.ndarray]:
    """Backbone samples and their Jacobian in curvature coordinates.

    Args:
        q: ``[L.., kx.., ky..]``, shape (3n,), mm and rad.
        samples_per_segment: m >= 2; samples at ``u = j/(m-1)``, j = 1..m-1, per segment.

    Returns:
        ``(samples, jacobian)``: shape (n (m-1), 3) in mm (last row the tip), and
        ``d samples / d q`` shape (n (m-1), 3, 3n).
    """
    if samples_per_segment < 2:
        raise ValueError("samples_per_segment must be at least 2")
    q = np.ascontiguousarray(q, dtype=float)
    n = q.shape[0] // 3
    count = n * (samples_per_segment - 1)
    samples = np.empty((count, 3))
    jacobian = np.empty((count, 3, 3 * n))
    backbone_jacobian_kernel(q, samples_per_segment, samples, jacobian)
    return samples, jacobian
