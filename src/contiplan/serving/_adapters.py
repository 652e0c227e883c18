"""The one place where serving meets the structured outcomes and the actuator layer.

Outcomes (:mod:`contiplan.planners.outcome`) and actuators (:mod:`contiplan.actuators`) are
built on other branches; until they are merged this module gives the agreed names from what
the planners return today, so that switching over changes this file only.
"""

from __future__ import annotations

import enum
from typing import Any

import numpy as np

from contiplan.kinematics.robot import Robot


class Outcome(enum.IntEnum):
    """How a step ended; JSON spelling ``outcome.name.lower()``."""

    OK = 0
    LIMIT = 1  # a limit kept the tip off the point
    NOT_CONVERGED = 2  # missed the point with no limit active
    BLOCKED = 3  # the path point lies inside an obstacle


def step_outcome(result: Any, planner: Any) -> tuple[Outcome, np.ndarray]:
    """``(outcome, limit_flags)`` of a planner's ``StepResult``: per-segment ``LIMIT_*`` bit
    masks (n,), all zero unless the outcome is LIMIT."""
    n = planner.robot.n
    if result.tip_error_mm <= planner.tip_tolerance_mm:
        return Outcome.OK, np.zeros(n, dtype=np.int64)
    flags = getattr(planner, "_limits", None)
    if not result.limit or flags is None:
        return Outcome.NOT_CONVERGED, np.zeros(n, dtype=np.int64)
    return Outcome.LIMIT, np.array(flags, dtype=np.int64)


class NoActuators:
    """The actuator map of a robot without actuation: no names, no positions."""

    names: tuple[str, ...] = ()

    def positions(self, configs: np.ndarray) -> np.ndarray:
        """Shape (m, 0) (or (0,) for one configuration)."""
        configs = np.asarray(configs, dtype=float)
        return np.empty((*configs.shape[:-1], 0))


def actuator_map(robot: Robot) -> Any:
    """The robot's actuator map (``names``, ``positions(configs)``), or :class:`NoActuators`."""
    return NoActuators()
