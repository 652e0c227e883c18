"""``pahf-refine``: PAHF's update refined towards the per-step optimum of ``d_k``, in real time.

Each step runs PAHF (paper 2.2, with the posture adjustment when a scene is given) and takes its
configuration as the warm start of a bounded number of compiled minimax SQP iterations that
lower the body's deviation ``d_k`` from ``Gamma_k`` (SPEC 4) with the tip held exactly on
``Q_k`` (the last segment is the arc from the other segments' end frame to ``Q_k``) and the
length and bending limits kept (see :mod:`contiplan.planners._refine_kernels`): first on few
samples a segment, then a few on the metric's own samples. The refined configuration is kept
only if its exact ``d_k`` is lower than the warm start's (and, with a scene, if it keeps the
clearance); else the step returns the warm start. Where a limit kept PAHF's tip off ``Q_k``, the
start is first moved onto ``Q_k`` (minimum-norm Newton steps). Besides the warm start, the
iterations may start from the previous configuration (its last arc refitted to ``Q_k``) or
from it with one proximal segment lengthened (growth starts), whichever is best; and each step
one explore start (the previous shape with its lengths moved along one of a cycle of
directions, tens of mm) gets its own iterations and wins if it ends lower, which lets the shape
follow the per-step optimum into another basin of ``d_k``. The next PAHF update starts from
whatever the step returned. Details and measurements: ``docs/pahf_refine.md``.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from contiplan.errors import PlannerError
from contiplan.kinematics.pcc import forward_kinematics_kernel
from contiplan.kinematics.robot import Robot
from contiplan.metrics import SAMPLES_PER_SEGMENT
from contiplan.planners._refine_kernels import (
    ACCEPTED,
    S_ELAPSED,
    S_EXPLORED,
    S_ITER,
    S_RESTORED,
    S_TIP,
    S_WARM,
    STATE_SIZE,
    STOPPED,
    explore_direction_count,
    explore_merge_kernel,
    explore_setup_kernel,
    minimax_iteration_kernel,
    refine_fine_kernel,
    refine_kernel,
    refine_setup_kernel,
    refine_teardown_kernel,
)
from contiplan.planners._refine_track import GrowingTrack
from contiplan.planners.base import StepResult
from contiplan.planners.objective import initial_backbone
from contiplan.planners.options import check_integer, check_nonnegative, check_positive
from contiplan.planners.pahf import DEFAULT_IV, PAHF
from contiplan.planners.registry import register

DEFAULT_ITERATIONS = 2
DEFAULT_INNER_SAMPLES = 10
DEFAULT_TAU_FRAC = 0.02
DEFAULT_TAU_MIN_MM = 0.01
DEFAULT_GROWTH = 0.0
DEFAULT_FINE_ITERATIONS = 1
DEFAULT_EXPLORE_FRACTION = 0.25
DEFAULT_EXPLORE_ITERATIONS = 4
DEFAULT_EXPLORE_STARTS = 1


_TIMED_KERNEL: Any = None


def _timed_kernel() -> Any:
    """The budgeted refine driver, compiled on first use.

    It reads the monotonic clock through ``clock_gettime`` (a ctypes function, which numba cannot
    cache, so only this small driver is compiled per process; the kernels it calls are cached).
    """
    global _TIMED_KERNEL
    if _TIMED_KERNEL is not None:
        return _TIMED_KERNEL
    import ctypes
    import sys

    from numba import njit

    try:
        clock = ctypes.CDLL(None).clock_gettime
    except (AttributeError, OSError):
        raise PlannerError("budget_us needs clock_gettime (Linux or macOS)") from None
    clock.argtypes = [ctypes.c_int, ctypes.c_void_p]
    clock.restype = ctypes.c_int
    monotonic = 6 if sys.platform == "darwin" else 1

    @njit
    def now(buffer):
        clock(monotonic, buffer.ctypes.data)
        return buffer[0] + 1e-9 * buffer[1]

    @njit
    def iterate(current, scratch, best_q, target, length_min, length_max, theta_max, m,
                vertices, count, tau_min, tau_frac, state, limit, start, mark, longest, reserve,
                budget_s, buffer):  # fmt: skip
        # Up to ``limit`` iterations, each only if one as long as the longest so far still fits;
        # returns the iterate and scratch (swapped on acceptance), the clock after the last
        # iteration and the longest.
        for _ in range(limit):
            if mark - start + longest + reserve > budget_s:
                break
            status = minimax_iteration_kernel(current, scratch, best_q, target, length_min,
                                              length_max, theta_max, m, vertices, count, tau_min,
                                              tau_frac, state)  # fmt: skip
            later = now(buffer)
            longest = max(longest, later - mark)
            mark = later
            if status == ACCEPTED:
                current, scratch = scratch, current
            elif status == STOPPED:
                break
        return current, scratch, mark, longest

    @njit
    def timed(config, previous, target, length_min, length_max, theta_max, m, m_inner,
              vertices, count, centers, radii, hints, inner_hints, iterations, tau_frac,
              tau_min, use_previous, growth, fine_iterations, explore, explore_starts,
              explore_fraction, explore_iterations, joints, frames, state, budget_s,
              buffer):  # fmt: skip
        start = now(buffer)
        full, it, trial, warm_config, warm_hints, best_q, ready = refine_setup_kernel(
            config, previous, target, length_min, length_max, theta_max, m, m_inner, vertices,
            count, centers, radii, hints, inner_hints, iterations, tau_frac, tau_min,
            use_previous, growth, state)  # fmt: skip
        # The exact check at the end costs about what the set-up did: keep that in reserve.
        mark = now(buffer)
        reserve = mark - start
        if ready:
            it, trial, mark, longest = iterate(
                it, trial, best_q, target, length_min, length_max, theta_max, m_inner, vertices,
                count, tau_min, tau_frac, state, iterations, start, mark, 0.0, reserve, budget_s,
                buffer)  # fmt: skip
            if explore >= 0 and explore_iterations > 0 and mark - start + reserve < budget_s:
                other, other_best, other_state, going = explore_setup_kernel(
                    previous, explore, explore_starts, explore_fraction, it, target,
                    length_min, length_max, theta_max, m_inner, vertices, count, tau_frac,
                    tau_min, state)  # fmt: skip
                if going:
                    other, trial, mark, longest = iterate(
                        other, trial, other_best, target, length_min, length_max, theta_max,
                        m_inner, vertices, count, tau_min, tau_frac, other_state,
                        explore_iterations, start, now(buffer), longest, reserve, budget_s,
                        buffer)  # fmt: skip
                    explore_merge_kernel(other, other_best, other_state, it, best_q, state)
            if fine_iterations > 0 and mark - start + reserve < budget_s:
                fine, going = refine_fine_kernel(full, warm_config, warm_hints, best_q, target,
                                                 length_min, length_max, theta_max, m,
                                                 vertices, count, state)  # fmt: skip
                # A fine iteration (the metric's samples) costs about twice an inner one.
                full, fine, _, _ = iterate(
                    full, fine, best_q, target, length_min, length_max, theta_max, m, vertices,
                    count, tau_min, tau_frac, state, fine_iterations if going else 0, start,
                    mark, 2.0 * longest, reserve, budget_s, buffer)  # fmt: skip
        deviation = refine_teardown_kernel(
            config, target, length_min, length_max, theta_max, m, vertices, count, centers,
            radii, hints, inner_hints, full, it, warm_config, warm_hints, best_q, ready, joints,
            frames, state)  # fmt: skip
        state[S_ELAPSED] = now(buffer) - start
        return deviation

    _TIMED_KERNEL = timed
    return timed


@register
class PAHFRefine(PAHF):
    """PAHF followed by a bounded compiled minimax refine of ``d_k`` with the tip on ``Q_k``.

    Args:
        robot: The robot (2 or more segments are refined; one segment is PAHF alone).
        iv: PAHF's ``[k_L, theta_rot, theta_y]``; default
            :data:`~contiplan.planners.pahf.DEFAULT_IV`.
        iterations: Most refine iterations a step on ``inner_samples`` from the best of the
            warm start and the second start (>= 0; 0 gives PAHF exactly, whatever the other
            options). Default 2.
        budget_us: Time budget of one whole step (PAHF included), microseconds; iterations stop
            when the next one would not fit (a step whose PAHF update alone used it up is
            PAHF's, its tip moved back onto ``Q_k`` if a limit kept it off). The time spent
            outside the compiled driver is estimated from the previous steps. Default None:
            no time limit, only the iteration counts (results then do not depend on the
            machine's speed).
        inner_samples: Backbone samples a segment inside the iterations (>= 3); ``d_k`` itself
            is always checked exactly on 20 a segment, as :mod:`contiplan.metrics` measures it.
            Default 10.
        tau_frac: Temperature of the softmax weights of the samples' curvature in the step,
            as a fraction of the current maximum (> 0). Default 0.02.
        tau_min: Lowest temperature, mm (> 0). Default 0.01.
        second_start: Also start the iterations from the previous configuration with its last
            arc refitted to ``Q_k``, when its deviation is lower than the warm start's. Default
            True.
        growth_starts: Also start from the previous configuration with one of the first n-1
            segments lengthened by this many times the tip's last step (the last arc
            refitted), one start a segment; 0 disables them (>= 0). Default 0 (off: since the
            minimax step they no longer lower the error, docs/pahf_refine.md).
        fine_iterations: Iterations after those, on the metric's 20 samples a segment (the
            minimax on few samples pushes the maximum between them); >= 0. Default 1.
        explore_fraction: Size of the explore start's move, as a fraction of a length range
            (:func:`~contiplan.planners._refine_kernels.explore_move_kernel`; the cycle runs
            through every direction at this fraction, then at twice it); 0 disables the
            explore start (>= 0). Default 0.25.
        explore_iterations: Iterations of the explore start, on ``inner_samples`` (>= 0).
            Default 4.
        explore_starts: Explore moves tried a step, in turn along the cycle; the one with the
            lowest deviation is iterated (>= 0; 0 disables). Default 1.
        scene: Obstacles (:class:`contiplan.obstacles.Scene`): PAHF then applies the posture
            adjustment, and a refined shape is kept only if its body clearance is at least the
            smaller of ``safe_distance`` and the warm start's clearance.
        control_points: Control points a segment for the adjustment; default 20.
        max_adjust_iterations: Bound on adjustment corrections a step; default 50.
        iv_source: Where the IV came from, recorded in ``params`` (as for PAHF).

    Attributes:
        warm_deviation_: Exact ``d_k`` of the PAHF warm start at each step since the reset, mm
            (NaN where the time budget left no room for the refine).
        deviation_: Exact ``d_k`` of the returned configuration at each step, mm (NaN likewise).
        iterations_: Refine iterations (main, explore and fine) run at each step.
        explored_: Whether the explore start won at each step.
    """

    name = "pahf-refine"

    def __init__(
        self,
        robot: Robot,
        iv: object = DEFAULT_IV,
        iterations: int = DEFAULT_ITERATIONS,
        budget_us: float | None = None,
        inner_samples: int = DEFAULT_INNER_SAMPLES,
        tau_frac: float = DEFAULT_TAU_FRAC,
        tau_min: float = DEFAULT_TAU_MIN_MM,
        second_start: bool = True,
        growth_starts: float = DEFAULT_GROWTH,
        fine_iterations: int = DEFAULT_FINE_ITERATIONS,
        explore_fraction: float = DEFAULT_EXPLORE_FRACTION,
        explore_iterations: int = DEFAULT_EXPLORE_ITERATIONS,
        explore_starts: int = DEFAULT_EXPLORE_STARTS,
        scene: object = None,
        control_points: int = 20,
        max_adjust_iterations: int = 50,
        iv_source: str | None = None,
    ) -> None:
        self.iterations = check_integer(iterations, "iterations", 0)
        self.budget_us = None if budget_us is None else check_positive(budget_us, "budget_us")
        self.inner_samples = check_integer(inner_samples, "inner_samples", 3)
        self.tau_frac = check_positive(tau_frac, "tau_frac")
        self.tau_min = check_positive(tau_min, "tau_min")
        if not isinstance(second_start, bool | np.bool_):
            raise PlannerError(f"second_start must be true or false, got {second_start!r}")
        self.second_start = bool(second_start)
        self.growth_starts = check_nonnegative(growth_starts, "growth_starts")
        self.fine_iterations = check_integer(fine_iterations, "fine_iterations", 0)
        self.explore_fraction = check_nonnegative(explore_fraction, "explore_fraction")
        self.explore_iterations = check_integer(explore_iterations, "explore_iterations", 0)
        self.explore_starts = check_integer(explore_starts, "explore_starts", 0)
        self.samples_per_segment = SAMPLES_PER_SEGMENT
        self._state = np.zeros(STATE_SIZE)
        self._clock = np.zeros(2, dtype=np.int64)
        self._timed = None if self.budget_us is None else _timed_kernel()
        self._explore_cycle = 2 * explore_direction_count(robot.n) if robot.n >= 2 else 1
        super().__init__(robot, iv, scene, control_points, max_adjust_iterations, iv_source)

    @property
    def params(self) -> dict[str, Any]:
        return {
            **super().params,
            "iterations": self.iterations,
            "budget_us": self.budget_us,
            "inner_samples": self.inner_samples,
            "tau_frac": self.tau_frac,
            "tau_min": self.tau_min,
            "second_start": self.second_start,
            "growth_starts": self.growth_starts,
            "fine_iterations": self.fine_iterations,
            "explore_fraction": self.explore_fraction,
            "explore_iterations": self.explore_iterations,
            "explore_starts": self.explore_starts,
        }

    def reset(self, config: np.ndarray | None = None) -> None:
        super().reset(config)
        n = self.robot.n
        self._track = GrowingTrack(initial_backbone(self.initial_config_, self.samples_per_segment))
        self._hints = np.zeros(n * (self.samples_per_segment - 1), dtype=np.int64)
        self._inner_hints = np.zeros(n * (self.inner_samples - 1), dtype=np.int64)
        self._state[:] = 0.0
        self._outside_s = 0.0
        self.warm_deviation_: list[float] = []
        self.deviation_: list[float] = []
        self.iterations_: list[int] = []
        self.explored_: list[bool] = []
        self._explore_next = 0

    def _step(self, target: np.ndarray) -> StepResult:
        start = time.perf_counter()
        track = self._track
        track.append(target)
        warm = super()._step(target)
        if self.iterations == 0:
            return warm
        config = warm.config.copy()
        explore = -1
        if self.explore_fraction > 0.0 and self.explore_starts > 0 and self.robot.n >= 2:
            # The explore moves in turn, ``explore_starts`` a step.
            explore = self._explore_next
            self._explore_next = (explore + self.explore_starts) % self._explore_cycle
        args = (
            config, self.config_, target, self._length_min, self._length_max, self._theta_max,
            self.samples_per_segment, self.inner_samples, track.vertices, track.count,
            track.centers, track.radii, self._hints, self._inner_hints, self.iterations,
            self.tau_frac, self.tau_min, self.second_start, self.growth_starts,
            self.fine_iterations, explore, self.explore_starts, self.explore_fraction,
            self.explore_iterations, self._joints, self._frames, self._state,
        )  # fmt: skip
        timed_s = None
        if self._timed is None:
            deviation = refine_kernel(*args)
        else:
            called = time.perf_counter()
            # What the step spends outside the driver (the call, the work after it) is known
            # from the steps before: keep it out of the driver's share.
            left_s = 1e-6 * self.budget_us - (called - start) - self._outside_s
            # Not yet compiled (the warm-up step of a run): compile it now, not in a timed step.
            compiled = bool(self._timed.signatures)
            if left_s > 0.0 or not compiled:
                deviation = self._timed(*args, left_s, self._clock)
                timed_s = self._state[S_ELAPSED] if compiled else None
            elif warm.tip_error_mm <= self.tip_tolerance_mm:
                # PAHF alone used the budget up. No driver call means no new estimate of the
                # time outside it: let the old one shrink, else a too large one would stay.
                self._outside_s *= 0.5
                self.warm_deviation_.append(math.nan)
                self.deviation_.append(math.nan)
                self.iterations_.append(0)
                self.explored_.append(False)
                return warm
            else:
                # PAHF used the budget up and a limit kept its tip off Q_k: put the tip back on
                # it without iterations, else one slow step would end the run.
                self._outside_s *= 0.5
                deviation = refine_kernel(*args[:14], 0, *args[15:])
        state = self._state
        tip_error = float(state[S_TIP])
        if self.scene is not None and not self._keeps_clearance(config, warm.config):
            config = warm.config.copy()
            forward_kinematics_kernel(config, self._joints, self._frames)
            # S_WARM is PAHF's d_k unless the start was restored onto Q_k (then unknown here).
            deviation = math.nan if state[S_RESTORED] else float(state[S_WARM])
            tip_error = warm.tip_error_mm
        self._config[:] = config
        self.warm_deviation_.append(float(state[S_WARM]))
        self.deviation_.append(float(deviation))
        self.iterations_.append(int(state[S_ITER]))
        self.explored_.append(bool(state[S_EXPLORED]))
        limit = warm.limit if tip_error > self.tip_tolerance_mm else ""
        if timed_s is not None:
            # A running mean of the time outside the driver, deaf to the scheduler's outliers
            # (a single slow step would otherwise starve the next ones).
            outside_s = time.perf_counter() - called - timed_s
            estimate = self._outside_s
            self._outside_s = (
                outside_s
                if estimate == 0.0
                else 0.9 * estimate + 0.1 * min(outside_s, 2 * estimate)
            )
        return StepResult(config, tip_error, limit)

    def _keeps_clearance(self, config: np.ndarray, warm_config: np.ndarray) -> bool:
        """Whether ``config`` is at least as clear of the scene as required (see ``scene``)."""
        from contiplan.obstacles.clearance import body_clearance

        if np.array_equal(config, warm_config):
            return True
        scene = self.scene
        # capped: obstacles farther than the clearance needed are not searched
        needed = body_clearance(self.robot, warm_config, scene, cap=scene.safe_distance)
        return body_clearance(self.robot, config, scene, cap=needed) >= needed
