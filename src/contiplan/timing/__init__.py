"""Time: time-optimal trajectories through a plan, and online set-points for a controller.

See docs/actuators.md.
"""

from contiplan.timing.online import ActuatedPlanner, ActuatedStep, OnlineSetpoints, Setpoint
from contiplan.timing.trajectory import (
    DEFAULT_RATE_HZ,
    Trajectory,
    time_optimal_trajectory,
    trajectory_from_result,
)

__all__ = [
    "DEFAULT_RATE_HZ",
    "ActuatedPlanner",
    "ActuatedStep",
    "OnlineSetpoints",
    "Setpoint",
    "Trajectory",
    "time_optimal_trajectory",
    "trajectory_from_result",
]
