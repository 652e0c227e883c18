"""The [calibration] and [segment.calibration] tables of a robot TOML."""

from __future__ import annotations

import pytest

from contiplan.errors import RobotError
from contiplan.kinematics.robot import robot_from_toml

SEGMENT = """
[[segment]]
length_min = 100.0
length_max = 100.0
[segment.actuation]
distance_mm = 4.5
extension = "none"
"""
TABLE = """[segment.calibration]
distance_mm = 4.0
stiffness_mm2 = 9.0
slack_mm = [0.1, -0.2, 0.3]
"""
FRAME = """[calibration]
frame_rotation_rad = [0.0, 0.1, 3.0]
frame_translation_mm = [1.0, 2.0, 3.0]
marker_mm = [0.0, 0.0, 5.0]
"""


def _read(tmp_path, text: str):
    path = tmp_path / "robot.toml"
    path.write_text(text)
    return robot_from_toml(path)


def test_tables_are_read_and_written_back(tmp_path):
    robot = _read(tmp_path, FRAME + SEGMENT + TABLE + SEGMENT + TABLE)
    assert robot.calibration.marker_mm == (0.0, 0.0, 5.0)
    assert robot.segments[1].calibration.slack_mm == (0.1, -0.2, 0.3)
    assert robot.segments[0].calibration.hysteresis_rad == 0.0
    assert _read(tmp_path, robot.to_toml()) == robot


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (FRAME + SEGMENT + TABLE + SEGMENT, "every segment or none"),
        (SEGMENT + TABLE.replace("[0.1, -0.2, 0.3]", "[0.1, 0.2]"), "one slack_mm entry per"),
        (SEGMENT + TABLE.replace("9.0", "-1.0"), "stiffness_mm2 must be positive"),
        (SEGMENT + TABLE + "gain = 2.0\n", "unknown key"),
        (SEGMENT + TABLE.replace("distance_mm = 4.0\n", ""), "missing distance_mm"),
        (FRAME.replace("marker_mm", "marker") + SEGMENT, "keys among"),
        (FRAME.replace("[0.0, 0.0, 5.0]", "[0.0, 5.0]") + SEGMENT, "must have 3 entries"),
        (
            SEGMENT.replace('[segment.actuation]\ndistance_mm = 4.5\nextension = "none"\n', "")
            + TABLE,
            "needs a",
        ),
    ],
)
def test_bad_tables_name_the_problem(tmp_path, text, message):
    with pytest.raises(RobotError, match=message):
        _read(tmp_path, text)
