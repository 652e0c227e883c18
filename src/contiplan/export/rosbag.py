"""MCAP files that ROS 2 tools (``ros2 bag``, Foxglove) read, written without ROS installed.

One ``trajectory_msgs/msg/JointTrajectory`` on ``/contiplan/trajectory`` (at time 0) and one
``sensor_msgs/msg/JointState`` per sample on ``/contiplan/joint_states``, each stamped (log
time and header) at its ``time_from_start``. ROS units (REP 103): m, m/s, m/s^2.
"""

from __future__ import annotations

import os
from typing import IO, Any

import numpy as np

from contiplan.errors import FileFormatError, MissingDependencyError
from contiplan.timing.trajectory import Trajectory

TRAJECTORY_TOPIC = "/contiplan/trajectory"
JOINT_STATE_TOPIC = "/contiplan/joint_states"
_M_PER_MM = 1e-3
_HINT = "install the ros extra: pip install 'contiplan[ros]'"

# ROS 2 message definitions (ros2msg), each followed by the types it uses.
_SEPARATOR = "=" * 80 + "\n"
_TIME = "int32 sec\nuint32 nanosec\n"
_HEADER = "builtin_interfaces/Time stamp\nstring frame_id\n"
_DEPENDENCIES = (
    f"{_SEPARATOR}MSG: std_msgs/Header\n{_HEADER}{_SEPARATOR}MSG: builtin_interfaces/Time\n{_TIME}"
)
JOINT_TRAJECTORY_MSGDEF = (
    "std_msgs/Header header\nstring[] joint_names\nJointTrajectoryPoint[] points\n"
    f"{_DEPENDENCIES}"
    f"{_SEPARATOR}MSG: trajectory_msgs/JointTrajectoryPoint\n"
    "float64[] positions\nfloat64[] velocities\nfloat64[] accelerations\nfloat64[] effort\n"
    "builtin_interfaces/Duration time_from_start\n"
    f"{_SEPARATOR}MSG: builtin_interfaces/Duration\n{_TIME}"
)
JOINT_STATE_MSGDEF = (
    "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\n"
    f"float64[] effort\n{_DEPENDENCIES}"
)


def _stamp(seconds: float) -> dict[str, int]:
    nanoseconds = round(seconds * 1e9)
    return {"sec": nanoseconds // 1_000_000_000, "nanosec": nanoseconds % 1_000_000_000}


def write_mcap(stream: IO[bytes], trajectory: Trajectory) -> None:
    """Write the trajectory's two topics to a binary stream (see the module docstring)."""
    try:
        from mcap_ros2.writer import Writer
    except ImportError:
        raise MissingDependencyError(f"MCAP export needs mcap-ros2-support; {_HINT}") from None
    t = trajectory
    names = list(t.joint_names)
    positions = t.positions_mm * _M_PER_MM
    velocities = t.velocities_mm_s * _M_PER_MM
    accelerations = t.accelerations_mm_s2 * _M_PER_MM
    writer = Writer(stream)
    trajectory_schema = writer.register_msgdef(
        "trajectory_msgs/msg/JointTrajectory", JOINT_TRAJECTORY_MSGDEF
    )
    state_schema = writer.register_msgdef("sensor_msgs/msg/JointState", JOINT_STATE_MSGDEF)
    header = {"stamp": _stamp(0.0), "frame_id": ""}
    points = [
        {
            "positions": positions[i].tolist(),
            "velocities": velocities[i].tolist(),
            "accelerations": accelerations[i].tolist(),
            "effort": [],
            "time_from_start": _stamp(float(t.time_s[i])),
        }
        for i in range(len(t.time_s))
    ]
    message = {"header": header, "joint_names": names, "points": points}
    writer.write_message(TRAJECTORY_TOPIC, trajectory_schema, message, log_time=0, publish_time=0)
    for i, time in enumerate(t.time_s):
        stamp = _stamp(float(time))
        nanoseconds = stamp["sec"] * 1_000_000_000 + stamp["nanosec"]
        state = {
            "header": {"stamp": stamp, "frame_id": ""},
            "name": names,
            "position": positions[i].tolist(),
            "velocity": velocities[i].tolist(),
            "effort": [],
        }
        writer.write_message(
            JOINT_STATE_TOPIC, state_schema, state, log_time=nanoseconds, publish_time=nanoseconds
        )
    writer.finish()


def read_mcap(path: str | os.PathLike) -> dict[str, Any]:
    """Read back a file of :func:`write_mcap`, without ROS.

    Returns:
        ``{"joint_names": [...], "trajectory": [{"positions", "velocities", "accelerations",
        "time_from_start"}] (m, m/s, m/s^2, s), "joint_states": {"time_s" (s,), "position"
        (s, a), "velocity" (s, a)}}``.
    """
    try:
        from mcap.reader import make_reader
        from mcap_ros2.decoder import DecoderFactory
    except ImportError:
        raise MissingDependencyError(f"reading MCAP needs mcap-ros2-support; {_HINT}") from None
    trajectory: list[dict[str, Any]] = []
    names: list[str] = []
    times, position, velocity = [], [], []
    try:
        with open(path, "rb") as stream:
            reader = make_reader(stream, decoder_factories=[DecoderFactory()])
            for _, channel, message, decoded in reader.iter_decoded_messages():
                if channel.topic == TRAJECTORY_TOPIC:
                    names = list(decoded.joint_names)
                    trajectory = [
                        {
                            "positions": list(p.positions),
                            "velocities": list(p.velocities),
                            "accelerations": list(p.accelerations),
                            "time_from_start": p.time_from_start.sec
                            + p.time_from_start.nanosec * 1e-9,
                        }
                        for p in decoded.points
                    ]
                elif channel.topic == JOINT_STATE_TOPIC:
                    times.append(message.log_time * 1e-9)
                    position.append(list(decoded.position))
                    velocity.append(list(decoded.velocity))
    except OSError as exc:
        raise FileFormatError(f"cannot read {path}: {exc.strerror or exc}") from None
    return {
        "joint_names": names,
        "trajectory": trajectory,
        "joint_states": {
            "time_s": np.array(times),
            "position": np.array(position),
            "velocity": np.array(velocity),
        },
    }
