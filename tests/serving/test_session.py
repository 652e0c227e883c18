"""The steering session: same answers as an offline track, outcomes, resampling, recordings."""

from __future__ import annotations

import json
import os
import socket

import numpy as np
import pytest

from contiplan.errors import ConfigurationError, FileFormatError, InvalidInputError
from contiplan.io import read_result
from contiplan.kinematics.pcc import joint_points
from contiplan.metrics import deviations
from contiplan.obstacles.clearance import body_clearance
from contiplan.obstacles.loading import scene_from_dict
from contiplan.paths.path import Path
from contiplan.planners.registry import make_planner
from contiplan.scenarios import SIM3_PATHS
from contiplan.serving.session import Outcome, Session, check_record_path
from contiplan.viz.run import load_run

UP = np.array([0.0, 0.0, 1.0])


@pytest.mark.parametrize("planner", ["pahf", "pahf-refine"])
def test_steps_give_the_offline_track(sim3, planner):
    """Path3 point by point gives exactly the configurations of ``track``, and the same
    per-step tip errors and deviations (measured here independently of the planner)."""
    path = Path.from_pcc(sim3, SIM3_PATHS["Path3"], 2.0)
    offline = make_planner(planner, sim3).track(path)
    session = Session(sim3, planner)
    steps = session.step_many(path.points)
    configs = np.array([session.result().configs[0]] + [s.config for s in steps])
    assert np.array_equal(configs, offline.configs)
    assert [s.step for s in steps] == list(range(1, len(path) + 1))
    assert all(s.outcome == Outcome.OK for s in steps)
    np.testing.assert_allclose([s.deviation_mm for s in steps], offline.deviation_mm, atol=1e-12)
    np.testing.assert_allclose([s.tip_error_mm for s in steps], offline.tip_error_mm, atol=1e-12)


def test_a_returned_step_is_the_callers(sim3):
    """Writing into a step's configuration changes neither the session's state, its recording
    nor its next step."""
    path = Path.from_pcc(sim3, SIM3_PATHS["Path3"], 2.0)
    offline = make_planner("pahf-refine", sim3).track(path)
    session = Session(sim3, "pahf-refine")
    for point in path.points[:3]:
        session.step(point).config[:] = 1e3
    np.testing.assert_array_equal(session.config, offline.configs[3])
    np.testing.assert_array_equal(session.step(path.points[3]).config, offline.configs[4])
    np.testing.assert_array_equal(session.result().configs, offline.configs[:5])


def test_follow_resamples_a_stream_as_track_resamples_a_csv_path(sim3):
    """A polyline given whole gives exactly the points and configurations of the offline run of
    that CSV path; given in two pieces (the boundary a vertex on a multiple of the step), each
    resampled from the last path point, the same points up to rounding."""
    start = joint_points(sim3.initial_config())[-1]
    vertices = start + np.array([[0, 0, 0], [0, 0, 6], [8, 0, 6], [8, 5, 9.0]])
    path = Path.from_polyline(sim3, vertices, 2.0)
    offline = make_planner("pahf", sim3).track(path)
    session = Session(sim3, "pahf")
    steps = session.follow(vertices)
    np.testing.assert_array_equal([s.target for s in steps], path.points)
    assert np.array_equal(session.result().configs, offline.configs)
    assert session.follow([vertices[-1]]) == []  # zero length: no step
    session.reset()
    pieces = session.follow(vertices[:3]) + session.follow(vertices[3:])
    np.testing.assert_allclose([s.target for s in pieces], path.points, rtol=0, atol=1e-12)


def test_toward_advances_one_step_at_a_time(sim3):
    """toward() lays points step_mm apart on the line to the target, then the target itself."""
    session = Session(sim3, "pahf", step_mm=2.0)
    start = session.last_point
    goal = start + np.array([3.0, 0.0, 4.0])  # 5 mm away
    first = session.toward(goal)
    np.testing.assert_allclose(first.target, start + 0.4 * (goal - start))
    second = session.toward(goal)
    np.testing.assert_allclose(np.linalg.norm(second.target - first.target), 2.0)
    assert np.array_equal(session.toward(goal).target, goal)
    assert session.toward(goal) is None
    assert session.steps == 3


