"""Trajectory files: ``contiplan.trajectory/1`` JSON, CSV, and MCAP for ROS 2 tools.

See docs/actuators.md for the formats.
"""

from contiplan.export.files import (
    TRAJECTORY_FORMAT,
    json_format,
    read_trajectory,
    trajectory_to_dict,
    write_trajectory,
)

__all__ = [
    "TRAJECTORY_FORMAT",
    "json_format",
    "read_trajectory",
    "trajectory_to_dict",
    "write_trajectory",
]
