"""Compiled kernels of the ``pahf-refine`` planner: a damped minimax SQP refine of ``d_k``.

Variables: the curvature coordinates (:mod:`contiplan.kinematics.curvature`) of the first n-1
segments, ``x = [L_1..L_{n-1}, kx_1..kx_{n-1}, ky_1..ky_{n-1}]`` (smooth through straight
segments). The last segment is always the arc from their end frame to ``Q_k``
(:func:`~contiplan.kinematics.arcfit.fit_arc_kernel`, in :func:`evaluate_kernel`), so the tip
is on ``Q_k`` by construction. Linearised, that arc is
``dq_n = -A^-1 B dx`` (``A``, ``B``: the tip Jacobian's columns of the last segment and of
``x``), so a sample's reduced Jacobian ``J_x - J_n A^-1 B`` is the body's motion in the null
space of the tip Jacobian.

Step (:func:`minimax_iteration_kernel`): a damped SQP step on the maximum of the sample
distances ``d_s``, ``min_s max_j (d_j + g_j . s) + 0.5 s^T B s`` over the candidate samples (the
local maxima of ``d`` along the body within half of the maximum, and their neighbours;
``g_j = r_j^T J_j / d_j``), solved exactly through its dual, a small QP on the simplex
(:func:`simplex_qp_kernel`, an active-set method). ``B`` is the Gauss-Newton curvature
``sum w_j J_j^T P_j J_j / d_j`` (``P_j`` projects out the residual and the nearest edge's
direction: a distance to a line grows quadratically across it; ``w`` the softmax weights at
temperature tau) plus Levenberg-Marquardt damping in body displacement (a bending component
counts a 50 mm lever), adapted on acceptance of the true maximum. A length on a bound that the
step pushes out is held; the last segment's length on a bound is held to first order
(``B^-1`` restricted to ``dL_n = 0``) and, if the refitted arc still crosses it, clamped there
and the tip moved back onto ``Q_k`` by Newton steps on the other coordinates.

Starts (:func:`refine_setup_kernel`, :func:`explore_setup_kernel`): the iterations stay in the
basin of ``d_k`` they start in, and the per-step optimum sometimes moves to another one (length
passed from one segment to another, tens of mm within a few steps). Besides PAHF's update and
the previous shape, each step tries one explore start, the previous shape with its lengths
moved along one of a cycle of directions; it gets its own iterations and replaces the main
iterate if it ends lower.

Speed: only the candidates and the tip need a Jacobian, so Jacobian rows are computed per
sample on demand from the segment frames; sample positions use a sin/cos recurrence along each
segment; distances come from a local nearest-edge search
(:mod:`contiplan.planners._refine_track`) and the maximum is made exact at the start and the
end of a step.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from contiplan.kinematics.arcfit import fit_arc_kernel
from contiplan.kinematics.curvature import (
    bend_functions_sin_cos_kernel,
    chain_kernel,
    chain_segment_kernel,
)
from contiplan.kinematics.pcc import forward_kinematics_kernel
from contiplan.planners._refine_track import exact_max_kernel, local_nearest_kernel
from contiplan.planners.objective import BEND_LEVER_MM

# Indices of the per-step scalars in the ``state`` array shared by the kernels (``S_EVALS``:
# trial evaluations, a diagnostic).
S_LAMBDA, S_TAU, S_IMPROVED, S_BEST, S_WARM, S_ITER, S_DONE, S_EVALS = range(8)
S_TIP, S_RESTORED, S_EXPLORED, S_FULL, S_ELAPSED = 8, 9, 10, 11, 12
STATE_SIZE = 13

# What :func:`minimax_iteration_kernel` did: stopped (no further iteration can help), rejected
# its step (the iterate is unchanged) or accepted it (the scratch iterate holds the new one).
STOPPED, REJECTED, ACCEPTED = 0, 1, 2

_TIP_OK_MM = 1e-9
_LAMBDA_START, _LAMBDA_MIN, _LAMBDA_MAX = 0.01, 1e-7, 1e8
_ATTEMPTS = 4
# Candidate samples whose softmax weight is below this do not enter the curvature ``B``.
_WEIGHT_FLOOR = 1e-6
# A length this close to a bound (mm) sits on it.
_BOUND_SLACK = 1e-9
# The last segment's length this close to a bound (mm) is held there by the step.
_LAST_BOUND_SLACK = 1e-6
# Samples at least this fraction of the maximum distance enter the minimax step.
_CANDIDATE_FRACTION = 0.5
# Newton steps of the tip restoration after PAHF's update missed Q_k.
_RESTORE_STEPS = 12
# A trial whose last arc misses Q_k by more than this (mm) after the clamp to its limits is
# rejected rather than restored.
_RESTORE_MISS_MM = 1.0
# Newton steps of that restoration (the miss is of second order in the step: it converges fast).
_TRIAL_RESTORE_STEPS = 4
# An explore start whose inner maximum exceeds this many times the main iterations' best is
# not iterated: such starts hardly ever end lower (on the random set this skips half of them
# and loses one win in seven).
_EXPLORE_SCREEN = 2.0


@njit(cache=True)
def inverse_spd_kernel(matrix, out):
    """Inverse of a small symmetric positive definite ``matrix`` (k, k) into ``out`` (k, k).

    One Cholesky factorisation, then a forward and a back substitution per column (LAPACK's
    call overhead dominates at this size). Returns False when the matrix is not positive
    definite.
    """
    k = matrix.shape[0]
    low = np.empty((k, k))
    for i in range(k):
        for j in range(i + 1):
            value = matrix[i, j]
            for p in range(j):
                value -= low[i, p] * low[j, p]
            if i == j:
                if not value > 0.0:
                    return False
                low[i, i] = np.sqrt(value)
            else:
                low[i, j] = value / low[j, j]
    column = np.empty(k)
    for c in range(k):
        for i in range(k):
            value = 1.0 if i == c else 0.0
            for p in range(i):
                value -= low[i, p] * column[p]
            column[i] = value / low[i, i]
        for i in range(k - 1, -1, -1):
            value = column[i]
            for p in range(i + 1, k):
                value -= low[p, i] * column[p]
            column[i] = value / low[i, i]
        for i in range(k):
            out[i, c] = column[i]
    return True


@njit(cache=True)
def inverse3_kernel(a, out):
    """Inverse of a 3x3 matrix into ``out`` by cofactors; returns the determinant."""
    c00 = a[1, 1] * a[2, 2] - a[1, 2] * a[2, 1]
    c01 = a[1, 2] * a[2, 0] - a[1, 0] * a[2, 2]
    c02 = a[1, 0] * a[2, 1] - a[1, 1] * a[2, 0]
    det = a[0, 0] * c00 + a[0, 1] * c01 + a[0, 2] * c02
    if det == 0.0:
        return 0.0
    inv = 1.0 / det
    out[0, 0] = c00 * inv
    out[1, 0] = c01 * inv
    out[2, 0] = c02 * inv
    out[0, 1] = (a[0, 2] * a[2, 1] - a[0, 1] * a[2, 2]) * inv
    out[1, 1] = (a[0, 0] * a[2, 2] - a[0, 2] * a[2, 0]) * inv
    out[2, 1] = (a[0, 1] * a[2, 0] - a[0, 0] * a[2, 1]) * inv
    out[0, 2] = (a[0, 1] * a[1, 2] - a[0, 2] * a[1, 1]) * inv
    out[1, 2] = (a[0, 2] * a[1, 0] - a[0, 0] * a[1, 2]) * inv
    out[2, 2] = (a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0]) * inv
    return det


@njit(cache=True)
def positions_kernel(q, m, world_r, world_o, samples):
    """Backbone samples (n (m-1), 3): per segment at arc fractions ``j/(m-1)``, j = 1..m-1.

    The samples of :func:`~contiplan.kinematics.curvature.backbone_jacobian_kernel` (the last
    row is the tip), from the world frames of :func:`chain_kernel`.
    """
    n = q.shape[0] // 3
    per = m - 1
    for i in range(n):
        length, kx, ky = q[i], q[n + i], q[2 * n + i]
        theta = np.sqrt(kx * kx + ky * ky)
        # sin and cos of j theta / (m - 1) by the angle-addition recurrence (no trig a sample).
        step = theta / per
        cos_step, sin_step = np.cos(step), np.sin(step)
        cos_j, sin_j = 1.0, 0.0
        for j in range(1, m):
            u = j / per
            cos_j, sin_j = cos_j * cos_step - sin_j * sin_step, sin_j * cos_step + cos_j * sin_step
            f, g, _, _ = bend_functions_sin_cos_kernel(u * theta, sin_j, cos_j)
            ul = u * length
            px, py, pz = ul * u * kx * f, ul * u * ky * f, ul * g
            s = i * per + j - 1
            for r in range(3):
                samples[s, r] = (
                    world_o[i, r] + world_r[i, r, 0] * px + world_r[i, r, 1] * py
                    + world_r[i, r, 2] * pz
                )  # fmt: skip


@njit(cache=True)
def sample_jacobian_kernel(q, m, s, local_r, local_p, local_dr, local_dp, world_r, out):
    """Jacobian (3, 3n) of sample ``s`` (numbered as in :func:`positions_kernel`) w.r.t. ``q``.

    Uses the frames and partials of :func:`chain_kernel`; later segments' columns are zero.
    """
    n = q.shape[0] // 3
    per = m - 1
    i = s // per
    u = (s % per + 1) / per
    length, kx, ky = u * q[i], u * q[n + i], u * q[2 * n + i]
    t = np.sqrt(kx * kx + ky * ky)
    f, g, big_f, big_g = bend_functions_sin_cos_kernel(t, np.sin(t), np.cos(t))
    p0, p1, p2 = length * kx * f, length * ky * f, length * g
    # Partials of the sample's local position by (L, kx, ky) (columns of dp).
    d00, d10, d20 = kx * f, ky * f, g
    d01 = length * (f + kx * kx * big_f)
    d11 = length * kx * ky * big_f
    d21 = length * kx * big_g
    d02 = d11
    d12 = length * (f + ky * ky * big_f)
    d22 = length * ky * big_g
    out[:, :] = 0.0
    for r in range(3):
        # Own parameters enter scaled by u (the sample is the arc (uL, u kx, u ky)).
        w0, w1, w2 = u * world_r[i, r, 0], u * world_r[i, r, 1], u * world_r[i, r, 2]
        out[r, i] = w0 * d00 + w1 * d10 + w2 * d20
        out[r, n + i] = w0 * d01 + w1 * d11 + w2 * d21
        out[r, 2 * n + i] = w0 * d02 + w1 * d12 + w2 * d22
    # Earlier segments: w is the sample in the frame at the end of segment jj.
    w0, w1, w2 = p0, p1, p2
    for jj in range(i - 1, -1, -1):
        for a in range(3):
            v0 = (local_dp[jj, 0, a] + local_dr[jj, 0, 0, a] * w0 + local_dr[jj, 0, 1, a] * w1
                  + local_dr[jj, 0, 2, a] * w2)  # fmt: skip
            v1 = (local_dp[jj, 1, a] + local_dr[jj, 1, 0, a] * w0 + local_dr[jj, 1, 1, a] * w1
                  + local_dr[jj, 1, 2, a] * w2)  # fmt: skip
            v2 = (local_dp[jj, 2, a] + local_dr[jj, 2, 0, a] * w0 + local_dr[jj, 2, 1, a] * w1
                  + local_dr[jj, 2, 2, a] * w2)  # fmt: skip
            for r in range(3):
                out[r, a * n + jj] = (
                    world_r[jj, r, 0] * v0 + world_r[jj, r, 1] * v1 + world_r[jj, r, 2] * v2
                )
        lr = local_r[jj]
        n0 = local_p[jj, 0] + lr[0, 0] * w0 + lr[0, 1] * w1 + lr[0, 2] * w2
        n1 = local_p[jj, 1] + lr[1, 0] * w0 + lr[1, 1] * w1 + lr[1, 2] * w2
        n2 = local_p[jj, 2] + lr[2, 0] * w0 + lr[2, 1] * w1 + lr[2, 2] * w2
        w0, w1, w2 = n0, n1, n2


@njit(cache=True)
def reduced_to_config_kernel(x, config, length_min, length_max, theta_max):
    """Clamp ``x`` (3(n-1),) to the limits in place and write it into ``config`` (3n,).

    Lengths are clipped to their range and a bending vector longer than ``theta_max`` is scaled
    back onto it. phi is kept where a segment is straight (it is undefined there).
    """
    n = config.shape[0] // 3
    k = n - 1
    for i in range(k):
        length = min(max(x[i], length_min[i]), length_max[i])
        x[i] = length
        kx, ky = x[k + i], x[2 * k + i]
        theta = np.sqrt(kx * kx + ky * ky)
        if theta > theta_max[i]:
            scale = theta_max[i] / theta
            kx *= scale
            ky *= scale
            x[k + i] = kx
            x[2 * k + i] = ky
            theta = theta_max[i]
        config[i] = length
        if theta > 1e-12:
            config[n + i] = np.arctan2(ky, kx)
        config[2 * n + i] = theta


@njit(cache=True)
def config_to_reduced_kernel(config, x):
    """``x`` (3(n-1),) of the first n-1 segments of ``config`` (3n,)."""
    n = config.shape[0] // 3
    k = n - 1
    for i in range(k):
        x[i] = config[i]
        x[k + i] = config[2 * n + i] * np.cos(config[n + i])
        x[2 * k + i] = config[2 * n + i] * np.sin(config[n + i])


@njit(cache=True)
def config_to_curvature_kernel(config, q):
    """``q = [L.., kx.., ky..]`` (3n,) of ``config`` (3n,)."""
    n = config.shape[0] // 3
    for i in range(n):
        q[i] = config[i]
        q[n + i] = config[2 * n + i] * np.cos(config[n + i])
        q[2 * n + i] = config[2 * n + i] * np.sin(config[n + i])


@njit(cache=True)
def smooth_max_kernel(d, tau, weights):
    """Log-sum-exp maximum of ``d`` (S,) at ``tau`` (mm); softmax weights into ``weights``."""
    top = d.max()
    total = 0.0
    for s in range(d.shape[0]):
        weights[s] = np.exp((d[s] - top) / tau)
        total += weights[s]
    for s in range(d.shape[0]):
        weights[s] /= total
    return top + tau * np.log(total)


def make_state(n, m):
    """Work arrays of one iterate for an n-segment robot, m samples a segment (a tuple).

    ``(x, config, q, local_r, local_p, local_dr, local_dp, world_r, world_o, samples, dist2,
    residuals, hints)``; ``hints`` (S,) int64, everything else float.
    """
    total = n * (m - 1)
    return (
        np.zeros(3 * (n - 1)), np.zeros(3 * n), np.zeros(3 * n), np.zeros((n, 3, 3)),
        np.zeros((n, 3)), np.zeros((n, 3, 3, 3)), np.zeros((n, 3, 3)), np.zeros((n + 1, 3, 3)),
        np.zeros((n + 1, 3)), np.zeros((total, 3)), np.zeros(total), np.zeros((total, 3)),
        np.zeros(total, dtype=np.int64),
    )  # fmt: skip


make_state_kernel = njit(cache=True)(make_state)


@njit(cache=True)
def copy_state_kernel(source, target):
    """Copy one iterate's work arrays (see :func:`make_state`) into another's."""
    target[0][:] = source[0]
    target[1][:] = source[1]
    target[2][:] = source[2]
    target[3][:] = source[3]
    target[4][:] = source[4]
    target[5][:] = source[5]
    target[6][:] = source[6]
    target[7][:] = source[7]
    target[8][:] = source[8]
    target[9][:] = source[9]
    target[10][:] = source[10]
    target[11][:] = source[11]
    target[12][:] = source[12]


@njit(cache=True)
def restore_tip_kernel(q, config, target, length_min, length_max, theta_max, m, local_r,
                       local_p, local_dr, local_dp, world_r, world_o, steps):  # fmt: skip
    """Put the tip on ``target`` from ``q`` (3n,) when a limit kept PAHF's update off it.

    Minimum-norm Newton steps on the tip position over all of ``q`` with the lengths that sit
    on a bound held there, clamped to the limits after each step. On success ``q``, ``config``
    (3n,) and the frames (of :func:`chain_kernel`) hold the result. Returns whether the tip is
    within 1e-9 mm of ``target``.
    """
    n = q.shape[0] // 3
    total = n * (m - 1)
    rows = np.empty((3, 3 * n))
    gram = np.empty((3, 3))
    inverse = np.empty((3, 3))
    free = np.empty(3 * n, dtype=np.bool_)
    chain_kernel(q, local_r, local_p, local_dr, local_dp, world_r, world_o)
    for _ in range(steps):
        rx = world_o[n, 0] - target[0]
        ry = world_o[n, 1] - target[1]
        rz = world_o[n, 2] - target[2]
        if np.sqrt(rx * rx + ry * ry + rz * rz) <= _TIP_OK_MM:
            for i in range(n):
                theta = np.sqrt(q[n + i] ** 2 + q[2 * n + i] ** 2)
                config[i] = q[i]
                if theta > 1e-12:
                    config[n + i] = np.arctan2(q[2 * n + i], q[n + i])
                config[2 * n + i] = theta
            return True
        sample_jacobian_kernel(q, m, total - 1, local_r, local_p, local_dr, local_dp, world_r,
                               rows)  # fmt: skip
        for c in range(3 * n):
            free[c] = True
        for i in range(n):
            free[i] = length_min[i] + _BOUND_SLACK < q[i] < length_max[i] - _BOUND_SLACK
        gram[:, :] = 0.0
        for c in range(3 * n):
            if free[c]:
                for a in range(3):
                    for b in range(3):
                        gram[a, b] += rows[a, c] * rows[b, c]
        if not abs(inverse3_kernel(gram, inverse)) > 1e-18:
            return False
        la = inverse[0, 0] * rx + inverse[0, 1] * ry + inverse[0, 2] * rz
        lb = inverse[1, 0] * rx + inverse[1, 1] * ry + inverse[1, 2] * rz
        lc = inverse[2, 0] * rx + inverse[2, 1] * ry + inverse[2, 2] * rz
        for c in range(3 * n):
            if free[c]:
                q[c] -= rows[0, c] * la + rows[1, c] * lb + rows[2, c] * lc
        for i in range(n):
            q[i] = min(max(q[i], length_min[i]), length_max[i])
            theta = np.sqrt(q[n + i] ** 2 + q[2 * n + i] ** 2)
            if theta > theta_max[i]:
                q[n + i] *= theta_max[i] / theta
                q[2 * n + i] *= theta_max[i] / theta
        chain_kernel(q, local_r, local_p, local_dr, local_dp, world_r, world_o)
    return False


@njit(cache=True)
def evaluate_kernel(it, target, length_min, length_max, theta_max, m, vertices, count):
    """Set the iterate ``it`` to its ``x`` (clamped): tip arc, frames, samples, local distances.

    Returns False (the rest of the iterate is then stale) when the tip arc breaks a limit.
    """
    x, config, q, lr, lp, ldr, ldp, wr, wo, samples, dist2, residuals, hints = it
    reduced_to_config_kernel(x, config, length_min, length_max, theta_max)
    n = config.shape[0] // 3
    k = n - 1
    wr[0, :, :] = 0.0
    wo[0, :] = 0.0
    for r in range(3):
        wr[0, r, r] = 1.0
    for i in range(k):
        q[i], q[n + i], q[2 * n + i] = x[i], x[k + i], x[2 * k + i]
        chain_segment_kernel(q, i, lr, lp, ldr, ldp, wr, wo)
    # The last segment: the arc from the end frame of the others to Q_k, clamped to its limits.
    length, phi, theta = fit_arc_kernel(wr[k], wo[k], target, config[n + k])
    clamped = theta > theta_max[k] or not length_min[k] <= length <= length_max[k]
    theta = min(theta, theta_max[k])
    length = min(max(length, length_min[k]), length_max[k])
    config[k], config[n + k], config[2 * n + k] = length, phi, theta
    q[k], q[n + k], q[2 * n + k] = length, theta * np.cos(phi), theta * np.sin(phi)
    chain_segment_kernel(q, k, lr, lp, ldr, ldp, wr, wo)
    if clamped:
        miss = np.sqrt((wo[n, 0] - target[0]) ** 2 + (wo[n, 1] - target[1]) ** 2
                       + (wo[n, 2] - target[2]) ** 2)  # fmt: skip
        if miss > _TIP_OK_MM:
            # The last arc was clamped to a limit (it sits there, the step kept it there to
            # first order): hold it and move the tip back onto Q_k with the other coordinates.
            if miss > _RESTORE_MISS_MM or not restore_tip_kernel(
                q, config, target, length_min, length_max, theta_max, m, lr, lp, ldr, ldp, wr,
                wo, _TRIAL_RESTORE_STEPS,
            ):  # fmt: skip
                return False
            config_to_reduced_kernel(config, x)
            config_to_curvature_kernel(config, q)
            chain_kernel(q, lr, lp, ldr, ldp, wr, wo)
    positions_kernel(q, m, wr, wo, samples)
    local_nearest_kernel(samples, vertices, count, hints, dist2, residuals)
    return True


@njit(cache=True)
def refine_begin_kernel(it, target, length_min, length_max, theta_max, m, vertices, count,
                        centers, radii, tau_frac, tau_min, state):  # fmt: skip
    """Start a refine at the warm start held in ``it[1]`` (config): exact ``d_k``, state.

    When a limit kept the warm start's tip off ``Q_k``, it is first replaced by the result of
    :func:`restore_tip_kernel` (``state[S_RESTORED]`` = 1). Returns the (new) warm start's exact
    ``d_k`` (mm). ``state[S_DONE]`` is set when there is nothing to refine (one segment, or the
    tip could not be put on ``Q_k``).
    """
    x, config, q, lr, lp, ldr, ldp, wr, wo, samples, dist2, residuals, hints = it
    n = config.shape[0] // 3
    config_to_curvature_kernel(config, q)
    chain_kernel(q, lr, lp, ldr, ldp, wr, wo)
    tip_off = 0.0
    for r in range(3):
        tip_off += (wo[n, r] - target[r]) ** 2
    restored = False
    if np.sqrt(tip_off) > 1e-6:
        # A limit kept PAHF off Q_k: start from the nearest configuration that reaches it.
        restored = restore_tip_kernel(q, config, target, length_min, length_max, theta_max, m,
                                      lr, lp, ldr, ldp, wr, wo, _RESTORE_STEPS)  # fmt: skip
        if not restored:
            config_to_curvature_kernel(config, q)
            chain_kernel(q, lr, lp, ldr, ldp, wr, wo)
    positions_kernel(q, m, wr, wo, samples)
    local_nearest_kernel(samples, vertices, count, hints, dist2, residuals)
    warm = np.sqrt(exact_max_kernel(samples, vertices, count, centers, radii, hints, dist2,
                                    residuals))  # fmt: skip
    state[:] = 0.0
    state[S_WARM] = warm
    state[S_BEST] = warm
    state[S_LAMBDA] = _LAMBDA_START
    tau = max(tau_frac * warm, tau_min)
    state[S_TAU] = tau
    state[S_RESTORED] = 1.0 if restored else 0.0
    if n < 2 or (np.sqrt(tip_off) > 1e-6 and not restored):
        state[S_DONE] = 1.0
        return warm
    config_to_reduced_kernel(config, x)
    return warm


@njit(cache=True)
def solve_dense_kernel(matrix, rhs, size, out):
    """Solve ``matrix[:size, :size] @ out[:size] = rhs[:size]`` by Gaussian elimination with
    partial pivoting (``matrix`` and ``rhs`` are overwritten). Returns False when singular."""
    for c in range(size):
        pivot = c
        for r in range(c + 1, size):
            if abs(matrix[r, c]) > abs(matrix[pivot, c]):
                pivot = r
        if not abs(matrix[pivot, c]) > 1e-300:
            return False
        if pivot != c:
            for j in range(c, size):
                matrix[c, j], matrix[pivot, j] = matrix[pivot, j], matrix[c, j]
            rhs[c], rhs[pivot] = rhs[pivot], rhs[c]
        for r in range(c + 1, size):
            factor = matrix[r, c] / matrix[c, c]
            if factor != 0.0:
                for j in range(c + 1, size):
                    matrix[r, j] -= factor * matrix[c, j]
                rhs[r] -= factor * rhs[c]
    for r in range(size - 1, -1, -1):
        value = rhs[r]
        for j in range(r + 1, size):
            value -= matrix[r, j] * out[j]
        out[r] = value / matrix[r, r]
    return True


@njit(cache=True)
def simplex_qp_kernel(quad, lin, count, weights):
    """Minimise ``0.5 w^T quad w - lin^T w`` over the simplex (w >= 0, sum w = 1), exactly.

    ``quad`` (K, K) symmetric positive semi-definite, ``lin`` (K,); only the first ``count``
    entries are used. Primal active-set method started at the vertex of the largest ``lin``
    (a tiny ridge makes the solution unique); ``weights`` (K,) gets the minimiser.
    """
    trace = 0.0
    for j in range(count):
        trace += quad[j, j]
    ridge = 1e-12 * trace / max(count, 1) + 1e-300
    support = np.zeros(count, dtype=np.bool_)
    index = np.empty(count, dtype=np.int64)
    kkt = np.empty((count + 1, count + 1))
    rhs = np.empty(count + 1)
    solution = np.empty(count + 1)
    first = 0
    for j in range(count):
        weights[j] = 0.0
        if lin[j] > lin[first]:
            first = j
    support[first] = True
    weights[first] = 1.0
    for _ in range(4 * count + 8):
        size = 0
        for j in range(count):
            if support[j]:
                index[size] = j
                size += 1
        # Stationarity on the support: quad_SS w_S + nu 1 = lin_S, sum w_S = 1.
        for a in range(size):
            for b in range(size):
                kkt[a, b] = quad[index[a], index[b]]
            kkt[a, a] += ridge
            kkt[a, size] = 1.0
            kkt[size, a] = 1.0
            rhs[a] = lin[index[a]]
        kkt[size, size] = 0.0
        rhs[size] = 1.0
        if not solve_dense_kernel(kkt, rhs, size + 1, solution):
            break
        feasible = True
        for a in range(size):
            if solution[a] < 0.0:
                feasible = False
        if feasible:
            for a in range(size):
                weights[index[a]] = solution[a]
            nu = solution[size]
            # The multiplier of w_j >= 0 off the support; a negative one enters the support.
            entering = -1
            worst = -1e-12 * (abs(nu) + 1e-300)
            for j in range(count):
                if support[j]:
                    continue
                multiplier = nu - lin[j]
                for b in range(size):
                    multiplier += quad[j, index[b]] * solution[b]
                if multiplier < worst:
                    worst = multiplier
                    entering = j
            if entering < 0:
                return
            support[entering] = True
            continue
        # Move towards the support's solution until a weight reaches zero; drop it.
        alpha = 1.0
        leaving = -1
        for a in range(size):
            j = index[a]
            if solution[a] < 0.0:
                ratio = weights[j] / (weights[j] - solution[a])
                if ratio < alpha:
                    alpha = ratio
                    leaving = j
        for a in range(size):
            j = index[a]
            weights[j] += alpha * (solution[a] - weights[j])
        if leaving >= 0:
            support[leaving] = False
            weights[leaving] = 0.0


@njit(cache=True)
def minimax_step_kernel(gradients, values, count, inverse_map, step, weights):
    """The minimax step ``argmin_s max_j (values_j + gradients_j . s) + 0.5 s^T B s``.

    ``gradients`` (K, p) and ``values`` (K,) (first ``count`` rows used), ``inverse_map``
    (p, p) = B^-1 (or B^-1 restricted to a subspace). Solved through its dual, a QP on the
    simplex (:func:`simplex_qp_kernel`): ``s = -B^-1 G^T w``. ``step`` (p,) gets ``s``,
    ``weights`` (K,) the dual weights (the samples' share of the active set).
    """
    p = step.shape[0]
    mapped = np.empty((count, p))
    for j in range(count):
        for a in range(p):
            value = 0.0
            for b in range(p):
                value += inverse_map[a, b] * gradients[j, b]
            mapped[j, a] = value
    quad = np.empty((count, count))
    for i in range(count):
        for j in range(i, count):
            value = 0.0
            for a in range(p):
                value += gradients[i, a] * mapped[j, a]
            quad[i, j] = value
            quad[j, i] = value
    simplex_qp_kernel(quad, values, count, weights)
    for a in range(p):
        value = 0.0
        for j in range(count):
            value -= weights[j] * mapped[j, a]
        step[a] = value


@njit(cache=True)
def minimax_iteration_kernel(it, trial, best_x, target, length_min, length_max, theta_max, m,
                             vertices, count, tau_min, tau_frac, state):  # fmt: skip
    """One damped SQP iteration on the maximum of the sample distances from iterate ``it``.

    ``trial`` is scratch of the same shape. Returns :data:`ACCEPTED` when ``trial`` holds the
    new iterate (the caller swaps the two, which saves a copy), :data:`REJECTED` when ``it`` is
    unchanged, :data:`STOPPED` when no further iteration can help.
    """
    if state[S_DONE] != 0.0:
        return STOPPED
    x, config, q, lr, lp, ldr, ldp, wr, _, samples, dist2, residuals, hints = it
    n = config.shape[0] // 3
    k = n - 1
    nv = 3 * k
    nq = 3 * n
    total = samples.shape[0]
    tau = state[S_TAU]
    rows = np.empty((3, nq))
    sample_jacobian_kernel(q, m, total - 1, lr, lp, ldr, ldp, wr, rows)
    a_mat = np.empty((3, 3))
    b_mat = np.empty((3, nv))
    for r in range(3):
        for a in range(3):
            a_mat[r, a] = rows[r, a * n + k]
        for j in range(nv):
            b_mat[r, j] = rows[r, (j // k) * n + (j % k)]
    a_inv = np.empty((3, 3))
    if not abs(inverse3_kernel(a_mat, a_inv)) > 1e-12:
        state[S_DONE] = 1.0
        return STOPPED
    tip_map = np.empty((3, nv))
    for r in range(3):
        for j in range(nv):
            tip_map[r, j] = -(a_inv[r, 0] * b_mat[0, j] + a_inv[r, 1] * b_mat[1, j]
                              + a_inv[r, 2] * b_mat[2, j])  # fmt: skip
    d = np.sqrt(dist2)
    top = d.max()
    weights = np.empty(total)
    smooth_max_kernel(d, tau, weights)
    gbar = np.zeros(nv)
    hess = np.zeros((nv, nv))
    grads = np.empty((total, nv))
    values = np.empty(total)
    reduced = np.empty((3, nv))
    projected = np.empty((3, nv))
    # Candidates: the local maxima of the distance along the body and their neighbours, among
    # the samples within a fraction of the maximum (the others cannot overtake it in a step).
    peak = np.zeros(total, dtype=np.bool_)
    for s in range(total - 1):
        if d[s] >= _CANDIDATE_FRACTION * top and (s == 0 or d[s] >= d[s - 1]) and d[s] >= d[s + 1]:
            peak[s] = True
            if s > 0:
                peak[s - 1] = True
            peak[s + 1] = True
    cand = 0
    for s in range(total - 1):
        if d[s] < 1e-9 or not peak[s]:
            continue
        sample_jacobian_kernel(q, m, s, lr, lp, ldr, ldp, wr, rows)
        for r in range(3):
            for j in range(nv):
                value = rows[r, (j // k) * n + (j % k)]
                for a in range(3):
                    value += rows[r, a * n + k] * tip_map[a, j]
                reduced[r, j] = value
        ux, uy, uz = residuals[s, 0] / d[s], residuals[s, 1] / d[s], residuals[s, 2] / d[s]
        for j in range(nv):
            grads[cand, j] = ux * reduced[0, j] + uy * reduced[1, j] + uz * reduced[2, j]
            gbar[j] += weights[s] * grads[cand, j]
        values[cand] = d[s]
        cand += 1
        if weights[s] < _WEIGHT_FLOOR:
            continue
        e = hints[s]
        ex = vertices[e + 1, 0] - vertices[e, 0]
        ey = vertices[e + 1, 1] - vertices[e, 1]
        ez = vertices[e + 1, 2] - vertices[e, 2]
        norm_e = np.sqrt(ex * ex + ey * ey + ez * ez)
        use_edge = False
        if norm_e > 0.0:
            ex, ey, ez = ex / norm_e, ey / norm_e, ez / norm_e
            use_edge = abs(ex * ux + ey * uy + ez * uz) < 1e-6
        if not use_edge:
            ex, ey, ez = 0.0, 0.0, 0.0
        for j in range(nv):
            cu = ux * reduced[0, j] + uy * reduced[1, j] + uz * reduced[2, j]
            ce = ex * reduced[0, j] + ey * reduced[1, j] + ez * reduced[2, j]
            projected[0, j] = reduced[0, j] - ux * cu - ex * ce
            projected[1, j] = reduced[1, j] - uy * cu - ey * ce
            projected[2, j] = reduced[2, j] - uz * cu - ez * ce
        scale = weights[s] / d[s]
        for i in range(nv):
            for j in range(i, nv):
                hess[i, j] += scale * (
                    reduced[0, i] * projected[0, j]
                    + reduced[1, i] * projected[1, j]
                    + reduced[2, i] * projected[2, j]
                )
    if cand == 0:
        state[S_DONE] = 1.0
        return STOPPED
    for i in range(nv):
        for j in range(i + 1, nv):
            hess[j, i] = hess[i, j]
    floor = 1e-9
    for j in range(nv):
        floor = max(floor, 1e-9 * hess[j, j])
    # Active set: a length on its bound that the descent direction pushes out stays there.
    free = np.empty(nv, dtype=np.int64)
    nf = 0
    for j in range(nv):
        if j < k and (
            (x[j] <= length_min[j] + _BOUND_SLACK and gbar[j] > 0.0)
            or (x[j] >= length_max[j] - _BOUND_SLACK and gbar[j] < 0.0)
        ):
            continue
        free[nf] = j
        nf += 1
    if nf == 0:
        state[S_DONE] = 1.0
        return STOPPED
    gfree = np.empty((cand, nf))
    for c in range(cand):
        for a in range(nf):
            gfree[c, a] = grads[c, free[a]]
    last_length = config[k]
    at_min = last_length <= length_min[k] + _LAST_BOUND_SLACK
    at_max = last_length >= length_max[k] - _LAST_BOUND_SLACK
    normal = np.empty(nf)
    for a in range(nf):
        normal[a] = tip_map[0, free[a]]
    lam = state[S_LAMBDA]
    system = np.empty((nf, nf))
    inverse = np.empty((nf, nf))
    bent = np.empty(nf)
    step = np.empty(nf)
    dual = np.empty(cand)
    accepted = False
    trial_x, trial_config = trial[0], trial[1]
    trial_dist2, trial_hints = trial[10], trial[12]
    for _ in range(_ATTEMPTS):
        for a in range(nf):
            for b in range(nf):
                system[a, b] = hess[free[a], free[b]]
            # Levenberg-Marquardt in the body's displacement.
            system[a, a] += lam * (1.0 if free[a] < k else BEND_LEVER_MM**2) + floor
        if not inverse_spd_kernel(system, inverse):
            lam = min(lam * 8.0, _LAMBDA_MAX)
            continue
        minimax_step_kernel(gfree, values, cand, inverse, step, dual)
        if at_min or at_max:
            outward = 0.0
            for a in range(nf):
                outward += normal[a] * step[a]
            if (at_min and outward < 0.0) or (at_max and outward > 0.0):
                # Hold the last length: B^-1 restricted to dL_n = 0.
                across = 0.0
                for a in range(nf):
                    value = 0.0
                    for b in range(nf):
                        value += inverse[a, b] * normal[b]
                    bent[a] = value
                    across += normal[a] * value
                if across > 0.0:
                    for a in range(nf):
                        for b in range(nf):
                            inverse[a, b] -= bent[a] * bent[b] / across
                    minimax_step_kernel(gfree, values, cand, inverse, step, dual)
        trial_x[:] = x
        for a in range(nf):
            trial_x[free[a]] += step[a]
        trial_config[:] = config
        trial_hints[:] = hints
        state[S_EVALS] += 1.0
        if (
            evaluate_kernel(trial, target, length_min, length_max, theta_max, m, vertices, count)
            and np.sqrt(trial_dist2.max()) < top
        ):
            accepted = True
            break
        lam = min(lam * 8.0, _LAMBDA_MAX)
    state[S_ITER] += 1.0
    if not accepted:
        state[S_LAMBDA] = lam
        state[S_TAU] = max(tau * 0.5, tau_min)
        if lam >= _LAMBDA_MAX:
            state[S_DONE] = 1.0
        return STOPPED if state[S_DONE] != 0.0 else REJECTED
    state[S_LAMBDA] = max(lam / 4.0, _LAMBDA_MIN)
    top = np.sqrt(trial_dist2.max())
    if top < state[S_BEST]:
        state[S_BEST] = top
        state[S_IMPROVED] = 1.0
        best_x[:] = trial_x
    state[S_TAU] = min(tau, max(tau_frac * top, tau_min))
    return ACCEPTED


@njit(cache=True)
def iterate_kernel(it, trial, best_x, target, length_min, length_max, theta_max, m, vertices,
                   count, tau_min, tau_frac, state, iterations):  # fmt: skip
    """Up to ``iterations`` of :func:`minimax_iteration_kernel`; returns ``(it, trial)``, the
    current iterate and the scratch (swapped on each accepted step)."""
    for _ in range(iterations):
        status = minimax_iteration_kernel(it, trial, best_x, target, length_min, length_max,
                                          theta_max, m, vertices, count, tau_min, tau_frac,
                                          state)  # fmt: skip
        if status == ACCEPTED:
            it, trial = trial, it
        elif status == STOPPED:
            break
    return it, trial


@njit(cache=True)
def refine_finish_kernel(it, warm_config, warm_hints, best_x, target, length_min, length_max,
                         theta_max, m, vertices, count, centers, radii, state):  # fmt: skip
    """Leave in ``it[1]`` (config) the best iterate if its exact ``d_k`` beats the warm start's,
    else the warm start; returns the exact ``d_k`` (mm) of what it holds on exit."""
    x, config = it[0], it[1]
    samples, dist2, residuals, hints = it[9], it[10], it[11], it[12]
    warm = state[S_WARM]
    if state[S_IMPROVED] != 0.0:
        # After the fine iterations ``it`` already holds the best iterate (they only accept
        # descent).
        if state[S_FULL] == 0.0:
            config[:] = warm_config
            x[:] = best_x
        if state[S_FULL] != 0.0 or evaluate_kernel(it, target, length_min, length_max,
                                                   theta_max, m, vertices, count):  # fmt: skip
            refined = np.sqrt(exact_max_kernel(samples, vertices, count, centers, radii, hints,
                                               dist2, residuals))  # fmt: skip
            if refined < warm:
                return refined
    config[:] = warm_config
    hints[:] = warm_hints
    return warm


@njit(cache=True)
def previous_start_kernel(previous, index, advance, trial, it, best_x, state, target, length_min,
                          length_max, theta_max, m_inner, vertices, count):  # fmt: skip
    """Try the previous shape as the iterations' start, its last arc refitted to ``Q_k``.

    ``index`` >= 0 lengthens reduced coordinate ``index`` by ``advance`` mm first (a growth
    start). The trial replaces ``it`` (and ``best_x``) when its inner maximum beats the best.
    """
    trial[1][:] = previous
    trial[12][:] = it[12]
    config_to_reduced_kernel(previous, trial[0])
    if index >= 0:
        trial[0][index] += advance
    if evaluate_kernel(trial, target, length_min, length_max, theta_max, m_inner, vertices,
                       count):  # fmt: skip
        top = np.sqrt(trial[10].max())
        if top < state[S_BEST]:
            state[S_BEST] = top
            state[S_IMPROVED] = 1.0
            best_x[:] = trial[0]
            copy_state_kernel(trial, it)


@njit(cache=True)
def explore_direction_count(n):
    """Length directions of the explore starts of an n-segment robot
    (:func:`explore_move_kernel`): each of the first n-1 lengths up and down, and each pair of
    them traded one for the other both ways."""
    k = n - 1
    return 2 * k + k * (k - 1)


@njit(cache=True)
def explore_move_kernel(x, direction, fraction, length_min, length_max):
    """Move the lengths of ``x`` (3(n-1),) along explore direction ``direction``.

    ``2 i`` and ``2 i + 1`` move length ``i`` (of the first n-1) up or down by ``fraction`` of
    its range; then, for each pair ``i < j`` in turn, two directions lengthen ``i`` and shorten
    ``j`` by ``fraction`` of the smaller range, or the reverse.
    """
    k = x.shape[0] // 3
    if direction < 2 * k:
        first, second = direction // 2, -1
        sign = 1.0 if direction % 2 == 0 else -1.0
        delta = fraction * (length_max[first] - length_min[first])
    else:
        pair = (direction - 2 * k) // 2
        sign = 1.0 if (direction - 2 * k) % 2 == 0 else -1.0
        first = 0
        while pair >= k - 1 - first:
            pair -= k - 1 - first
            first += 1
        second = first + 1 + pair
        delta = fraction * min(length_max[first] - length_min[first],
                               length_max[second] - length_min[second])  # fmt: skip
    x[first] += sign * delta
    if second >= 0:
        x[second] -= sign * delta


@njit(cache=True)
def explore_setup_kernel(previous, schedule, starts, fraction, it, target, length_min,
                         length_max, theta_max, m_inner, vertices, count, tau_frac, tau_min,
                         state):  # fmt: skip
    """The explore start: the best of ``starts`` moves of the previous shape's lengths.

    Move ``schedule + j`` (j < ``starts``) of the cycle of ``2 D`` moves (``D`` =
    :func:`explore_direction_count`) is direction ``t mod D`` (:func:`explore_move_kernel`) at
    ``fraction`` for ``t < D`` and twice it after. The last arc is refitted to ``Q_k``, so the
    last segment takes up the difference. The local search of the iterations rarely leaves a
    basin of ``d_k``; where the optimum moves to another one (growth passed from one segment to
    another), such a start finds it. The start with the lowest inner maximum is kept, if that
    is within :data:`_EXPLORE_SCREEN` times the iterations' best so far.

    Returns ``(other, other_best_x, other_state, ready)``: its iterate (``it``'s shape), best
    ``x`` and state for :func:`minimax_iteration_kernel`, and whether it can be iterated.
    """
    n = previous.shape[0] // 3
    k = n - 1
    directions = explore_direction_count(n)
    other = make_state_kernel(n, m_inner)
    probe = make_state_kernel(n, m_inner)
    other_state = np.zeros(STATE_SIZE)
    best = _EXPLORE_SCREEN * state[S_BEST]
    ready = False
    for j in range(starts):
        t = (schedule + j) % (2 * directions)
        x = probe[0]
        probe[1][:] = previous
        probe[12][:] = it[12]
        config_to_reduced_kernel(previous, x)
        explore_move_kernel(x, t % directions, fraction if t < directions else 2.0 * fraction,
                            length_min, length_max)  # fmt: skip
        if not evaluate_kernel(probe, target, length_min, length_max, theta_max, m_inner,
                               vertices, count):  # fmt: skip
            continue
        moved = 0.0
        for i in range(k):
            moved = max(moved, abs(x[i] - previous[i]))
        top = np.sqrt(probe[10].max())
        if moved > _BOUND_SLACK and top < best:
            best = top
            ready = True
            other, probe = probe, other
    if ready:
        other_state[S_BEST] = best
        other_state[S_LAMBDA] = _LAMBDA_START
        other_state[S_TAU] = max(tau_frac * best, tau_min)
    return other, other[0].copy(), other_state, ready


@njit(cache=True)
def explore_merge_kernel(other, other_best_x, other_state, it, best_x, state):
    """Take the explore start's iterate when its best inner maximum beats the main one's."""
    state[S_ITER] += other_state[S_ITER]
    state[S_EVALS] += other_state[S_EVALS]
    if other_state[S_BEST] < state[S_BEST]:
        copy_state_kernel(other, it)
        best_x[:] = other_best_x
        state[S_BEST] = other_state[S_BEST]
        state[S_IMPROVED] = 1.0
        state[S_EXPLORED] = 1.0


@njit(cache=True)
def refine_setup_kernel(config, previous, target, length_min, length_max, theta_max, m,
                        m_inner, vertices, count, centers, radii, hints, inner_hints, iterations,
                        tau_frac, tau_min, use_previous, growth, state):  # fmt: skip
    """The start of :func:`refine_kernel`: exact ``d_k`` of the warm start and the iterates.

    Starts: the warm start; with ``use_previous`` the previous configuration with its last arc
    refitted to ``Q_k``; with ``growth`` > 0, for each of the first n-1 segments, the previous
    configuration with that segment lengthened by ``growth`` times the tip's last step
    ``|Q_k - Q_{k-1}|`` (last arc refitted). The iterations start from the best on the inner
    samples.

    Returns ``(full, it, trial, warm_config, warm_hints, best_x, ready)``: the full-sample
    iterate (holding the warm start), the inner-sample iterate and its scratch, the warm start
    (restored onto ``Q_k`` if PAHF missed it) and its hints, the best ``x`` so far and whether
    iterations can run.
    """
    n = config.shape[0] // 3
    full = make_state_kernel(n, m)
    full[1][:] = config
    full[12][:] = hints
    refine_begin_kernel(full, target, length_min, length_max, theta_max, m, vertices, count,
                        centers, radii, tau_frac, tau_min, state)  # fmt: skip
    warm_config = full[1].copy()
    warm_hints = full[12].copy()
    best_x = full[0].copy()
    it = make_state_kernel(n, m_inner)
    trial = make_state_kernel(n, m_inner)
    ready = False
    if state[S_DONE] == 0.0 and iterations > 0:
        it[0][:] = full[0]
        it[1][:] = warm_config
        it[12][:] = inner_hints
        if evaluate_kernel(it, target, length_min, length_max, theta_max, m_inner, vertices,
                           count):  # fmt: skip
            state[S_BEST] = np.sqrt(it[10].max())
            ready = True
        if ready and use_previous:
            # Second start: the previous shape with its last arc refitted to Q_k (the body stays
            # where it was); the iterations start from the better of the two.
            previous_start_kernel(previous, -1, 0.0, trial, it, best_x, state, target,
                                  length_min, length_max, theta_max, m_inner, vertices,
                                  count)  # fmt: skip
        if ready and growth > 0.0:
            # Growth starts: the previous shape with one of the first n-1 segments lengthened by
            # ``growth`` times the tip's last step (last arc refitted). The iterations alone
            # rarely move growth from the last segment to another one (the optimum often grows a
            # proximal segment while the others rest on a length bound).
            advance = 0.0
            for r in range(3):
                advance += (vertices[count - 1, r] - vertices[count - 2, r]) ** 2
            advance = growth * np.sqrt(advance)
            for i in range(n - 1):
                if previous[i] >= length_max[i] - _BOUND_SLACK:
                    continue  # clamped back, this start would be the second start
                previous_start_kernel(previous, i, advance, trial, it, best_x, state, target,
                                      length_min, length_max, theta_max, m_inner, vertices,
                                      count)  # fmt: skip
    return full, it, trial, warm_config, warm_hints, best_x, ready


@njit(cache=True)
def refine_fine_kernel(full, warm_config, warm_hints, best_x, target, length_min, length_max,
                       theta_max, m, vertices, count, state):  # fmt: skip
    """Move the best inner iterate into ``full`` (``m`` samples a segment, as the metric) for
    the fine iterations; returns their scratch iterate and whether they can run.

    On few samples the minimax pushes the maximum between them; the fine iterations, on the
    metric's own samples, take the last part of the way.
    """
    n = full[1].shape[0] // 3
    trial = make_state_kernel(n, m)
    full[0][:] = best_x
    full[1][:] = warm_config
    full[12][:] = warm_hints
    if not evaluate_kernel(full, target, length_min, length_max, theta_max, m, vertices, count):
        return trial, False
    state[S_BEST] = np.sqrt(full[10].max())
    best_x[:] = full[0]
    state[S_DONE] = 0.0
    state[S_FULL] = 1.0
    state[S_LAMBDA] = _LAMBDA_START
    return trial, True


@njit(cache=True)
def refine_teardown_kernel(config, target, length_min, length_max, theta_max, m, vertices,
                           count, centers, radii, hints, inner_hints, full, it, warm_config,
                           warm_hints, best_x, ready, joints, frames, state):  # fmt: skip
    """The end of :func:`refine_kernel`: the exact check, the result into ``config``, its joint
    points and frames into ``joints`` (n+1, 3), ``frames`` (n+1, 3, 3); returns ``d_k``."""
    if ready:
        inner_hints[:] = it[12]
    result = refine_finish_kernel(full, warm_config, warm_hints, best_x, target, length_min,
                                  length_max, theta_max, m, vertices, count, centers, radii,
                                  state)  # fmt: skip
    config[:] = full[1]
    hints[:] = full[12]
    forward_kinematics_kernel(config, joints, frames)
    n = config.shape[0] // 3
    tip = 0.0
    for r in range(3):
        tip += (joints[n, r] - target[r]) ** 2
    state[S_TIP] = np.sqrt(tip)
    return result


@njit(cache=True)
def refine_kernel(config, previous, target, length_min, length_max, theta_max, m, m_inner,
                  vertices, count, centers, radii, hints, inner_hints, iterations, tau_frac,
                  tau_min, use_previous, growth, fine_iterations, explore, explore_starts,
                  explore_fraction, explore_iterations, joints, frames, state):  # fmt: skip
    """Refine the warm start ``config`` (3n,) in place with up to ``iterations`` iterations,
    then up to ``fine_iterations`` on the metric's samples.

    ``vertices[:count]`` is ``Gamma_k`` with chunk spheres ``centers``, ``radii``. ``d_k`` is
    measured exactly on ``m`` samples a segment (``hints`` (n (m-1),): their nearest edges, kept
    across steps); the first iterations use ``m_inner`` samples a segment (``inner_hints``
    (n (m_inner-1),)), the fine ones ``m`` (:func:`refine_fine_kernel`). ``joints`` (n+1, 3)
    and ``frames`` (n+1, 3, 3) get the result's forward kinematics, ``state``
    (:data:`STATE_SIZE`,) the per-step scalars (``state[S_TIP]``: tip error, mm).
    ``use_previous`` adds the previous configuration ``previous`` (3n,) with its last arc
    refitted as a start; ``growth`` > 0 adds the growth starts of :func:`refine_setup_kernel`.
    Returns the exact ``d_k`` (mm) of the result, never above the
    warm start's.
    """
    full, it, trial, warm_config, warm_hints, best_x, ready = refine_setup_kernel(
        config, previous, target, length_min, length_max, theta_max, m, m_inner, vertices,
        count, centers, radii, hints, inner_hints, iterations, tau_frac, tau_min, use_previous,
        growth, state)  # fmt: skip
    if ready:
        it, trial = iterate_kernel(it, trial, best_x, target, length_min, length_max, theta_max,
                                   m_inner, vertices, count, tau_min, tau_frac, state,
                                   iterations)  # fmt: skip
        if explore >= 0 and explore_iterations > 0:
            other, other_best_x, other_state, going = explore_setup_kernel(
                previous, explore, explore_starts, explore_fraction, it, target, length_min,
                length_max, theta_max, m_inner, vertices, count, tau_frac, tau_min,
                state)  # fmt: skip
            if going:
                other, trial = iterate_kernel(other, trial, other_best_x, target, length_min,
                                              length_max, theta_max, m_inner, vertices, count,
                                              tau_min, tau_frac, other_state,
                                              explore_iterations)  # fmt: skip
                explore_merge_kernel(other, other_best_x, other_state, it, best_x, state)
        if fine_iterations > 0:
            fine, going = refine_fine_kernel(full, warm_config, warm_hints, best_x, target,
                                             length_min, length_max, theta_max, m, vertices,
                                             count, state)  # fmt: skip
            if going:
                full, fine = iterate_kernel(full, fine, best_x, target, length_min, length_max,
                                            theta_max, m, vertices, count, tau_min, tau_frac,
                                            state, fine_iterations)  # fmt: skip
    return refine_teardown_kernel(config, target, length_min, length_max, theta_max, m,
                                  vertices, count, centers, radii, hints, inner_hints, full, it,
                                  warm_config, warm_hints, best_x, ready, joints, frames,
                                  state)  # fmt: skip
