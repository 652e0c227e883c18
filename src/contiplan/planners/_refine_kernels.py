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

One step is :func:`refine_step_kernel`, with or without a time budget (without one, an infinite
budget: the clock is read but never decides). Records: :class:`Iterate` (one iterate's work
arrays), :class:`Search` (the mutable scalars of one search: damping, temperature, best value),
:class:`Workspace` (everything a step allocates, allocated once by :func:`new_workspace`),
:class:`RefineOptions`, :class:`~contiplan.kinematics.limits.Limits` and
:class:`~contiplan.planners.objective.StepReference` (``Gamma_k``); :class:`RefineWork` holds
them all for the call from Python (one argument: numba unboxes a struct reference faster than
the two dozen arrays it holds, docs/pahf_refine.md).

Speed: only the candidates and the tip need a Jacobian, so Jacobian rows are computed per
sample on demand from the segment frames; sample positions use a sin/cos recurrence along each
segment; distances come from a local nearest-edge search
(:mod:`contiplan.planners._refine_track`) and the maximum is made exact at the start and the
end of a step; no step allocates.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba.core import types
from numba.experimental import structref

from contiplan.kinematics.arcfit import fit_arc_kernel
from contiplan.kinematics.curvature import (
    bend_functions_sin_cos_kernel,
    chain_kernel,
    chain_segment_kernel,
)
from contiplan.kinematics.pcc import forward_kinematics_kernel
from contiplan.paths.polyline import Polyline
from contiplan.planners._clock import monotonic_s
from contiplan.planners._refine_track import exact_max_kernel, local_nearest_kernel, refine_jit
from contiplan.planners.objective import BEND_LEVER_MM, StepReference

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


# --- records ----------------------------------------------------------------------------------


class _Record(types.StructRef):
    """A structref type whose fields keep the types given (literal types widened)."""

    def preprocess_fields(self, fields):
        return tuple((name, types.unliteral(kind)) for name, kind in fields)


@structref.register
class IterateType(_Record):
    """numba type of :class:`Iterate`."""


class Iterate(structref.StructRefProxy):
    """One iterate's work arrays, n segments, m samples a segment (``S = n (m-1)`` samples).

    Attributes:
        x: Reduced coordinates of the first n-1 segments (3(n-1),).
        config: Configuration ``[L.., phi.., theta..]`` (3n,).
        q: Curvature coordinates ``[L.., kx.., ky..]`` (3n,).
        local_r, local_p, local_dr, local_dp: Segment transforms and their partials
            (:func:`~contiplan.kinematics.curvature.chain_kernel`): (n, 3, 3), (n, 3),
            (n, 3, 3, 3), (n, 3, 3).
        world_r, world_o: Frames at the segment bases, then the tip: (n+1, 3, 3), (n+1, 3).
        samples: Backbone samples (S, 3), mm (:func:`positions_kernel`).
        dist2: Their squared distances to ``Gamma_k`` (S,), mm^2.
        residuals: Sample minus its nearest point (S, 3), mm.
        hints: Nearest edge of each sample (S,) int64.
    """


structref.define_proxy(
    Iterate,
    IterateType,
    [
        "x",
        "config",
        "q",
        "local_r",
        "local_p",
        "local_dr",
        "local_dp",
        "world_r",
        "world_o",
        "samples",
        "dist2",
        "residuals",
        "hints",
    ],
)


@structref.register
class MinimaxScratchType(_Record):
    """numba type of :class:`MinimaxScratch`."""


class MinimaxScratch(structref.StructRefProxy):
    """Scratch of :func:`minimax_iteration_kernel` for up to ``S`` samples and ``p = 3(n-1)``
    variables: (3, 3n) ``rows``; (3, 3) ``a_mat``, ``a_inv``; (3, p) ``b_mat``, ``tip_map``,
    ``reduced``, ``projected``; (S,) ``d``, ``weights``, ``values``, ``dual``, ``peak`` (bool);
    (S, p) ``grads``, ``gfree``, ``mapped``; (p,) ``gbar``, ``normal``, ``bent``, ``step``,
    ``free`` (int64); (p, p) ``hess``, ``system``, ``inverse``, ``low``; and the dual QP's
    (S, S) ``quad``, (S,) ``support`` (bool), ``index`` (int64), (S+1, S+1) ``kkt``, (S+1,)
    ``rhs``, ``solution``."""


structref.define_proxy(
    MinimaxScratch,
    MinimaxScratchType,
    [
        "rows",
        "a_mat",
        "a_inv",
        "b_mat",
        "tip_map",
        "reduced",
        "projected",
        "d",
        "weights",
        "values",
        "dual",
        "peak",
        "grads",
        "gfree",
        "mapped",
        "gbar",
        "normal",
        "bent",
        "step",
        "free",
        "hess",
        "system",
        "inverse",
        "low",
        "quad",
        "support",
        "index",
        "kkt",
        "rhs",
        "solution",
    ],
)


