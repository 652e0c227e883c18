"""``pahf-refine``: PAHF's update refined towards the per-step optimum of ``d_k``, in real time.

Each step runs PAHF (paper 2.2, with the posture adjustment when a scene is given) and takes its
configuration as the warm start of a bounded number of compiled minimax SQP iterations that
lower the deviation ``d_k`` (docs/conventions.md#tracking-metric) with the tip held exactly on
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
from contiplan.kinematics.limits import Limits
from contiplan.kinematics.pcc import forward_kinematics_kernel
from contiplan.kinematics.robot import Robot
from contiplan.metrics import SAMPLES_PER_SEGMENT
from contiplan.obstacles.clearance import CLEARANCE_SAMPLES, keeps_clearance_kernel
from contiplan.planners._refine_kernels import (
    RefineOptions,
    explore_direction_count,
    new_refine_work,
    refine_step_kernel,
)
from contiplan.planners._refine_track import GrowingTrack
from contiplan.planners.base import PlannerInputs, StepResult, new_tuple
from contiplan.planners.objective import initial_backbone
from contiplan.planners.options import check_integer, check_nonnegative, check_positive
from contiplan.planners.outcome import step_outcome
from contiplan.planners.pahf import _OK, DEFAULT_IV, PAHF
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
    # Warm-started from the network's IV for the path, as PAHF: on the random and held-out sets
    # it ends lower than from DEFAULT_IV on most paths (benchmarks/bench_iv_warm_start.py).
    inputs = PlannerInputs(iv=True, iv_model=True, scene=True)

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
        # Built here, not in the first step (its ~110 arrays cost about half a step); again when
        # the track's storage grows, or after unpickling.
        self._work = None
        self._refine_work()
        self._outside_s = 0.0
        self.warm_deviation_: list[float] = []
        self.deviation_: list[float] = []
        self.iterations_: list[int] = []
        self.explored_: list[bool] = []
        self._explore_next = 0
        # backbone scratch of the clearance check and the previous configuration, allocated once
        self._clearance_samples = np.empty((n * CLEARANCE_SAMPLES, 3))
        self._previous = np.empty(3 * n)

    def __getstate__(self) -> dict[str, Any]:
        # copy.deepcopy and pickle: the compiled work record is rebuilt from the arrays.
        return {**self.__dict__, "_work": None}

    def _refine_work(self) -> Any:
        """The :class:`~contiplan.planners._refine_kernels.RefineWork` of this run: the limits,
        options, track storage, hints and chain arrays (shared, not copied) and a workspace."""
        track = self._track
        if self._work is None or self._work_vertices is not track.vertices:
            options = RefineOptions(
                self.samples_per_segment, self.inner_samples, self.fine_iterations,
                self.explore_iterations, self.explore_starts, self.explore_fraction,
                self.tau_frac, self.tau_min, self.second_start, self.growth_starts,
            )  # fmt: skip
            self._work = new_refine_work(
                Limits(self._length_min, self._length_max, self._theta_max), options,
                track.line.vertices, track.line.centers, track.line.radii, self._hints,
                self._inner_hints, self._joints, self._frames,
            )  # fmt: skip
            self._work_vertices = track.vertices
        return self._work

    def _step(self, target: np.ndarray) -> StepResult:
        start = time.perf_counter()
        track = self._track
        track.append(target)
        previous = self._previous
        previous[:] = self._config  # PAHF's update below overwrites it
        warm = super()._step(target)
        if self.iterations == 0:
            return warm
        # The kernel refines PAHF's result in place, in the planner's own configuration.
        config = self._config
        explore = -1
        if self.explore_fraction > 0.0 and self.explore_starts > 0 and self.robot.n >= 2:
            # The explore moves in turn, ``explore_starts`` a step.
            explore = self._explore_next
            self._explore_next = (explore + self.explore_starts) % self._explore_cycle
        iterations, budget_s, timed = self.iterations, math.inf, False
        if self.budget_us is not None:
            called = time.perf_counter()
            # What the step spends outside the kernel (the call, the work after it) is known
            # from the steps before: keep it out of the kernel's share.
            budget_s = 1e-6 * self.budget_us - (called - start) - self._outside_s
            timed = budget_s > 0.0
            if not timed:
                # PAHF alone used the budget up. No kernel call means no new estimate of the
                # time outside it: let the old one shrink, else a too large one would stay.
                self._outside_s *= 0.5
                if warm.tip_error_mm <= self.tip_tolerance_mm:
                    self.warm_deviation_.append(math.nan)
                    self.deviation_.append(math.nan)
                    self.iterations_.append(0)
                    self.explored_.append(False)
                    return warm
                # A limit kept PAHF's tip off Q_k: put it back on without iterations, else one
                # slow step would end the run.
                iterations, budget_s = 0, math.inf
        report = refine_step_kernel(self._refine_work(), config, previous, target,
                                    track.count, explore, iterations, budget_s)  # fmt: skip
        deviation, tip_error = report.deviation_mm, report.tip_error_mm
        if self.scene is not None and not self._keeps_clearance(config, warm.config):
            config[:] = warm.config
            forward_kinematics_kernel(config, self._joints, self._frames)
            # The warm start's d_k is PAHF's unless it was restored onto Q_k (then unknown).
            deviation = math.nan if report.restored else report.warm_deviation_mm
            tip_error = warm.tip_error_mm
        self.warm_deviation_.append(report.warm_deviation_mm)
        self.deviation_.append(deviation)
        self.iterations_.append(report.iterations)
        self.explored_.append(report.explored)
        if timed:
            # A running mean of the time outside the kernel, deaf to the scheduler's outliers
            # (a single slow step would otherwise starve the next ones).
            outside_s = time.perf_counter() - called - report.elapsed_s
            estimate = self._outside_s
            self._outside_s = (
                outside_s
                if estimate == 0.0
                else 0.9 * estimate + 0.1 * min(outside_s, 2 * estimate)
            )
        # The tip misses Q_k only where a limit kept PAHF's off it: report PAHF's flags then.
        if tip_error <= self.tip_tolerance_mm:
            return new_tuple(
                StepResult, (config.copy(), tip_error, _OK, self._no_limits, deviation, 0)
            )
        flags = warm.limit_flags
        return StepResult(
            config.copy(),
            tip_error,
            step_outcome(tip_error, self.tip_tolerance_mm, flags),
            flags,
            deviation,
        )

    def _keeps_clearance(self, config: np.ndarray, warm_config: np.ndarray) -> bool:
        """Whether ``config`` is at least as clear of the scene as required (see ``scene``)."""
        if np.array_equal(config, warm_config):
            return True
        scene = self.scene
        return keeps_clearance_kernel(
            config, warm_config, self.robot.radius, CLEARANCE_SAMPLES, *scene.arrays,
            scene.safe_distance, self._clearance_samples,
        )  # fmt: skip
