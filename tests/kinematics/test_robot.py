"""Robot model: validation, built-in robots, TOML files."""

from __future__ import annotations

import math

import numpy as np
import pytest

from contiplan.errors import ConfigurationError, FileFormatError, RobotError
from contiplan.kinematics.robot import (
    Robot,
    Segment,
    check_config,
    load_robot,
    robot_from_toml,
    wrap_angle,
)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"length_min": -1.0, "length_max": 10.0},
        {"length_min": math.nan, "length_max": 10.0},
        {"length_min": 20.0, "length_max": 10.0},
        {"length_min": 1.0, "length_max": math.inf},
        {"length_min": 1.0, "length_max": 2.0, "theta_max": 0.0},
        {"length_min": 1.0, "length_max": 2.0, "radius": -1.0},
        {"length_min": "5", "length_max": 10.0},
    ],
)
def test_invalid_segments_are_rejected(kwargs):
    """Negative, NaN, infinite, inverted or non-numeric limits raise RobotError."""
    with pytest.raises(RobotError):
        Segment(**kwargs)


def test_builtin_robots_match_the_spec():
    """sim3 and proto2 have the limits of docs/conventions.md#reference-robots."""
    sim3, proto2 = load_robot("sim3"), load_robot("proto2")
    np.testing.assert_array_equal(sim3.length_min, [50, 60, 60])
    np.testing.assert_array_equal(sim3.length_max, [100, 120, 120])
    np.testing.assert_array_equal(proto2.length_min, [105, 170])
    np.testing.assert_array_equal(proto2.length_max, [170, 245])
    assert np.all(sim3.theta_max == math.pi) and np.all(sim3.radius == 5.0)


def test_unknown_robot_name_lists_the_choices():
    """An unknown name raises RobotError naming the built-in robots."""
    with pytest.raises(RobotError, match="sim3"):
        load_robot("sim4")


def test_robot_from_toml(tmp_path):
    """A TOML file with [[segment]] tables gives the robot it describes."""
    file = tmp_path / "arm.toml"
    file.write_text(
        "[[segment]]\nlength_min = 10\nlength_max = 20\n"
        "[[segment]]\nlength_min = 5.5\nlength_max = 6\ntheta_max = 1.5\nradius = 2\n"
    )
    robot = load_robot(str(file))
    assert robot.n == 2 and robot.name == "arm"
    assert robot.segments[1] == Segment(5.5, 6.0, 1.5, 2.0)


@pytest.mark.parametrize(
    ("text", "error"),
    [
        ("[[segment]\nlength_min = 1", FileFormatError),
        ("title = 'no segments'", RobotError),
        ("[[segment]]\nlength_min = 1\n", RobotError),
        ("[[segment]]\nlength_min = 1\nlength_max = 2\nstiffness = 3\n", RobotError),
        ("[[segment]]\nlength_min = 3\nlength_max = 2\n", RobotError),
        ("[[segment]]\nlength_min = nan\nlength_max = 2\n", RobotError),
    ],
)
def test_malformed_toml_is_rejected(tmp_path, text, error):
    """Syntax errors, missing tables or keys, unknown keys and bad limits are clear errors."""
    file = tmp_path / "bad.toml"
    file.write_text(text)
    with pytest.raises(error):
        robot_from_toml(file)


def test_missing_toml_file():
    """A missing file raises FileFormatError."""
    with pytest.raises(FileFormatError):
        robot_from_toml("/nonexistent/robot.toml")


def test_check_config(sim3):
    """Configurations of the wrong size, non-finite or outside the limits are rejected."""
    good = sim3.initial_config()
    np.testing.assert_array_equal(check_config(sim3, good), good)
    with pytest.raises(ConfigurationError):
        check_config(sim3, good[:-1])
    bad = good.copy()
    bad[0] = 10.0
    with pytest.raises(ConfigurationError):
        check_config(sim3, bad)
    bad = good.copy()
    bad[4] = math.nan
    with pytest.raises(ConfigurationError):
        check_config(sim3, bad)


def test_wrap_angle_range():
    """Angles wrap to (-pi, pi] and keep their value modulo 2 pi."""
    angles = np.array([-3 * math.pi, -math.pi, 0.0, math.pi, 4.0, 7.5])
    wrapped = wrap_angle(angles)
    assert np.all(wrapped > -math.pi) and np.all(wrapped <= math.pi)
    np.testing.assert_allclose(np.cos(wrapped), np.cos(angles), atol=1e-12)
    np.testing.assert_allclose(np.sin(wrapped), np.sin(angles), atol=1e-12)