class RefineOptions(NamedTuple):
    """The options of one refine step (see :class:`~contiplan.planners.pahf_refine.PAHFRefine`).

    Attributes:
        samples: Samples a segment of the exact ``d_k`` and the fine iterations (m).
        inner_samples: Samples a segment of the main and explore iterations.
        fine_iterations: Iterations on ``samples`` after the others.
        explore_iterations: Iterations of the explore start.
        explore_starts: Explore moves tried a step.
        explore_fraction: Size of an explore move, a fraction of a length range.
        tau_frac: Softmax temperature of the curvature, a fraction of the maximum.
        tau_min: Lowest temperature, mm.
        second_start: Whether the previous shape (last arc refitted) is a start.
        growth: Growth starts' advance, times the tip's last step (0: none).
    """

    samples: int
    inner_samples: int
    fine_iterations: int
    explore_iterations: int
    explore_starts: int
    explore_fraction: float
    tau_frac: float
    tau_min: float
    second_start: bool
    growth: float


class StepReport(NamedTuple):
    """What :func:`refine_step_kernel` did.

    Attributes:
        deviation_mm: Exact ``d_k`` of the result, never above ``warm_deviation_mm``.
        tip_error_mm: ``|P_n - Q_k|`` of the result.
        warm_deviation_mm: Exact ``d_k`` of the warm start (after its restoration onto ``Q_k``).
        iterations: Iterations run (main, explore and fine).
        restored: Whether a limit kept the warm start off ``Q_k`` and it was moved onto it.
        explored: Whether the explore start won.
        elapsed_s: Time the kernel took, s.
    """

    deviation_mm: float
    tip_error_mm: float
    warm_deviation_mm: float
    iterations: int
    restored: bool
    explored: bool
    elapsed_s: float


@structref.register
class SearchType(_Record):
    """numba type of :class:`Search`."""


class Search(structref.StructRefProxy):
    """The mutable state of one search (the main iterations, then the fine ones; the explore
    start's): ``lam`` (damping), ``tau`` (temperature, mm), ``best`` (lowest maximum so far,
    mm) at ``best_x`` (3(n-1),), ``improved`` (whether an iterate beat the start), ``done``
    (no further iteration can help), ``iterations`` and ``evals`` (trial evaluations, a
    diagnostic)."""


structref.define_proxy(
    Search, SearchType, ["lam", "tau", "best", "best_x", "improved", "done", "iterations", "evals"]
)


@structref.register
class WorkspaceType(_Record):
    """numba type of :class:`Workspace`."""


class Workspace(structref.StructRefProxy):
    """Everything a refine step works in, allocated once (:func:`new_workspace`).

    Attributes:
        full, fine: Iterates on the metric's samples (the warm start's and the fine ones').
        it, trial, other, probe: Iterates on the inner samples (main, scratch, explore start).
        warm_config: The warm start (3n,), after its restoration onto ``Q_k``.
        warm_hints: Its samples' nearest edges (n (m-1),) int64.
        main, explore: The searches from the main start and from the explore start.
        scratch: :class:`MinimaxScratch`.
    """


structref.define_proxy(
    Workspace,
    WorkspaceType,
    [
        "full",
        "fine",
        "it",
        "trial",
        "other",
        "probe",
        "warm_config",
        "warm_hints",
        "main",
        "explore",
        "scratch",
    ],
)


@structref.register
class RefineWorkType(_Record):
    """numba type of :class:`RefineWork`."""


class RefineWork(structref.StructRefProxy):
    """What a planner's refine step keeps between steps (built by :func:`new_refine_work`):
    ``limits``, ``options``, ``vertices``, ``centers``, ``radii`` (the storage of ``Gamma_k``,
    :class:`~contiplan.planners._refine_track.GrowingTrack`), ``hints`` and ``inner_hints``
    (the nearest edges of the metric's and the inner samples), ``joints`` (n+1, 3) and
    ``frames`` (n+1, 3, 3) (the planner's, given the result's forward kinematics) and
    ``workspace``."""


structref.define_proxy(
    RefineWork,
    RefineWorkType,
    ["limits", "options", "vertices", "centers", "radii", "hints", "inner_hints", "joints",
     "frames", "workspace"],
)  # fmt: skip


@refine_jit
def new_iterate(n, m):
    """Zeroed :class:`Iterate` for n segments, m samples a segment."""
    total = n * (m - 1)
    return Iterate(
        np.zeros(3 * (n - 1)), np.zeros(3 * n), np.zeros(3 * n), np.zeros((n, 3, 3)),
        np.zeros((n, 3)), np.zeros((n, 3, 3, 3)), np.zeros((n, 3, 3)), np.zeros((n + 1, 3, 3)),
        np.zeros((n + 1, 3)), np.zeros((total, 3)), np.zeros(total), np.zeros((total, 3)),
        np.zeros(total, dtype=np.int64),
    )  # fmt: skip


@refine_jit
def new_minimax_scratch(n, total):
    """:class:`MinimaxScratch` for n segments and up to ``total`` samples."""
    p = 3 * (n - 1)
    return MinimaxScratch(
        np.empty((3, 3 * n)), np.empty((3, 3)), np.empty((3, 3)), np.empty((3, p)),
        np.empty((3, p)), np.empty((3, p)), np.empty((3, p)), np.empty(total), np.empty(total),
        np.empty(total), np.empty(total), np.zeros(total, dtype=np.bool_),
        np.empty((total, p)), np.empty((total, p)), np.empty((total, p)), np.empty(p),
        np.empty(p), np.empty(p), np.empty(p), np.empty(p, dtype=np.int64), np.empty((p, p)),
        np.empty((p, p)), np.empty((p, p)), np.empty((p, p)), np.empty((total, total)),
        np.zeros(total, dtype=np.bool_), np.empty(total, dtype=np.int64),
        np.empty((total + 1, total + 1)), np.empty(total + 1), np.empty(total + 1),
    )  # fmt: skip


