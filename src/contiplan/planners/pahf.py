"""PAHF: path-adaptive head-following with auxiliary points (docs/conventions.md#pahf-update).

One update puts the tip on ``Q_k`` and moves each joint ``P_{i-1}`` (i = n..2) towards the
auxiliary point ``P_Mi = P_i + k_L F(theta_rot) G(theta_y) (P'_i - P_i)`` by
``k_{i-1} |P'_i - P_i|``, ``k_{i-1} = (L_1 + .. + L_{i-1}) / (L_1 + .. + L_i)``; then the arcs
through the moved joints are refitted within the limits.

See docs/conventions.md#pahf-update: ``G`` tilts the step by ``theta_y`` in the plane through it
and the base z axis; ``F`` is Rodrigues' rotation by ``theta_rot`` about the step direction; the
paper's circular ``k_direction`` is +1 when ``(P_Mi - P_{i-1}) . (P'_i - P_i) >= 0``, else -1.
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np
from numba import njit

from contiplan.errors import PlannerError
from contiplan.kinematics.arcfit import fit_configuration_kernel
from contiplan.kinematics.robot import Robot
from contiplan.planners.base import (
    _FLOAT,
    JointStatePlanner,
    PlannerInputs,
    StepResult,
    chain_views,
    checked_target,
    new_tuple,
)
from contiplan.planners.outcome import Outcome
from contiplan.planners.registry import register

# Used when no IV is given and no trained model is available: the grid IV with the lowest mean
# Error_path over Paths 1-3 on sim3 (see docs/pahf.md for how it was chosen).
DEFAULT_IV = (8.0, math.pi, 5 * math.pi / 8)

_TINY = 1e-12
# Above this (mm) dx^2 + dy^2 is a normal number, so (dx, dy) / rho is exact to round-off.
_NORMAL_RHO = 1e-150
# Largest k_L and IV angle (rad) accepted: far beyond any useful IV (the grid stops at k_L =
# 150), small enough that the auxiliary points stay far from overflow.
MAX_K_L = 1e6
MAX_IV_ANGLE = 1e3

_OK = Outcome.OK


# inlined (as fit_configuration_kernel and chain_views): no reference counts for its arrays
@njit(cache=True, inline="always")
def joint_targets_kernel(joints, config, target, k_l, cos_rot, sin_rot, cos_y, sin_y, targets):
    """Fill ``targets`` (n+1, 3) with the moved joints ``P'_0..P'_n`` of one PAHF update.

    ``joints`` (n+1, 3) and ``config`` (3n,) are the current state; ``target`` (3,) is ``Q_k``;
    the IV enters as ``k_L`` and the cosines and sines of ``theta_rot`` and ``theta_y``.
    """
    n = config.shape[0] // 3
    for k in range(3):
        targets[n, k] = target[k]
        targets[0, k] = joints[0, k]
    length_to_i = 0.0
    for i in range(n):
        length_to_i += config[i]
    for i in range(n, 1, -1):
        length_before = length_to_i - config[i - 1]
        dx = targets[i, 0] - joints[i, 0]
        dy = targets[i, 1] - joints[i, 1]
        dz = targets[i, 2] - joints[i, 2]
        step = np.sqrt(dx * dx + dy * dy + dz * dz)
        if step < _TINY:
            for k in range(3):
                targets[i - 1, k] = joints[i - 1, k]
        else:
            nx, ny, nz = dx / step, dy / step, dz / step
            # G: tilt by theta_y in the plane through the step vector and the z axis.
            rho = np.sqrt(dx * dx + dy * dy)
            if rho > _NORMAL_RHO:
                # cos and sin of the step's azimuth atan2(dy, dx), without the trigonometry
                cos_a, sin_a = dx / rho, dy / rho
            else:  # rho^2 may have underflowed: (dx, dy) / rho would not be a unit vector
                azimuth = np.arctan2(dy, dx)
                cos_a, sin_a = np.cos(azimuth), np.sin(azimuth)
            tilted_r = rho * cos_y + dz * sin_y
            gx = tilted_r * cos_a
            gy = tilted_r * sin_a
            gz = -rho * sin_y + dz * cos_y
            # F: Rodrigues rotation by theta_rot about the step direction n.
            n_dot_g = nx * gx + ny * gy + nz * gz
            cx = ny * gz - nz * gy
            cy = nz * gx - nx * gz
            cz = nx * gy - ny * gx
            fx = gx * cos_rot + (1.0 - cos_rot) * n_dot_g * nx + sin_rot * cx
            fy = gy * cos_rot + (1.0 - cos_rot) * n_dot_g * ny + sin_rot * cy
            fz = gz * cos_rot + (1.0 - cos_rot) * n_dot_g * nz + sin_rot * cz
            vx = joints[i, 0] + k_l * fx - joints[i - 1, 0]
            vy = joints[i, 1] + k_l * fy - joints[i - 1, 1]
            vz = joints[i, 2] + k_l * fz - joints[i - 1, 2]
            norm_v = np.sqrt(vx * vx + vy * vy + vz * vz)
            if norm_v < _TINY:
                for k in range(3):
                    targets[i - 1, k] = joints[i - 1, k]
            else:
                direction = 1.0 if vx * dx + vy * dy + vz * dz >= 0.0 else -1.0
                scale = direction * (length_before / length_to_i) * step / norm_v
                targets[i - 1, 0] = joints[i - 1, 0] + scale * vx
                targets[i - 1, 1] = joints[i - 1, 1] + scale * vy
                targets[i - 1, 2] = joints[i - 1, 2] + scale * vz
        length_to_i = length_before


# inlined, as joint_targets_kernel
@njit(cache=True, inline="always")
def fit_tip_error_kernel(targets, length_min, length_max, theta_max, config, joints, frames,
                         limits, target):  # fmt: skip
    """The arc fit of a PAHF update (:func:`fit_configuration_kernel`); returns the tip error."""
    fit_configuration_kernel(targets, length_min, length_max, theta_max, config, joints, frames,
                             limits)  # fmt: skip
    n = config.shape[0] // 3
    ex = joints[n, 0] - target[0]
    ey = joints[n, 1] - target[1]
    ez = joints[n, 2] - target[2]
    return np.sqrt(ex * ex + ey * ey + ez * ez)


AUXILIARY_TERMS = 5


def auxiliary_terms(iv: tuple[float, float, float]) -> tuple[float, float, float, float, float]:
    """``(k_L, cos theta_rot, sin theta_rot, cos theta_y, sin theta_y)`` of an IV."""
    k_l, theta_rot, theta_y = iv
    return k_l, math.cos(theta_rot), math.sin(theta_rot), math.cos(theta_y), math.sin(theta_y)


@njit(cache=True)
def pahf_chain_step_kernel(chain, n, x, y, z):
    """One PAHF update towards ``Q_k = (x, y, z)`` (mm), in place on a planner's packed chain.

    ``chain`` is a :class:`PAHF`'s (:func:`chain_views`, ``n`` segments): its parameters are the
    :func:`auxiliary_terms` of the IV (5, computed once, not every step) and then the arc fit's
    ``LIMIT_*`` masks (n, as floats). ``Q_k`` goes to the last scratch point (where the moved
    tip goes): a call from Python unboxes one array and four numbers (an array costs about
    0.1 us). Returns the tip error (mm) and whether any limit was hit (a step without one need
    not copy the masks).
    """
    config, length_min, length_max, theta_max, joints, targets, frames, parameters = chain_views(
        chain, n
    )
    terms, limits = parameters[:AUXILIARY_TERMS], parameters[AUXILIARY_TERMS:]
    target = targets[n]
    target[0], target[1], target[2] = x, y, z
    joint_targets_kernel(joints, config, target, terms[0], terms[1], terms[2], terms[3],
                         terms[4], targets)  # fmt: skip
    tip_error = fit_tip_error_kernel(targets, length_min, length_max, theta_max, config, joints,
                                     frames, limits, target)  # fmt: skip
    return tip_error, limits.any()


def _chain_step(chain: np.ndarray, n: int, x: float, y: float, z: float) -> tuple[float, bool]:
    """:func:`pahf_chain_step_kernel`, called through its compiled entry point once it has one.

    numba's dispatcher finds the compiled version for the arguments' types on every call
    (about 0.2 us); the entry point skips that, and checks no type: the arguments are always a
    planner's own chain (:func:`~contiplan.planners.base.chain_size` floats), its ``n`` and
    three Python floats.
    """
    global _chain_step
    result = pahf_chain_step_kernel(chain, n, x, y, z)
    try:
        signature = tuple(numba.typeof(value) for value in (chain, n, x, y, z))
        _chain_step = pahf_chain_step_kernel.overloads[signature].entry_point
    except (AttributeError, KeyError):  # another numba: keep the dispatcher
        _chain_step = pahf_chain_step_kernel
    return result


def check_iv(iv: object) -> tuple[float, float, float]:
    """Validate ``IV = [k_L, theta_rot, theta_y]``: three finite numbers, ``0 <= k_L <= MAX_K_L``.

    ``k_L = 0`` is valid (the auxiliary point is the joint itself; the IV grid includes it). The
    angles (rad) are at most :data:`MAX_IV_ANGLE` in size.
    """
    try:
        items = list(iv)  # type: ignore[call-overload]
        # float() would read a text character by character, and True as 1
        if isinstance(iv, str | bytes) or any(isinstance(v, bool | str | bytes) for v in items):
            raise TypeError
        values = tuple(float(v) for v in items)
    except (TypeError, ValueError):
        raise PlannerError(
            f"IV must be three numbers k_L, theta_rot, theta_y; got {iv!r}"
        ) from None
    if len(values) != 3:
        raise PlannerError(f"IV must be three numbers k_L, theta_rot, theta_y; got {len(values)}")
    if not all(math.isfinite(v) for v in values):
        raise PlannerError("IV values must be finite")
    if not 0 <= values[0] <= MAX_K_L:
        raise PlannerError(f"k_L must be in [0, {MAX_K_L:g}], got {values[0]:g}")
    if max(abs(values[1]), abs(values[2])) > MAX_IV_ANGLE:
        raise PlannerError(f"IV angles must be at most {MAX_IV_ANGLE:g} rad in size")
    return values  # type: ignore[return-value]


@register
class PAHF(JointStatePlanner):
    """Path-adaptive head-following with a fixed auxiliary-point parameter vector.

    Args:
        robot: The robot.
        iv: ``[k_L, theta_rot, theta_y]`` (k_L dimensionless, angles in rad); default
            :data:`DEFAULT_IV`.
        scene: Obstacles (:class:`contiplan.obstacles.Scene`); when given, every update is
            followed by the local posture adjustment (docs/conventions.md#posture-adjustment).
        control_points: Control points a segment for the adjustment (even); default 20.
        max_adjust_iterations: Bound on adjustment corrections a step; default 50.
        iv_source: Where the IV came from, recorded in ``params`` (e.g. ``"given"``,
            ``"default"``, ``"model:sim3.ivmodel.npz"``; see :func:`contiplan.learning.choose_iv`).
    """

    name = "pahf"
    inputs = PlannerInputs(iv=True, iv_model=True, scene=True)

    def __init__(
        self,
        robot: Robot,
        iv: object = DEFAULT_IV,
        scene: object = None,
        control_points: int = 20,
        max_adjust_iterations: int = 50,
        iv_source: str | None = None,
    ) -> None:
        self._iv = check_iv(iv)
        self._n = robot.n
        self.iv_source = iv_source or ("given" if iv is not DEFAULT_IV else "default")
        self.scene = None
        self._adjuster = None
        if scene is not None:
            from contiplan.obstacles.adjustment import PostureAdjuster

            self._adjuster = PostureAdjuster(robot, scene, control_points, max_adjust_iterations)
            self.scene = self._adjuster.scene
        super().__init__(robot, parameters=AUXILIARY_TERMS + robot.n)
        self._parameters[:AUXILIARY_TERMS] = auxiliary_terms(self.iv)
        # step() does the update itself unless a subclass's _step or the adjustment adds to it
        self._streams = type(self)._step is PAHF._step and self._adjuster is None

    def _chain_views(self, n: int) -> None:
        super()._chain_views(n)
        self._limit_codes = self._parameters[AUXILIARY_TERMS:]

    @property
    def iv(self) -> tuple[float, float, float]:
        """``[k_L, theta_rot, theta_y]``, fixed at construction (the kernel keeps its terms)."""
        return self._iv

    @property
    def params(self) -> dict[str, Any]:
        params = {"iv": list(self.iv), "iv_source": self.iv_source}
        if self._adjuster is not None:
            params.update(self._adjuster.params)
        return params

    def reset(self, config: np.ndarray | None = None) -> None:
        super().reset(config)
        if self._adjuster is not None:
            self._adjuster.reset(self._config)

    @property
    def adjust_iterations_(self) -> list[int]:
        """Posture-adjustment corrections at each step since the reset (empty without scene)."""
        return [] if self._adjuster is None else list(self._adjuster.iterations_)

    def step(self, target: np.ndarray) -> StepResult:
        """Move the tip to ``target`` (3,), mm: :meth:`Planner.step`, in one call."""
        if not self._streams:
            return super().step(target)
        # Planner.step and _step in one, for a controller's every cycle: each Python call and
        # attribute look-up costs 0.03-0.1 us (so checked_target's test is inline too).
        try:
            x, y, z = np.asarray(target, _FLOAT).tolist()
            finite = math.isfinite(x + y + z)
        except (TypeError, ValueError):
            finite = False
        if not finite:
            x, y, z = checked_target(target)[1]  # raises the error
        tip_error, limited = _chain_step(self._chain, self._n, x, y, z)
        config = self._config.copy()
        self._steps += 1
        if limited or not tip_error <= self.tip_tolerance_mm:
            return self._result(config, tip_error, limited, self._steps)
        return new_tuple(
            StepResult, (config, tip_error, _OK, self._no_limits, math.nan, self._steps)
        )

    def _step(self, target: np.ndarray) -> StepResult:
        tip_error, limited = _chain_step(self._chain, self._n, *target.tolist())
        if self._adjuster is not None and self._adjuster.adjust(
            self._joints, self._frames, self._config
        ):
            tip_error = float(np.linalg.norm(self._joints[-1] - target))
        return self._result(self._config.copy(), tip_error, limited)

    def _result(
        self, config: np.ndarray, tip_error: float, limited: bool, step: int = 0
    ) -> StepResult:
        """The step's result: ``config`` (3n,) the caller's, ``tip_error`` mm, limits hit,
        the step's index (numbered by :meth:`Planner.step` when 0)."""
        flags = self._limit_codes.astype(np.int64) if limited else self._no_limits
        if tip_error <= self.tip_tolerance_mm:
            outcome = _OK
        else:
            outcome = Outcome.LIMIT if limited else Outcome.NOT_CONVERGED
        return new_tuple(StepResult, (config, tip_error, outcome, flags, math.nan, step))