def test_robot_needs_segments():
    """A robot without segments is rejected."""
    with pytest.raises(RobotError):
        Robot(())


ACTUATED = """
[[segment]]
length_min = 50.0
length_max = 100.0
[segment.actuation]
kind = "tendons"
count = 3
distance_mm = 8.0
offset_rad = 0.0
routing = "coupled"
extension = "motor"
[segment.limits]
max_velocity = 20.0
max_acceleration = 200.0
max_jerk = 5000.0
min_position = -40.0
max_position = 40.0

[[segment]]
length_min = 60.0
length_max = 120.0
[segment.actuation]
kind = "chambers"
angles_rad = [0.0, 1.0, 2.5, 4.0]
distance_mm = 6.0
routing = "independent"
extension = "tendons"
"""


def test_actuation_tables_are_parsed_and_round_trip(tmp_path):
    """[segment.actuation] and [segment.limits] are read, kept in to_dict and in to_toml."""
    file = tmp_path / "arm.toml"
    file.write_text(ACTUATED)
    robot = robot_from_toml(file)
    first, second = robot.segments
    assert first.actuation.count == 3 and first.actuation.routing == "coupled"
    np.testing.assert_allclose(first.actuation.angles, [0, 2 * math.pi / 3, 4 * math.pi / 3])
    assert first.limits.max_jerk == 5000.0 and first.limits.max_position == 40.0
    assert second.actuation.count == 4 and second.actuation.kind == "chambers"
    assert second.limits is None
    assert Robot.from_dict(robot.to_dict(), name="arm") == robot
    again = tmp_path / "again.toml"
    again.write_text(robot.to_toml())
    assert robot_from_toml(again).segments == robot.segments
    assert robot.to_dict()["segments"][0]["limits"]["min_position"] == -40.0
    assert "limits" not in robot.to_dict()["segments"][1]


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ("[segment.actuation]\ncount = 2\ndistance_mm = 8\n", "at least 3"),
        ("[segment.actuation]\nangles_rad = [0, 1]\ndistance_mm = 8\n", "at least 3"),
        ("[segment.actuation]\ndistance_mm = 0\n", "distance_mm must be positive"),
        ("[segment.actuation]\ndistance_mm = -2\n", "distance_mm must be positive"),
        ("[segment.actuation]\ndistance_mm = 8\nrouting = 'spiral'\n", "routing must be one of"),
        ("[segment.actuation]\ndistance_mm = 8\nkind = 'magnets'\n", "kind must be one of"),
        ("[segment.actuation]\ndistance_mm = 8\nextension = 'jet'\n", "extension must be one of"),
        ("[segment.actuation]\ndistance_mm = 8\nstiffness = 1\n", "unknown key"),
        ("[segment.actuation]\ncount = 3\n", "missing distance_mm"),
        ("[segment.actuation]\ndistance_mm = 8\nangles_rad = [0, 1, 1]\n", "distinct"),
        ("[segment.limits]\nmax_velocity = 1\nmax_acceleration = 2\n", "needs a [segment.act"),
        (
            "[segment.actuation]\ndistance_mm = 8\n[segment.limits]\nmax_velocity = 0\n"
            "max_acceleration = 2\n",
            "max_velocity must be positive",
        ),
        (
            "[segment.actuation]\ndistance_mm = 8\n[segment.limits]\nmax_velocity = 1\n"
            "max_acceleration = 2\nmax_jerk = -5\n",
            "max_jerk must be positive",
        ),
        (
            "[segment.actuation]\ndistance_mm = 8\n[segment.limits]\nmax_velocity = 1\n",
            "missing max_acceleration",
        ),
        (
            "[segment.actuation]\ndistance_mm = 8\n[segment.limits]\nmax_velocity = 1\n"
            "max_acceleration = 2\nmin_position = 3\n",
            "min_position must be <= 0",
        ),
    ],
)
def test_bad_actuation_tables_are_one_clear_error(tmp_path, table, message):
    """Too few actuators, non-positive distances or limits, unknown routing, kind or keys, and
    limits without actuation each raise RobotError saying what is wrong and where."""
    file = tmp_path / "bad.toml"
    file.write_text("[[segment]]\nlength_min = 50\nlength_max = 100\n" + table)
    with pytest.raises(RobotError, match="segment 1") as info:
        robot_from_toml(file)
    assert message in str(info.value)