@refine_jit
def new_search(n):
    """A :class:`Search` for n segments (reset by :func:`start_search` before use)."""
    return Search(_LAMBDA_START, 0.0, np.inf, np.zeros(3 * (n - 1)), False, False, 0, 0)


@refine_jit
def start_search(search, best, tau):
    """Reset ``search`` to a start whose maximum is ``best`` (mm), at temperature ``tau``."""
    search.lam = _LAMBDA_START
    search.tau = tau
    search.best = best
    search.improved = False
    search.done = False
    search.iterations = 0
    search.evals = 0


@refine_jit
def new_workspace(n, m, m_inner):
    """:class:`Workspace` for n segments, ``m`` and ``m_inner`` samples a segment."""
    return Workspace(
        new_iterate(n, m), new_iterate(n, m), new_iterate(n, m_inner), new_iterate(n, m_inner),
        new_iterate(n, m_inner), new_iterate(n, m_inner), np.zeros(3 * n),
        np.zeros(n * (m - 1), dtype=np.int64), new_search(n), new_search(n),
        new_minimax_scratch(n, n * (max(m, m_inner) - 1)),
    )  # fmt: skip


@refine_jit
def new_refine_work(limits, options, vertices, centers, radii, hints, inner_hints, joints,
                    frames):  # fmt: skip
    """:class:`RefineWork` around a planner's arrays (which it shares, not copies)."""
    n = joints.shape[0] - 1
    workspace = new_workspace(n, options.samples, options.inner_samples)
    return RefineWork(limits, options, vertices, centers, radii, hints, inner_hints, joints,
                      frames, workspace)  # fmt: skip


@refine_jit
def copy_iterate_kernel(source, target):
    """Copy one :class:`Iterate` into another of the same sizes."""
    target.x[:] = source.x
    target.config[:] = source.config
    target.q[:] = source.q
    target.local_r[:] = source.local_r
    target.local_p[:] = source.local_p
    target.local_dr[:] = source.local_dr
    target.local_dp[:] = source.local_dp
    target.world_r[:] = source.world_r
    target.world_o[:] = source.world_o
    target.samples[:] = source.samples
    target.dist2[:] = source.dist2
    target.residuals[:] = source.residuals
    target.hints[:] = source.hints


# --- small dense algebra ----------------------------------------------------------------------


@refine_jit
def inverse_spd_kernel(matrix, size, out, low):
    """Inverse of a small symmetric positive definite ``matrix[:size, :size]`` into
    ``out[:size, :size]``; ``low`` (at least (size, size)) is scratch.

    One Cholesky factorisation, then a forward and a back substitution per column (LAPACK's
    call overhead dominates at this size). Returns False when the matrix is not positive
    definite.
    """
    k = size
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
    for c in range(k):
        for i in range(k):
            value = 1.0 if i == c else 0.0
            for p in range(i):
                value -= low[i, p] * out[p, c]
            out[i, c] = value / low[i, i]
        for i in range(k - 1, -1, -1):
            value = out[i, c]
            for p in range(i + 1, k):
                value -= low[p, i] * out[p, c]
            out[i, c] = value / low[i, i]
    return True


@refine_jit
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


@refine_jit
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


@refine_jit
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


@refine_jit
def sample_jacobian_kernel(it, m, s, out):
    """Jacobian (3, 3n) of sample ``s`` (numbered as in :func:`positions_kernel`) of iterate
    ``it`` w.r.t. its ``q``, from its frames and partials; later segments' columns are zero."""
    q, local_r, local_p, local_dr, local_dp = it.q, it.local_r, it.local_p, it.local_dr, it.local_dp
    world_r = it.world_r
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


@refine_jit
def chain_iterate_kernel(it):
    """Frames and partials of iterate ``it`` from its ``q`` (:func:`chain_kernel`)."""
    chain_kernel(it.q, it.local_r, it.local_p, it.local_dr, it.local_dp, it.world_r, it.world_o)


@refine_jit
def reduced_to_config_kernel(x, config, limits):
    """Clamp ``x`` (3(n-1),) to the ``limits`` in place and write it into ``config`` (3n,).

    Lengths are clipped to their range and a bending vector longer than ``theta_max`` is scaled
    back onto it. phi is kept where a segment is straight (it is undefined there).
    """
    length_min, length_max, theta_max = limits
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


@refine_jit
def config_to_reduced_kernel(config, x):
    """``x`` (3(n-1),) of the first n-1 segments of ``config`` (3n,)."""
    n = config.shape[0] // 3
    k = n - 1
    for i in range(k):
        x[i] = config[i]
        x[k + i] = config[2 * n + i] * np.cos(config[n + i])
        x[2 * k + i] = config[2 * n + i] * np.sin(config[n + i])


@refine_jit
def config_to_curvature_kernel(config, q):
    """``q = [L.., kx.., ky..]`` (3n,) of ``config`` (3n,)."""
    n = config.shape[0] // 3
    for i in range(n):
        q[i] = config[i]
        q[n + i] = config[2 * n + i] * np.cos(config[n + i])
        q[2 * n + i] = config[2 * n + i] * np.sin(config[n + i])