def test_a_limit_is_reported_and_the_session_goes_on(sim3, tmp_path):
    """Targets straight up beyond the robot's reach give LIMIT with the segments at
    length_max; the session keeps stepping, and the recording says which step missed first."""
    session = Session(sim3, "pahf")
    top = session.last_point
    steps = session.step_many([top + 2.0 * k * UP for k in range(1, 101)])
    assert steps[0].outcome == Outcome.OK
    missed = [s for s in steps if s.outcome != Outcome.OK]
    assert missed and all(s.outcome == Outcome.LIMIT for s in missed)
    # No configuration reaches above the base by more than the sum of length_max.
    reach = 1 + int(np.sum(sim3.length_max - sim3.length_min) // 2)
    assert {s.step for s in steps[reach - 1 :]} <= {s.step for s in missed}
    assert all(s.limits for s in missed) and (3, "length_max") in missed[0].limits
    assert missed[-1].tip_error_mm > 1.0
    out = session.record(tmp_path / "limit.json")
    data = read_result(out)
    assert len(data["configs"]) == 101
    assert data["status"].startswith(f"{len(missed)} of 100 steps missed their point; the first, "
                                      f"step {missed[0].step}")  # fmt: skip
    np.testing.assert_allclose(
        data["deviation_mm"], deviations(np.array(data["configs"]), data["path_points"]), atol=1e-9
    )


def test_obstacles_block_a_target_and_report_clearance(sim3, tmp_path):
    """A target inside a sphere is BLOCKED and not taken; other steps report the body's
    clearance as body_clearance computes it; the recording holds the scene and clearances, and
    keeps the refused target (where, how deep, after which step) without a configuration."""
    scene = scene_from_dict(
        {"safe_distance": 2.0, "sphere": [{"center": [0.0, 0.0, 200.0], "radius": 10.0}]}
    )
    session = Session(sim3, "pahf", scene=scene)
    top = session.last_point
    step = session.step(top + 2.0 * UP)
    assert step.outcome == Outcome.OK
    assert step.clearance_mm == pytest.approx(body_clearance(sim3, step.config, scene))
    blocked = session.step([0.0, 0.0, 195.0])
    assert blocked.outcome == Outcome.BLOCKED
    assert blocked.step == 1 and np.array_equal(blocked.config, step.config)
    after = session.step(top + 4.0 * UP)
    assert after.step == 2 and after.outcome == Outcome.OK
    result = session.result()
    assert len(result.configs) == 3 and len(result.path_points) == 2
    assert result.extra["clearance_mm"] == pytest.approx([step.clearance_mm, after.clearance_mm])
    # 5 mm inside the sphere's surface, less the tip's radius
    (refused,) = result.extra["refused_targets"]
    assert refused["after_step"] == 1 and refused["target"] == [0.0, 0.0, 195.0]
    assert refused["reason"] == "blocked"
    assert refused["clearance_mm"] == pytest.approx(-5.0 - sim3.radius[-1])
    assert result.stop.step == 2 and result.stop.reason == Outcome.BLOCKED
    assert "1 target(s) refused as blocked" in result.status
    data = read_result(session.record(tmp_path / "blocked.json"))
    assert data["refused_targets"] == [refused] and data["stop"]["reason"] == "blocked"
    assert len(data["configs"]) == 3
    session.reset()
    assert "refused_targets" in session.result().extra
    assert session.result().extra["refused_targets"] == []
    assert session.result().status == "ok"


def test_bad_targets_and_options_are_refused(sim3):
    """NaN, inf, booleans, wrong lengths, a robot mismatch, options for an object planner."""
    session = Session(sim3, "pahf")
    for bad in ([1.0, 2.0], [0.0, 0.0, float("nan")], [0.0, float("inf"), 1.0], [True, 0, 0],
                "abc", [[1, 2, 3]], None):  # fmt: skip
        with pytest.raises(ConfigurationError):
            session.step(bad)
    with pytest.raises(ConfigurationError):
        session.step_many([])
    with pytest.raises(ConfigurationError):
        session.reset([1.0, 2.0])
    assert session.steps == 0
    with pytest.raises(InvalidInputError, match="another robot"):
        Session("proto2", make_planner("pahf", sim3))
    with pytest.raises(InvalidInputError, match="params"):
        Session(sim3, make_planner("pahf", sim3), params={"iv": [0, 0, 0]})


def test_max_steps_bounds_a_session(sim3):
    session = Session(sim3, "pahf", max_steps=3)
    top = session.last_point
    session.step_many([top + 1.0 * UP, top + 2.0 * UP, top + 3.0 * UP])
    with pytest.raises(InvalidInputError, match="reset"):
        session.step(top + 4.0 * UP)
    session.reset()
    assert session.step(top + 1.0 * UP).step == 1


def test_refused_targets_count_toward_max_steps(sim3):
    """Blocked targets are kept too, so they are bounded like steps."""
    scene = scene_from_dict(
        {"safe_distance": 2.0, "sphere": [{"center": [0.0, 0.0, 200.0], "radius": 10.0}]}
    )
    session = Session(sim3, "pahf", scene=scene, max_steps=3)
    top = session.last_point
    session.step(top + 1.0 * UP)
    assert session.step([0.0, 0.0, 195.0]).outcome == Outcome.BLOCKED
    assert session.step([0.0, 0.0, 196.0]).outcome == Outcome.BLOCKED
    with pytest.raises(InvalidInputError, match="reset"):
        session.step([0.0, 0.0, 197.0])
    assert len(session.result().extra["refused_targets"]) == 2


def test_recording_is_a_result_file_the_viewer_reads(sim3, tmp_path):
    session = Session(sim3, "pahf-refine")
    path = Path.from_pcc(sim3, SIM3_PATHS["Path1"], 2.0)
    session.step_many(path.points)
    out = session.record(tmp_path / "run.json")
    run = load_run(out)
    assert run.steps == len(path) and run.status == "ok"
    np.testing.assert_array_equal(run.path_points, path.points)
    assert run.planner == "pahf-refine"
    assert not [name for name in os.listdir(tmp_path) if name.endswith(".tmp")]


def test_record_paths_other_than_regular_files_are_refused(tmp_path):
    """A new name or a regular file is accepted; a folder, a link, a FIFO, a socket, a device,
    a missing folder or an empty name is not (and is left as it was)."""
    new = tmp_path / "new.json"
    assert check_record_path(new) == new
    regular = tmp_path / "old.json"
    regular.write_text("x")
    assert check_record_path(str(regular)) == regular
    link = tmp_path / "link.json"
    link.symlink_to(regular)
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    unix = socket.socket(socket.AF_UNIX)
    unix.bind(str(tmp_path / "sock"))
    try:
        for bad in (tmp_path, link, fifo, tmp_path / "sock", "/dev/null"):
            with pytest.raises(FileFormatError, match=r"not a regular file|symbolic link"):
                check_record_path(bad)
    finally:
        unix.close()
    for bad in (tmp_path / "missing" / "r.json", "", "a\0b", 5):
        with pytest.raises(FileFormatError):
            check_record_path(bad)
    assert link.is_symlink() and regular.read_text() == "x"


def test_actuator_positions_follow_the_actuator_map(tmp_path):
    """A robot with actuation tables reports, every step, ActuatorMap's positions of the step's
    configuration under its names; zero at C_init; a robot without tables reports none."""
    from contiplan.actuators import ActuatorMap

    robot_file = os.path.join(os.path.dirname(__file__), "../../examples/robots/sim3_tendons.toml")
    session = Session(robot_file, "pahf")
    amap = ActuatorMap.from_robot(session.robot)
    assert session.actuator_names == amap.names
    np.testing.assert_allclose(session.actuators(session.config), 0.0, atol=1e-12)
    step = session.step(session.last_point + np.array([0.0, 1.0, 2.0]))
    np.testing.assert_allclose(step.actuators, amap.positions(step.config))
    assert Session("sim3", "pahf").step([0, 0, 172.0]).actuators.shape == (0,)


def test_the_recording_stop_is_the_first_miss(sim3):
    session = Session(sim3, "pahf")
    top = session.last_point
    steps = session.step_many([top + 2.0 * k * UP for k in range(1, 101)])
    first = next(s for s in steps if s.outcome != Outcome.OK)
    stop = session.result().stop
    assert stop.step == first.step and stop.reason == Outcome.LIMIT
    assert stop.limits == first.limits
    assert session.result().to_dict()["stop"]["step"] == first.step


def test_the_recording_stop_is_a_refused_target_when_it_came_first(sim3):
    """A blocked target before the first missed step is the stop (the step it would have
    been); after it, the missed step stays the stop and the status names both."""
    scene = scene_from_dict(
        {"safe_distance": 2.0, "sphere": [{"center": [40.0, 0.0, 170.0], "radius": 5.0}]}
    )
    session = Session(sim3, "pahf", scene=scene)
    top = session.last_point
    session.step(top + 2.0 * UP)
    assert session.step([40.0, 0.0, 170.0]).outcome == Outcome.BLOCKED
    steps = session.step_many([top + 2.0 * k * UP for k in range(2, 101)])
    assert any(s.outcome == Outcome.LIMIT for s in steps)
    result = session.result()
    assert result.stop == (2, Outcome.BLOCKED, ())
    assert "missed their point" in result.status and "refused as blocked" in result.status
    session.reset()
    steps = session.step_many([top + 2.0 * k * UP for k in range(1, 101)])
    first = next(s for s in steps if s.outcome != Outcome.OK)
    assert session.step([40.0, 0.0, 170.0]).outcome == Outcome.BLOCKED
    assert session.result().stop.step == first.step


TENDONS = os.path.join(os.path.dirname(__file__), "../../examples/robots/sim3_tendons.toml")


def test_setpoints_reach_the_steps_positions_within_the_limits():
    """Set-points (1 ms cycle) move from C_init to the step's actuator positions, with finite-
    difference velocities and accelerations within the robot's limits, and arrive."""
    session = Session(TENDONS, "pahf")
    step = session.step(session.last_point + np.array([0.0, 1.0, 2.0]))
    points = session.setpoints(3000)
    positions = np.array([np.zeros(len(step.actuators))] + [p.positions for p in points])
    limits = session._actuators.limits
    velocity = np.diff(positions, axis=0) / 0.001
    acceleration = np.diff(velocity, axis=0) / 0.001
    assert np.all(np.abs(velocity) <= limits.max_velocity * (1 + 1e-6))
    assert np.all(np.abs(acceleration) <= limits.max_acceleration * (1 + 1e-3) + 1e-6)
    assert points[-1].reached
    np.testing.assert_allclose(points[-1].positions, step.actuators, atol=1e-9)
    with pytest.raises(InvalidInputError, match="max_velocity"):
        Session("sim3", "pahf").setpoints()
    with pytest.raises(InvalidInputError, match="cycles"):
        session.setpoints(0)


def test_positions_beyond_an_actuator_limit_are_named_and_not_set_points(tmp_path):
    """With segment 1's max_position at 1 mm, the step that lengthens it past that names its
    actuators beyond the limit, and the set-points stay at the last step within the limits."""
    with open(TENDONS) as source:
        text = source.read().replace("max_position = 160.0", "max_position = 1.0", 1)
    robot = tmp_path / "tight.toml"
    robot.write_text(text)
    session = Session(robot, "pahf")
    steps = session.step_many([session.last_point + 2.0 * k * UP for k in range(1, 11)])
    first = next(i for i, s in enumerate(steps) if s.outside_limits)
    assert first > 0 and "seg1_extension" in steps[first].outside_limits
    assert all(steps[first].actuators[session.actuator_names.index(n)] > 1.0
               for n in steps[first].outside_limits)  # fmt: skip
    assert all(s.outside_limits for s in steps[first:])  # segment 1 only grows on this path
    np.testing.assert_allclose(session.setpoints(5000)[-1].positions, steps[first - 1].actuators,
                               atol=1e-9)  # fmt: skip


def test_a_recording_is_read_by_plot_animate_and_trajectory(tmp_path):
    """The commands that take result files take a session's recording."""
    from contiplan.cli import main

    session = Session(TENDONS, "pahf")
    session.follow([session.last_point + np.array([10.0, 0.0, 12.0])])
    out = session.record(tmp_path / "rec.json")
    assert main(["plot", str(out), "--out", str(tmp_path / "rec.png")]) == 0
    assert main(["animate", str(out), "--out", str(tmp_path / "rec.gif"), "--max-frames", "3"]) == 0
    assert (
        main(["trajectory", str(out), "--robot", TENDONS, "--out", str(tmp_path / "t.json")]) == 0
    )
    trajectory = json.loads((tmp_path / "t.json").read_text())
    assert trajectory["joint_names"] == list(session.actuator_names)
    assert (tmp_path / "rec.png").stat().st_size > 0 and (tmp_path / "rec.gif").stat().st_size > 0
