"""Trajectory files: the JSON fields, the CSV columns, and the MCAP read back equal to the JSON."""

from __future__ import annotations

import json

import numpy as np
import pytest

from contiplan.errors import InvalidInputError
from contiplan.export import TRAJECTORY_FORMAT, read_trajectory, write_trajectory
from contiplan.export.rosbag import read_mcap
from contiplan.timing import trajectory_from_result

from ..timing.conftest import path3_plan, tendon_sim3  # noqa: F401 (fixtures)


@pytest.fixture(scope="module")
def files(tmp_path_factory, tendon_sim3, path3_plan):  # noqa: F811
    """The Path3 trajectory written as JSON, CSV and MCAP."""
    folder = tmp_path_factory.mktemp("trajectory")
    t = trajectory_from_result(path3_plan, tendon_sim3, rate_hz=50.0)
    for suffix in ("json", "csv", "mcap"):
        write_trajectory(folder / f"t.{suffix}", t, tendon_sim3, 50.0, {"planner": "pahf"})
    return t, folder


def test_json_has_the_joint_trajectory_fields(files):
    """joint_names, points with positions/velocities/accelerations/time_from_start (mm, s),
    configuration, tip and step per point, duration and peak fractions per actuator."""
    t, folder = files
    data = read_trajectory(folder / "t.json")
    assert data["format"] == TRAJECTORY_FORMAT
    assert data["joint_names"] == list(t.joint_names)
    assert len(data["points"]) == len(t.time_s)
    point = data["points"][7]
    np.testing.assert_array_equal(point["positions"], t.positions_mm[7])
    np.testing.assert_array_equal(point["velocities"], t.velocities_mm_s[7])
    np.testing.assert_array_equal(point["accelerations"], t.accelerations_mm_s2[7])
    assert point["time_from_start"] == t.time_s[7] and point["step"] == t.step[7]
    assert len(point["config"]) == 9 and len(point["tip"]) == 3
    assert data["duration_s"] == t.duration_s and data["completed"]
    assert data["step_times_s"] == t.step_times_s.tolist()
    peaks = data["peak_velocity_fraction"]
    assert set(peaks) == set(t.joint_names) and max(peaks.values()) <= 1 + 1e-6
    assert data["limits"]["seg1_tendon1"]["max_velocity"] == 20.0
    assert data["robot"]["segments"][0]["actuation"]["count"] == 3


def test_csv_has_time_then_one_column_per_actuator(files):
    """The CSV header is time_s and the actuator names; rows are the samples in mm."""
    t, folder = files
    lines = (folder / "t.csv").read_text().splitlines()
    assert lines[0].split(",") == ["time_s", *t.joint_names]
    table = np.array([[float(v) for v in line.split(",")] for line in lines[1:]])
    np.testing.assert_array_equal(table[:, 0], t.time_s)
    np.testing.assert_array_equal(table[:, 1:], t.positions_mm)


def test_mcap_reads_back_equal_to_the_json(files):
    """The MCAP's JointTrajectory and JointStates, read without ROS, are the JSON's points in
    m and m/s, at the same times."""
    _, folder = files
    data = json.loads((folder / "t.json").read_text())
    bag = read_mcap(folder / "t.mcap")
    assert bag["joint_names"] == data["joint_names"]
    points = data["points"]
    assert len(bag["trajectory"]) == len(points)
    for mine, theirs in zip(bag["trajectory"], points, strict=True):
        for key in ("positions", "velocities", "accelerations"):
            np.testing.assert_allclose(
                np.array(mine[key]) * 1e3, theirs[key], rtol=1e-12, atol=1e-12
            )
        assert mine["time_from_start"] == pytest.approx(theirs["time_from_start"], abs=1e-9)
    states = bag["joint_states"]
    np.testing.assert_allclose(states["time_s"], [p["time_from_start"] for p in points], atol=1e-9)
    np.testing.assert_allclose(
        states["position"] * 1e3, [p["positions"] for p in points], atol=1e-12
    )
    np.testing.assert_allclose(
        states["velocity"] * 1e3, [p["velocities"] for p in points], atol=1e-12
    )


def test_unknown_suffix_writes_nothing(files, tmp_path):
    """Another suffix is an InvalidInputError and no file appears."""
    t, _ = files
    with pytest.raises(InvalidInputError, match=r"\.json, \.csv or \.mcap"):
        write_trajectory(tmp_path / "t.txt", t, None, 100.0)
    assert not list(tmp_path.iterdir())