@refine_jit
def max_kernel(values, count):
    """``values[:count].max()`` (count >= 1; NaN if one is NaN), without the array method's
    call and its empty-array exception (whose path keeps reference counts)."""
    top = values[0]
    if top != top:
        return top
    for s in range(1, count):
        value = values[s]
        if value != value:
            return value
        if value > top:
            top = value
    return top


@refine_jit
def smooth_max_kernel(d, count, tau, weights):
    """Log-sum-exp maximum of ``d[:count]`` at ``tau`` (mm); softmax weights into
    ``weights[:count]``."""
    top = max_kernel(d, count)
    total = 0.0
    for s in range(count):
        weights[s] = np.exp((d[s] - top) / tau)
        total += weights[s]
    for s in range(count):
        weights[s] /= total
    return top + tau * np.log(total)


@refine_jit
def restore_tip_kernel(it, target, limits, m, steps):
    """Put the tip of iterate ``it`` on ``target`` from its ``q`` when a limit kept it off.

    Minimum-norm Newton steps on the tip position over all of ``q`` with the lengths that sit
    on a bound held there, clamped to the limits after each step. On success ``it.q``,
    ``it.config`` and its frames hold the result. Returns whether the tip is within 1e-9 mm of
    ``target``. (Rare: it allocates.)
    """
    q, config, world_o = it.q, it.config, it.world_o
    length_min, length_max, theta_max = limits
    n = q.shape[0] // 3
    total = n * (m - 1)
    rows = np.empty((3, 3 * n))
    gram = np.empty((3, 3))
    inverse = np.empty((3, 3))
    free = np.empty(3 * n, dtype=np.bool_)
    chain_iterate_kernel(it)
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
        sample_jacobian_kernel(it, m, total - 1, rows)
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
        chain_iterate_kernel(it)
    return False


@refine_jit
def evaluate_kernel(it, target, limits, m, track, bound):
    """Set the iterate ``it`` to its ``x`` (clamped): tip arc, frames, samples, local distances
    to ``track`` (``Gamma_k``, a :class:`~contiplan.planners.objective.StepReference`).

    Returns False (the rest of the iterate is then stale) when the tip arc breaks a limit, or
    when a sample's distance is not below ``bound`` (mm; ``np.inf``: every distance is
    computed): a trial that must beat ``bound`` is then rejected as soon as one sample shows it
    cannot (:func:`~contiplan.planners._refine_track.local_nearest_kernel`), with the
    same outcome as from all of its distances.
    """
    x, config, q, wr, wo = it.x, it.config, it.q, it.world_r, it.world_o
    lr, lp, ldr, ldp = it.local_r, it.local_p, it.local_dr, it.local_dp
    length_min, length_max, theta_max = limits
    reduced_to_config_kernel(x, config, limits)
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
            if miss > _RESTORE_MISS_MM or not restore_tip_kernel(it, target, limits, m,
                                                                 _TRIAL_RESTORE_STEPS):  # fmt: skip
                return False
            config_to_reduced_kernel(config, x)
            config_to_curvature_kernel(config, q)
            chain_iterate_kernel(it)
    positions_kernel(q, m, wr, wo, it.samples)
    return local_nearest_kernel(it.samples, track.vertices, track.count, it.hints, it.dist2,
                                it.residuals, bound)  # fmt: skip


@refine_jit
def inner_max(it):
    """Largest local-search distance of iterate ``it`` (mm)."""
    dist2 = it.dist2
    return np.sqrt(max_kernel(dist2, dist2.shape[0]))


@refine_jit
def exact_max(it, track):
    """Exact largest distance of iterate ``it``'s samples to ``track`` (mm), from its local
    search values (corrected in place, :func:`exact_max_kernel`)."""
    line = Polyline(track.vertices, track.centers, track.radii)
    return np.sqrt(exact_max_kernel(it.samples, line, track.count, it.hints, it.dist2,
                                    it.residuals))  # fmt: skip


@refine_jit
def refine_begin_kernel(it, target, limits, m, track, options, search):
    """Start a refine at the warm start held in ``it.config``: its exact ``d_k``, ``search``.

    When a limit kept the warm start's tip off ``Q_k``, it is first replaced by the result of
    :func:`restore_tip_kernel`. Returns ``(warm, restored)``: the (new) warm start's exact
    ``d_k`` (mm) and whether it was restored. ``search.done`` is set when there is nothing to
    refine (one segment, or the tip could not be put on ``Q_k``).
    """
    config, q, wo = it.config, it.q, it.world_o
    n = config.shape[0] // 3
    config_to_curvature_kernel(config, q)
    chain_iterate_kernel(it)
    tip_off = 0.0
    for r in range(3):
        tip_off += (wo[n, r] - target[r]) ** 2
    restored = False
    if np.sqrt(tip_off) > 1e-6:
        # A limit kept PAHF off Q_k: start from the nearest configuration that reaches it.
        restored = restore_tip_kernel(it, target, limits, m, _RESTORE_STEPS)
        if not restored:
            config_to_curvature_kernel(config, q)
            chain_iterate_kernel(it)
    positions_kernel(q, m, it.world_r, wo, it.samples)
    local_nearest_kernel(it.samples, track.vertices, track.count, it.hints, it.dist2,
                         it.residuals)  # fmt: skip
    warm = exact_max(it, track)
    start_search(search, warm, max(options.tau_frac * warm, options.tau_min))
    if n < 2 or (np.sqrt(tip_off) > 1e-6 and not restored):
        search.done = True
        return warm, restored
    config_to_reduced_kernel(config, it.x)
    return warm, restored


