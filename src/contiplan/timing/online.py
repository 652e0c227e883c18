"""Online actuator set-points for a controller cycle, and a planner that reports its actuators.

A controller that streams tip targets runs, per planner step, :class:`ActuatedPlanner` (the
planner's :class:`~contiplan.planners.base.StepResult` plus the actuator positions of its
configuration), feeds those positions to :class:`OnlineSetpoints` as the new target, and takes
one set-point from it every controller cycle (e.g. 1 kHz)::

    actuated = ActuatedPlanner(make_planner("pahf-refine", robot))
    amap = actuated.actuators
    setpoints = OnlineSetpoints(amap.limits, cycle_s=0.001, target_period_s=0.02, names=amap.names)
    setpoints.reset(actuated.reset())
    for q in tip_targets:                      # every 20 ms
        setpoints.set_target(actuated.step(q).positions)
        for _ in range(20):                    # every 1 ms
            send(setpoints.update().positions)
    setpoints.set_target(setpoints.target)     # the same target again: stop there

ruckig computes each set-point: jerk-limited (where ``max_jerk`` is given), within the velocity
and acceleration limits, time-optimal towards the latest target. Units: mm, s.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from contiplan.actuators import ActuatorMap, LimitArrays
from contiplan.errors import ActuatorLimitError, ConfigurationError, TrajectoryError
from contiplan.planners.base import Planner, StepResult
from contiplan.timing._deps import require_ruckig


class Setpoint(NamedTuple):
    """One controller cycle's set-point; ``a`` actuators.

    Attributes:
        positions: mm from ``C_init``, shape (a,).
        velocities: mm/s, shape (a,).
        accelerations: mm/s^2, shape (a,).
        reached: Whether the set-point is at the target (position, velocity and acceleration).
    """

    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    reached: bool


class OnlineSetpoints:
    """Jerk-limited set-points towards a moving target, one per controller cycle (ruckig).

    Args:
        limits: Per-actuator limits (``ActuatorMap.limits``); velocity and acceleration must be
            finite, an infinite jerk means no jerk limit.
        cycle_s: Controller cycle, s (> 0), e.g. 0.001 for 1 kHz.
        names: Actuator names (a,) for error messages (``ActuatorMap.names``); default indices.
        target_period_s: Time between targets, s, or None. With it the target velocity is
            the change of the target over that time (clipped to the velocity limits), so the
            motion flows through the targets (set the last target twice to stop there);
            without it each target is approached to rest.
    """

    def __init__(
        self,
        limits: LimitArrays,
        cycle_s: float = 0.001,
        target_period_s: float | None = None,
        names: Sequence[str] | None = None,
    ) -> None:
        self._ruckig = require_ruckig()
        for name, value in (("cycle_s", cycle_s), ("target_period_s", target_period_s)):
            if value is not None and not (isinstance(value, int | float) and 0 < value < math.inf):
                raise TrajectoryError(f"{name} must be a positive number of seconds, got {value!r}")
        if not (
            np.isfinite(limits.max_velocity).all() and np.isfinite(limits.max_acceleration).all()
        ):
            raise TrajectoryError("online set-points need finite max_velocity and max_acceleration")
        self.limits = limits
        self.cycle_s = float(cycle_s)
        self.target_period_s = target_period_s
        self._dofs = len(limits.max_velocity)
        self.names = tuple(names) if names is not None else tuple(map(str, range(self._dofs)))
        if len(self.names) != self._dofs:
            raise TrajectoryError(f"{len(self.names)} names for {self._dofs} actuators")
        self._generator = self._ruckig.Ruckig(self._dofs, self.cycle_s)
        self._input = self._ruckig.InputParameter(self._dofs)
        self._output = self._ruckig.OutputParameter(self._dofs)
        self._input.max_velocity = limits.max_velocity
        self._input.max_acceleration = limits.max_acceleration
        self._input.max_jerk = limits.max_jerk
        self.reset()

    def _vector(self, values: object, what: str) -> np.ndarray:
        array = np.asarray(values, dtype=float)
        if array.shape != (self._dofs,) or not np.isfinite(array).all():
            raise ConfigurationError(f"{what} must be {self._dofs} finite numbers, got {values!r}")
        return array

    def reset(self, positions: np.ndarray | None = None) -> None:
        """Stand still at ``positions`` (a,), mm (default 0, i.e. ``C_init``), target there."""
        start = np.zeros(self._dofs) if positions is None else self._vector(positions, "positions")
        zero = np.zeros(self._dofs)
        self._input.current_position = start
        self._input.current_velocity = zero
        self._input.current_acceleration = zero
        self._input.target_position = start
        self._input.target_velocity = zero
        self._input.target_acceleration = zero
        self._target = start

    def set_target(self, positions: np.ndarray, velocities: np.ndarray | None = None) -> None:
        """Move towards ``positions`` (a,), mm, arriving with ``velocities`` (a,), mm/s.

        ``velocities`` defaults to the estimate of ``target_period_s`` (else 0). Raises
        ActuatorLimitError for a target beyond a position limit.
        """
        target = self._vector(positions, "target positions")
        low, high = self.limits.min_position, self.limits.max_position
        outside = np.flatnonzero((target < low) | (target > high))
        if outside.size:
            a = int(outside[0])
            limit = float(low[a] if target[a] < low[a] else high[a])
            raise ActuatorLimitError(
                f"target of actuator {self.names[a]} is {target[a]:.4g} mm, beyond its limit "
                f"{limit:g} mm",
                actuator=self.names[a],
                step=-1,
                value=float(target[a]),
                limit=limit,
            )
        cap = self.limits.max_velocity * (1 - 1e-9)
        if velocities is not None:
            velocity = np.clip(self._vector(velocities, "target velocities"), -cap, cap)
        elif self.target_period_s is not None:
            velocity = np.clip((target - self._target) / self.target_period_s, -cap, cap)
        else:
            velocity = np.zeros(self._dofs)
        self._input.target_position = target
        self._input.target_velocity = velocity
        self._target = target

    @property
    def target(self) -> np.ndarray:
        """The latest target positions (a,), mm."""
        return self._target.copy()

    def update(self) -> Setpoint:
        """The next cycle's set-point (and advance to it)."""
        result = self._generator.update(self._input, self._output)
        if result not in (self._ruckig.Result.Working, self._ruckig.Result.Finished):
            raise TrajectoryError(f"ruckig could not compute a set-point ({result})")
        out = self._output
        setpoint = Setpoint(
            np.array(out.new_position),
            np.array(out.new_velocity),
            np.array(out.new_acceleration),
            result == self._ruckig.Result.Finished,
        )
        out.pass_to_input(self._input)
        return setpoint


