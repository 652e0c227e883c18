"""Where serving meets the structured outcomes and the actuator layer (one place to adapt).

Outcomes come from :mod:`contiplan.planners.outcome`, actuator positions from
:mod:`contiplan.actuators`, online set-points from :mod:`contiplan.timing.online`; a robot
without ``[segment.actuation]`` tables has no actuators.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from contiplan.kinematics.robot import Robot
from contiplan.planners.outcome import Outcome, SegmentLimit, segment_limits

_OUTCOMES = {int(outcome): outcome for outcome in Outcome}


def step_outcome(result: Any) -> tuple[Outcome, tuple[SegmentLimit, ...]]:
    """``(outcome, limits)`` of a planner's ``StepResult``: the limits that kept the tip off
    the point, empty unless the outcome is LIMIT."""
    try:
        outcome = _OUTCOMES[result.outcome]  # a dict look-up: Outcome(value) is an enum call
    except KeyError:
        outcome = Outcome(result.outcome)  # a ValueError for an unknown outcome
    if outcome != Outcome.LIMIT:
        return outcome, ()
    return outcome, tuple(segment_limits(result.limit_flags))


class NoActuators:
    """The actuator map of a robot without actuation: no names, no positions."""

    names: tuple[str, ...] = ()

    def positions(self, configs: np.ndarray) -> np.ndarray:
        """Shape (m, 0) (or (0,) for one configuration)."""
        configs = np.asarray(configs, dtype=float)
        return np.empty((*configs.shape[:-1], 0))


def actuator_map(robot: Robot) -> Any:
    """The robot's :class:`~contiplan.actuators.ActuatorMap` (``names``,
    ``positions(configs)``) when every segment has an actuation table, else
    :class:`NoActuators`."""
    if any(segment.actuation is None for segment in robot.segments):
        return NoActuators()
    from contiplan.actuators import ActuatorMap

    return ActuatorMap.from_robot(robot)


def setpoint_generator(actuators: Any, cycle_s: float, target_period_s: float | None) -> Any:
    """An :class:`~contiplan.timing.online.OnlineSetpoints` for actuators whose velocity and
    acceleration limits are all finite, else None."""
    limits = getattr(actuators, "limits", None)
    if limits is None or not (
        np.isfinite(limits.max_velocity).all() and np.isfinite(limits.max_acceleration).all()
    ):
        return None
    from contiplan.timing.online import OnlineSetpoints

    return OnlineSetpoints(
        limits, cycle_s=cycle_s, target_period_s=target_period_s, names=actuators.names
    )