@refine_jit
def simplex_qp_kernel(quad, lin, count, weights, scratch):
    """Minimise ``0.5 w^T quad w - lin^T w`` over the simplex (w >= 0, sum w = 1), exactly.

    ``quad`` (K, K) symmetric positive semi-definite, ``lin`` (K,); only the first ``count``
    entries are used. Primal active-set method started at the vertex of the largest ``lin``
    (a tiny ridge makes the solution unique); ``weights`` (K,) gets the minimiser. ``scratch``:
    a :class:`MinimaxScratch` for at least ``count`` samples (its ``support``, ``index``,
    ``kkt``, ``rhs``, ``solution``).
    """
    support, index, kkt = scratch.support, scratch.index, scratch.kkt
    rhs, solution = scratch.rhs, scratch.solution
    trace = 0.0
    for j in range(count):
        trace += quad[j, j]
    ridge = 1e-12 * trace / max(count, 1) + 1e-300
    first = 0
    for j in range(count):
        support[j] = False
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


@refine_jit
def minimax_step_kernel(gradients, values, count, size, inverse_map, step, weights, scratch):
    """The minimax step ``argmin_s max_j (values_j + gradients_j . s) + 0.5 s^T B s``.

    ``gradients`` (K, p) and ``values`` (K,) (first ``count`` rows and ``size`` columns used),
    ``inverse_map`` (p, p) = B^-1 (or B^-1 restricted to a subspace; first ``size`` rows and
    columns used). Solved through its dual, a QP on the simplex (:func:`simplex_qp_kernel`):
    ``s = -B^-1 G^T w``. ``step`` (p,) gets ``s``, ``weights`` (K,) the dual weights (the
    samples' share of the active set); ``scratch`` a :class:`MinimaxScratch` for at least
    ``count`` samples and ``size`` variables.
    """
    mapped, quad = scratch.mapped, scratch.quad
    for j in range(count):
        for a in range(size):
            value = 0.0
            for b in range(size):
                value += inverse_map[a, b] * gradients[j, b]
            mapped[j, a] = value
    for i in range(count):
        for j in range(i, count):
            value = 0.0
            for a in range(size):
                value += gradients[i, a] * mapped[j, a]
            quad[i, j] = value
            quad[j, i] = value
    simplex_qp_kernel(quad, values, count, weights, scratch)
    for a in range(size):
        value = 0.0
        for j in range(count):
            value -= weights[j] * mapped[j, a]
        step[a] = value