class ActuatedStep(NamedTuple):
    """A planner update with the actuator positions of its configuration.

    Attributes:
        result: The planner's StepResult (configuration, tip error, outcome).
        positions: Actuator positions of ``result.config``, mm from ``C_init``, shape (a,).
        outside_limits: Which actuators that puts beyond a position limit, shape (a,) bool.
    """

    result: StepResult
    positions: np.ndarray
    outside_limits: np.ndarray


class ActuatedPlanner:
    """A streaming planner whose every step also gives actuator positions.

    Args:
        planner: Any planner (its robot needs ``[segment.actuation]`` tables).
        actuators: The actuator map; default ``ActuatorMap.from_robot(planner.robot)``.
    """

    def __init__(self, planner: Planner, actuators: ActuatorMap | None = None) -> None:
        self.planner = planner
        self.actuators = ActuatorMap.from_robot(planner.robot) if actuators is None else actuators

    def reset(self, config: np.ndarray | None = None) -> np.ndarray:
        """Reset the planner at ``config`` (3n,) (default ``C_init``); its positions (a,), mm."""
        self.planner.reset(config)
        return self.actuators.positions(self.planner.config_)

    def step(self, target: np.ndarray) -> ActuatedStep:
        """One planner step towards the tip target (3,), mm."""
        result = self.planner.step(target)
        positions = self.actuators.positions(result.config)
        limits = self.actuators.limits
        outside = (positions < limits.min_position) | (positions > limits.max_position)
        return ActuatedStep(result, positions, outside)
