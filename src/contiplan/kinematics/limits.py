"""A robot's per-segment limits as one record, the form the compiled planners take them in."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from contiplan.kinematics.robot import Robot


class Limits(NamedTuple):
    """Per-segment limits (numba passes it to a kernel as one argument).

    Attributes:
        length_min: Shortest length of each segment (n,), mm.
        length_max: Longest length of each segment (n,), mm.
        theta_max: Largest bending angle of each segment (n,), rad.
    """

    length_min: np.ndarray
    length_max: np.ndarray
    theta_max: np.ndarray


def robot_limits(robot: Robot) -> Limits:
    """The limits of ``robot`` as float arrays (n,)."""
    return Limits(robot.length_min, robot.length_max, robot.theta_max)
