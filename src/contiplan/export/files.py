"""Writing a :class:`~contiplan.timing.Trajectory` as JSON, CSV or MCAP, atomically.

JSON (``contiplan.trajectory/1``) carries the fields of ROS 2 ``trajectory_msgs/JointTrajectory``
(``joint_names``, ``points[]`` with ``positions``, ``velocities``, ``accelerations`` and
``time_from_start`` in s) and per point the configuration, the tip and the planned step it is at
or after; JSON and CSV are in mm, MCAP in ROS units (m).
"""

from __future__ import annotations

import io
import os
from pathlib import Path
from typing import Any

from contiplan.errors import FileFormatError, InvalidInputError
from contiplan.io import atomic_write_bytes, atomic_write_text, write_json
from contiplan.kinematics.robot import Robot
from contiplan.safe_io import parse_json, read_input_text
from contiplan.timing.trajectory import Trajectory

TRAJECTORY_FORMAT = "contiplan.trajectory/1"
SUFFIXES = (".json", ".csv", ".mcap")
_LIMIT_FIELDS = ("max_velocity", "max_acceleration", "max_jerk", "min_position", "max_position")


def check_suffix(path: str | os.PathLike) -> str:
    """The lower-case suffix of ``path``, one of ``.json``, ``.csv``, ``.mcap``."""
    suffix = Path(path).suffix.lower()
    if suffix not in SUFFIXES:
        raise InvalidInputError(
            f"trajectory file {path}: use a .json, .csv or .mcap name, got {suffix or 'none'!r}"
        )
    return suffix


def trajectory_to_dict(
    trajectory: Trajectory, robot: Robot, rate_hz: float, source: dict[str, Any] | None = None
) -> dict[str, Any]:
    """The ``contiplan.trajectory/1`` JSON object (positions mm, velocities mm/s, times s)."""
    t = trajectory
    points = [
        {
            "positions": t.positions_mm[i].tolist(),
            "velocities": t.velocities_mm_s[i].tolist(),
            "accelerations": t.accelerations_mm_s2[i].tolist(),
            "time_from_start": float(t.time_s[i]),
            "config": t.configs[i].tolist(),
            "tip": t.tips_mm[i].tolist(),
            "step": int(t.step[i]),
        }
        for i in range(len(t.time_s))
    ]
    limits = {
        name: {field: float(getattr(t.limits, field)[a]) for field in _LIMIT_FIELDS}
        for a, name in enumerate(t.joint_names)
    }
    names = t.joint_names
    return {
        "format": TRAJECTORY_FORMAT,
        "robot": {"name": robot.name, **robot.to_dict()},
        "source": source or {},
        "units": {"position": "mm", "velocity": "mm/s", "acceleration": "mm/s^2", "time": "s"},
        "rate_hz": float(rate_hz),
        "joint_names": list(names),
        "points": points,
        "step_times_s": t.step_times_s.tolist(),
        "duration_s": t.duration_s,
        "travel_bound_s": t.travel_bound_s,
        "step_bound_s": t.step_bound_s,
        "jerk_limited": t.jerk_limited,
        "peak_velocity_fraction": dict(zip(names, t.peak_velocity_fraction.tolist(), strict=True)),
        "peak_acceleration_fraction": dict(
            zip(names, t.peak_acceleration_fraction.tolist(), strict=True)
        ),
        "limits": limits,
        "completed": t.completed,
        "status": t.status,
    }


def _csv_text(trajectory: Trajectory) -> str:
    lines = [",".join(["time_s", *trajectory.joint_names])]
    for time, row in zip(trajectory.time_s, trajectory.positions_mm, strict=True):
        lines.append(",".join([repr(float(time)), *(repr(float(v)) for v in row)]))
    return "\n".join(lines) + "\n"


def write_trajectory(
    path: str | os.PathLike,
    trajectory: Trajectory,
    robot: Robot,
    rate_hz: float,
    source: dict[str, Any] | None = None,
) -> None:
    """Write ``trajectory`` as ``.json``, ``.csv`` or ``.mcap`` (by the suffix), atomically.

    Raises:
        InvalidInputError: Another suffix.
        MissingDependencyError: ``.mcap`` without the ``ros`` extra.
    """
    suffix = check_suffix(path)
    if suffix == ".json":
        write_json(path, trajectory_to_dict(trajectory, robot, rate_hz, source))
    elif suffix == ".csv":
        atomic_write_text(path, _csv_text(trajectory))
    else:
        from contiplan.export.rosbag import write_mcap

        buffer = io.BytesIO()
        write_mcap(buffer, trajectory)
        atomic_write_bytes(path, buffer.getvalue())


def json_format(path: str | os.PathLike) -> str | None:
    """The ``format`` field of a JSON file, None when it has none; FileFormatError if unreadable."""
    data = _read_json(path)
    found = data.get("format") if isinstance(data, dict) else None
    return found if isinstance(found, str) else None


def _read_json(path: str | os.PathLike) -> Any:
    # Regular files only, under the result-file cap, nested a bounded depth (docs/robustness.md).
    return parse_json(read_input_text(path, "result file"), str(path))


def read_trajectory(path: str | os.PathLike) -> dict[str, Any]:
    """Read a ``contiplan.trajectory/1`` JSON file; FileFormatError for anything else."""
    data = _read_json(path)
    if not isinstance(data, dict) or data.get("format") != TRAJECTORY_FORMAT:
        raise FileFormatError(f"{path} is not a {TRAJECTORY_FORMAT} file")
    points = data.get("points")
    names = data.get("joint_names")
    if not isinstance(points, list) or not points or not isinstance(names, list):
        raise FileFormatError(f"{path}: a trajectory needs joint_names and points")
    return data