@refine_jit
def minimax_iteration_kernel(it, trial, search, target, limits, m, track, options, scratch):
    """One damped SQP iteration on the maximum of the sample distances from iterate ``it``.

    ``trial`` is scratch of the same shape, ``search`` the :class:`Search` it advances,
    ``scratch`` a :class:`MinimaxScratch`. Returns :data:`ACCEPTED` when ``trial`` holds the
    new iterate (the caller swaps the two, which saves a copy), :data:`REJECTED` when ``it`` is
    unchanged, :data:`STOPPED` when no further iteration can help.
    """
    if search.done:
        return STOPPED
    length_min, length_max = limits.length_min, limits.length_max
    x, config, dist2, residuals, hints = it.x, it.config, it.dist2, it.residuals, it.hints
    vertices = track.vertices
    n = config.shape[0] // 3
    k = n - 1
    nv = 3 * k
    total = it.samples.shape[0]
    tau = search.tau
    rows, a_mat, b_mat, a_inv = scratch.rows, scratch.a_mat, scratch.b_mat, scratch.a_inv
    tip_map, reduced, projected = scratch.tip_map, scratch.reduced, scratch.projected
    grads, gfree, values, dual = scratch.grads, scratch.gfree, scratch.values, scratch.dual
    gbar, hess, free, normal = scratch.gbar, scratch.hess, scratch.free, scratch.normal
    system, inverse, bent, step = scratch.system, scratch.inverse, scratch.bent, scratch.step
    sample_jacobian_kernel(it, m, total - 1, rows)
    for r in range(3):
        for a in range(3):
            a_mat[r, a] = rows[r, a * n + k]
        for j in range(nv):
            b_mat[r, j] = rows[r, (j // k) * n + (j % k)]
    if not abs(inverse3_kernel(a_mat, a_inv)) > 1e-12:
        search.done = True
        return STOPPED
    for r in range(3):
        for j in range(nv):
            tip_map[r, j] = -(a_inv[r, 0] * b_mat[0, j] + a_inv[r, 1] * b_mat[1, j]
                              + a_inv[r, 2] * b_mat[2, j])  # fmt: skip
    d, weights = scratch.d, scratch.weights  # the first ``total`` entries are used
    peak = scratch.peak
    for s in range(total):
        d[s] = np.sqrt(dist2[s])
        peak[s] = False
    top = max_kernel(d, total)
    smooth_max_kernel(d, total, tau, weights)
    gbar[:] = 0.0
    hess[:, :] = 0.0
    # Candidates: the local maxima of the distance along the body and their neighbours, among
    # the samples within a fraction of the maximum (the others cannot overtake it in a step).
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
        sample_jacobian_kernel(it, m, s, rows)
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
        search.done = True
        return STOPPED
    for i in range(nv):
        for j in range(i + 1, nv):
            hess[j, i] = hess[i, j]
    floor = 1e-9
    for j in range(nv):
        floor = max(floor, 1e-9 * hess[j, j])
    # Active set: a length on its bound that the descent direction pushes out stays there.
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
        search.done = True
        return STOPPED
    for c in range(cand):
        for a in range(nf):
            gfree[c, a] = grads[c, free[a]]
    last_length = config[k]
    at_min = last_length <= length_min[k] + _LAST_BOUND_SLACK
    at_max = last_length >= length_max[k] - _LAST_BOUND_SLACK
    for a in range(nf):
        normal[a] = tip_map[0, free[a]]
    lam = search.lam
    accepted = False
    trial_x = trial.x
    for _ in range(_ATTEMPTS):
        for a in range(nf):
            for b in range(nf):
                system[a, b] = hess[free[a], free[b]]
            # Levenberg-Marquardt in the body's displacement.
            system[a, a] += lam * (1.0 if free[a] < k else BEND_LEVER_MM**2) + floor
        if not inverse_spd_kernel(system, nf, inverse, scratch.low):
            lam = min(lam * 8.0, _LAMBDA_MAX)
            continue
        minimax_step_kernel(gfree, values, cand, nf, inverse, step, dual, scratch)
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
                    minimax_step_kernel(gfree, values, cand, nf, inverse, step, dual, scratch)
        trial_x[:] = x
        for a in range(nf):
            trial_x[free[a]] += step[a]
        trial.config[:] = config
        trial.hints[:] = hints
        search.evals += 1
        # (The second test only matters where ``top`` is not finite.)
        if evaluate_kernel(trial, target, limits, m, track, top) and inner_max(trial) < top:
            accepted = True
            break
        lam = min(lam * 8.0, _LAMBDA_MAX)
    search.iterations += 1
    if not accepted:
        search.lam = lam
        search.tau = max(tau * 0.5, options.tau_min)
        if lam >= _LAMBDA_MAX:
            search.done = True
        return STOPPED if search.done else REJECTED
    search.lam = max(lam / 4.0, _LAMBDA_MIN)
    top = inner_max(trial)
    if top < search.best:
        search.best = top
        search.improved = True
        search.best_x[:] = trial_x
    search.tau = min(tau, max(options.tau_frac * top, options.tau_min))
    return ACCEPTED


class Clock(NamedTuple):
    """The time budget of a step: its ``start``, the reading after the last iteration
    (``mark``), the longest iteration so far, the ``reserve`` kept for the final check and the
    ``budget``, all s (an infinite budget: no limit)."""

    start: float
    mark: float
    longest: float
    reserve: float
    budget: float


@refine_jit
def iterate_kernel(it, trial, search, target, limits, m, track, options, scratch, limit, clock):
    """Up to ``limit`` iterations of :func:`minimax_iteration_kernel`, each only if one as long
    as ``clock.longest`` still fits the budget; returns ``(it, trial, clock)``: the current
    iterate, the scratch (swapped on each accepted step) and the clock after the last one."""
    mark, longest = clock.mark, clock.longest
    for _ in range(limit):
        if mark - clock.start + longest + clock.reserve > clock.budget:
            break
        status = minimax_iteration_kernel(it, trial, search, target, limits, m, track, options,
                                          scratch)  # fmt: skip
        later = monotonic_s()
        longest = max(longest, later - mark)
        mark = later
        if status == ACCEPTED:
            it, trial = trial, it
        elif status == STOPPED:
            break
    return it, trial, Clock(clock.start, mark, longest, clock.reserve, clock.budget)


@refine_jit
def refine_finish_kernel(it, warm_config, warm_hints, search, warm, full, target, limits, m,
                         track):  # fmt: skip
    """Leave in ``it.config`` the best iterate of ``search`` if its exact ``d_k`` beats the
    warm start's ``warm`` (mm), else the warm start; returns the exact ``d_k`` (mm) of what it
    holds on exit. ``full``: ``it`` already holds the best iterate (after the fine iterations,
    which only accept descent)."""
    if search.improved:
        if not full:
            it.config[:] = warm_config
            it.x[:] = search.best_x
        if full or evaluate_kernel(it, target, limits, m, track, np.inf):
            refined = exact_max(it, track)
            if refined < warm:
                return refined
    it.config[:] = warm_config
    it.hints[:] = warm_hints
    return warm


@refine_jit
def previous_start_kernel(previous, index, advance, trial, it, search, target, limits, m_inner,
                          track):  # fmt: skip
    """Try the previous shape as the iterations' start, its last arc refitted to ``Q_k``.

    ``index`` >= 0 lengthens reduced coordinate ``index`` by ``advance`` mm first (a growth
    start). The trial replaces ``it`` (and ``search.best_x``) when its inner maximum beats the
    best.
    """
    trial.config[:] = previous
    trial.hints[:] = it.hints
    config_to_reduced_kernel(previous, trial.x)
    if index >= 0:
        trial.x[index] += advance
    if evaluate_kernel(trial, target, limits, m_inner, track, search.best):
        top = inner_max(trial)
        if top < search.best:
            search.best = top
            search.improved = True
            search.best_x[:] = trial.x
            copy_iterate_kernel(trial, it)


@refine_jit
def explore_direction_count(n):
    """Length directions of the explore starts of an n-segment robot
    (:func:`explore_move_kernel`): each of the first n-1 lengths up and down, and each pair of
    them traded one for the other both ways."""
    k = n - 1
    return 2 * k + k * (k - 1)


@refine_jit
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


@refine_jit
def explore_setup_kernel(previous, schedule, it, ws, target, limits, m_inner, track, options):
    """The explore start: the best of ``options.explore_starts`` moves of the previous shape's
    lengths, into ``ws.other`` and ``ws.explore``.

    Move ``schedule + j`` (j < ``explore_starts``) of the cycle of ``2 D`` moves (``D`` =
    :func:`explore_direction_count`) is direction ``t mod D`` (:func:`explore_move_kernel`) at
    ``explore_fraction`` for ``t < D`` and twice it after. The last arc is refitted to ``Q_k``,
    so the last segment takes up the difference. The local search of the iterations rarely
    leaves a basin of ``d_k``; where the optimum moves to another one (growth passed from one
    segment to another), such a start finds it. The start with the lowest inner maximum is
    kept, if that is within :data:`_EXPLORE_SCREEN` times the main search's best so far.

    ``it``: the main search's current iterate. Returns ``(other, ready)``: the explore iterate
    (``ws.other`` or ``ws.probe``) and whether it can be iterated.
    """
    n = previous.shape[0] // 3
    k = n - 1
    directions = explore_direction_count(n)
    other, probe = ws.other, ws.probe
    fraction = options.explore_fraction
    best = _EXPLORE_SCREEN * ws.main.best
    ready = False
    for j in range(options.explore_starts):
        t = (schedule + j) % (2 * directions)
        x = probe.x
        probe.config[:] = previous
        probe.hints[:] = it.hints
        config_to_reduced_kernel(previous, x)
        explore_move_kernel(x, t % directions, fraction if t < directions else 2.0 * fraction,
                            limits.length_min, limits.length_max)  # fmt: skip
        if not evaluate_kernel(probe, target, limits, m_inner, track, best):
            continue
        moved = 0.0
        for i in range(k):
            moved = max(moved, abs(x[i] - previous[i]))
        top = inner_max(probe)
        if moved > _BOUND_SLACK and top < best:
            best = top
            ready = True
            other, probe = probe, other
    if ready:
        start_search(ws.explore, best, max(options.tau_frac * best, options.tau_min))
        ws.explore.best_x[:] = other.x
    return other, ready


@refine_jit
def explore_merge_kernel(other, it, explore, main):
    """Take the explore start's iterate ``other`` into ``it`` when the ``explore`` search's best
    inner maximum beats the ``main`` one's; returns whether it did."""
    main.iterations += explore.iterations
    main.evals += explore.evals
    if explore.best < main.best:
        copy_iterate_kernel(other, it)
        main.best_x[:] = explore.best_x
        main.best = explore.best
        main.improved = True
        return True
    return False


@refine_jit
def refine_setup_kernel(ws, config, previous, target, limits, track, options, hints,
                        inner_hints, iterations):  # fmt: skip
    """The start of a refine step: exact ``d_k`` of the warm start ``config`` and the starts.

    Starts: the warm start; with ``options.second_start`` the previous configuration with its
    last arc refitted to ``Q_k``; with ``options.growth`` > 0, for each of the first n-1
    segments, the previous configuration with that segment lengthened by ``growth`` times the
    tip's last step ``|Q_k - Q_{k-1}|`` (last arc refitted). The iterations start from the
    best on the inner samples (``ws.it``; ``ws.full`` holds the warm start on the metric's
    samples, ``ws.warm_config`` and ``ws.warm_hints`` it after its restoration onto ``Q_k``).

    Returns ``(warm, restored, ready)``: the warm start's exact ``d_k`` (mm), whether it was
    restored onto ``Q_k`` and whether iterations can run.
    """
    n = config.shape[0] // 3
    full, it, trial, search = ws.full, ws.it, ws.trial, ws.main
    m, m_inner = options.samples, options.inner_samples
    full.config[:] = config
    full.hints[:] = hints
    warm, restored = refine_begin_kernel(full, target, limits, m, track, options, search)
    ws.warm_config[:] = full.config
    ws.warm_hints[:] = full.hints
    search.best_x[:] = full.x
    ready = False
    if not search.done and iterations > 0:
        it.x[:] = full.x
        it.config[:] = full.config
        it.hints[:] = inner_hints
        if evaluate_kernel(it, target, limits, m_inner, track, np.inf):
            search.best = inner_max(it)
            ready = True
        if ready and options.second_start:
            # Second start: the previous shape with its last arc refitted to Q_k (the body stays
            # where it was); the iterations start from the better of the two.
            previous_start_kernel(previous, -1, 0.0, trial, it, search, target, limits, m_inner,
                                  track)  # fmt: skip
        if ready and options.growth > 0.0:
            # Growth starts: the previous shape with one of the first n-1 segments lengthened by
            # ``growth`` times the tip's last step (last arc refitted). The iterations alone
            # rarely move growth from the last segment to another one (the optimum often grows a
            # proximal segment while the others rest on a length bound).
            vertices, count = track.vertices, track.count
            advance = 0.0
            for r in range(3):
                advance += (vertices[count - 1, r] - vertices[count - 2, r]) ** 2
            advance = options.growth * np.sqrt(advance)
            for i in range(n - 1):
                if previous[i] >= limits.length_max[i] - _BOUND_SLACK:
                    continue  # clamped back, this start would be the second start
                previous_start_kernel(previous, i, advance, trial, it, search, target, limits,
                                      m_inner, track)  # fmt: skip
    return warm, restored, ready


@refine_jit
def refine_fine_kernel(full, ws, target, limits, track, options):
    """Move the best inner iterate into ``full`` (the metric's samples) for the fine
    iterations; returns whether they can run.

    On few samples the minimax pushes the maximum between them; the fine iterations, on the
    metric's own samples, take the last part of the way.
    """
    search = ws.main
    full.x[:] = search.best_x
    full.config[:] = ws.warm_config
    full.hints[:] = ws.warm_hints
    if not evaluate_kernel(full, target, limits, options.samples, track, np.inf):
        return False
    search.best = inner_max(full)
    search.best_x[:] = full.x
    search.done = False
    search.lam = _LAMBDA_START
    return True


@refine_jit
def refine_step_kernel(work, config, previous, target, count, explore, iterations, budget_s):
    """Refine the warm start ``config`` (3n,) in place: up to ``iterations`` main iterations,
    the explore start's, then the fine ones, within ``budget_s`` (s, ``np.inf``: no limit).

    ``work``: the planner's :class:`RefineWork`; ``Gamma_k`` is ``work.vertices[:count]``.
    ``previous`` (3n,): the previous configuration (the second, growth and explore starts);
    ``explore``: the explore move of this step (-1: none). ``work.joints`` and
    ``work.frames`` get the result's forward kinematics. With a budget, an iteration (main, then
    explore, then fine) starts only if one as long as the longest so far (twice that for a fine
    one), plus a reserve for the final check, still fits; with ``np.inf`` the result does not
    depend on the machine's speed. Returns a :class:`StepReport`; its ``deviation_mm`` never
    exceeds the warm start's.
    """
    start = monotonic_s()
    ws, limits, options = work.workspace, work.limits, work.options
    track = StepReference(work.vertices, count, work.centers, work.radii)
    m, m_inner = options.samples, options.inner_samples
    warm, restored, ready = refine_setup_kernel(ws, config, previous, target, limits, track,
                                                options, work.hints, work.inner_hints,
                                                iterations)  # fmt: skip
    full, fine, it, trial = ws.full, ws.fine, ws.it, ws.trial
    main = ws.main
    # The exact check at the end costs about what the set-up did: keep that in reserve.
    mark = monotonic_s()
    clock = Clock(start, mark, 0.0, mark - start, budget_s)
    explored = False
    is_full = False
    if ready:
        it, trial, clock = iterate_kernel(it, trial, main, target, limits, m_inner, track,
                                          options, ws.scratch, iterations, clock)  # fmt: skip
        if (explore >= 0 and options.explore_iterations > 0
                and clock.mark - start + clock.reserve < budget_s):  # fmt: skip
            other, going = explore_setup_kernel(previous, explore, it, ws, target, limits,
                                                m_inner, track, options)  # fmt: skip
            if going:
                resumed = Clock(start, monotonic_s(), clock.longest, clock.reserve, budget_s)
                other, trial, after = iterate_kernel(
                    other, trial, ws.explore, target, limits, m_inner, track, options,
                    ws.scratch, options.explore_iterations, resumed,
                )  # fmt: skip
                clock = Clock(start, after.mark, after.longest, clock.reserve, budget_s)
                explored = explore_merge_kernel(other, it, ws.explore, main)
        if options.fine_iterations > 0 and clock.mark - start + clock.reserve < budget_s:
            is_full = refine_fine_kernel(full, ws, target, limits, track, options)
            # A fine iteration (the metric's samples) costs about twice an inner one.
            fine_clock = Clock(start, clock.mark, 2.0 * clock.longest, clock.reserve, budget_s)
            full, fine, _ = iterate_kernel(full, fine, main, target, limits, m, track, options,
                                           ws.scratch,
                                           options.fine_iterations if is_full else 0,
                                           fine_clock)  # fmt: skip
        work.inner_hints[:] = it.hints
    deviation = refine_finish_kernel(full, ws.warm_config, ws.warm_hints, main, warm, is_full,
                                     target, limits, m, track)  # fmt: skip
    config[:] = full.config
    work.hints[:] = full.hints
    joints = work.joints
    forward_kinematics_kernel(config, joints, work.frames)
    n = config.shape[0] // 3
    tip = 0.0
    for r in range(3):
        tip += (joints[n, r] - target[r]) ** 2
    return StepReport(
        deviation, np.sqrt(tip), warm, main.iterations, restored, explored, monotonic_s() - start
    )
