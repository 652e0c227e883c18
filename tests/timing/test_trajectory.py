"""Time-optimal trajectories: limits kept at every sample, planned configurations passed in
order, rest at both ends, and the errors of plans that cannot be timed."""

from __future__ import annotations

import numpy as np
import pytest

from contiplan.actuators import ActuatorMap
from contiplan.errors import ActuatorLimitError, RobotError, TrajectoryError
from contiplan.kinematics.robot import load_robot
from contiplan.timing import time_optimal_trajectory, trajectory_from_result

from .conftest import with_limits

RELATIVE = 1e-6


def _divided(values: np.ndarray, times: np.ndarray) -> np.ndarray:
    """First divided differences of samples (s, a) at times (s,): (s-1, a)."""
    return np.diff(values, axis=0) / np.diff(times)[:, None]


def _second_divided(values: np.ndarray, times: np.ndarray) -> np.ndarray:
    """2 f[t0, t1, t2]: equals f''(xi) somewhere in [t0, t2], for uneven times; (s-2, a)."""
    slopes = _divided(values, times)
    return 2 * np.diff(slopes, axis=0) / (times[2:] - times[:-2])[:, None]


@pytest.fixture(scope="module", params=["jerk", "no jerk"])
def timed(request, tendon_sim3, path3_plan):
    """The Path3 plan timed with the example's jerk limit and without one."""
    robot = tendon_sim3 if request.param == "jerk" else with_limits(tendon_sim3, max_jerk=None)
    return robot, trajectory_from_result(path3_plan, robot, rate_hz=100.0)


def test_every_sample_keeps_every_limit(timed):
    """Finite differences of the sampled positions (and accelerations) stay within the velocity,
    acceleration (and jerk) limits, as do the sampled velocities and accelerations."""
    robot, t = timed
    limits = t.limits
    assert t.jerk_limited == (robot.segments[0].limits.max_jerk is not None)
    assert np.all(np.abs(t.velocities_mm_s) <= limits.max_velocity * (1 + RELATIVE))
    assert np.all(np.abs(t.accelerations_mm_s2) <= limits.max_acceleration * (1 + RELATIVE))
    velocity = _divided(t.positions_mm, t.time_s)
    assert np.all(np.abs(velocity) <= limits.max_velocity * (1 + RELATIVE))
    acceleration = _second_divided(t.positions_mm, t.time_s)
    assert np.all(np.abs(acceleration) <= limits.max_acceleration * (1 + RELATIVE))
    if t.jerk_limited:
        jerk = _divided(t.accelerations_mm_s2, t.time_s)
        assert np.all(np.abs(jerk) <= limits.max_jerk * (1 + RELATIVE))
    assert np.all(t.positions_mm <= limits.max_position) and np.all(
        t.positions_mm >= limits.min_position
    )
    # the limits bind somewhere: the motion is as fast as they allow, not needlessly slow
    assert t.peak_velocity_fraction.max() > 0.99


def test_planned_configurations_are_passed_in_order(timed, path3_plan):
    """Each planned configuration is a sample, at increasing times, and the step index of the
    samples never goes back; the samples there are the planned positions and configurations."""
    robot, t = timed
    planned = np.array(path3_plan["configs"])
    amap = ActuatorMap.from_robot(robot)
    assert len(t.step_times_s) == len(planned)
    assert np.all(np.diff(t.step_times_s) > 0)
    at = np.searchsorted(t.time_s, t.step_times_s)
    np.testing.assert_array_equal(t.time_s[at], t.step_times_s)
    np.testing.assert_allclose(t.positions_mm[at], amap.positions(planned), atol=1e-9)
    n = robot.n
    for got, want in zip(t.configs[at], planned, strict=True):
        np.testing.assert_allclose(got[:n], want[:n], atol=1e-9)
        np.testing.assert_allclose(
            got[2 * n :] * np.exp(1j * got[n : 2 * n]),
            want[2 * n :] * np.exp(1j * want[n : 2 * n]),
            atol=1e-9,
        )
    np.testing.assert_array_equal(t.step[at], np.arange(len(planned)))
    assert np.all(np.diff(t.step) >= 0)
    np.testing.assert_allclose(t.tips_mm[at[1:]], path3_plan["path_points"], atol=1e-6)


def test_actuators_move_monotonically_between_planned_positions(timed, path3_plan):
    """Between two consecutive planned configurations every actuator stays between its two
    planned positions: no overshoot and no back-and-forth between steps."""
    robot, t = timed
    planned = ActuatorMap.from_robot(robot).positions(np.array(path3_plan["configs"]))
    for k in range(len(planned) - 1):
        between = t.positions_mm[
            (t.time_s >= t.step_times_s[k]) & (t.time_s <= t.step_times_s[k + 1])
        ]
        low = np.minimum(planned[k], planned[k + 1]) - 1e-9
        high = np.maximum(planned[k], planned[k + 1]) + 1e-9
        assert np.all((between >= low) & (between <= high)), k


def test_rest_to_rest_at_the_rate(timed):
    """The motion starts and ends at rest (and, jerk-limited, without acceleration); between
    the planned instants samples come at the rate; the duration is at least the travel bound."""
    _, t = timed
    for row in (0, -1):
        np.testing.assert_allclose(t.velocities_mm_s[row], 0.0, atol=1e-9)
        if t.jerk_limited:
            np.testing.assert_allclose(t.accelerations_mm_s2[row], 0.0, atol=1e-9)
    uniform = np.arange(int(t.duration_s * 100) + 1) / 100
    near_step = np.min(np.abs(uniform[:, None] - t.step_times_s[None]), axis=1) <= 0.25 / 100
    assert np.all(np.isin(uniform[~near_step], t.time_s))
    assert len(t.time_s) == np.count_nonzero(~near_step) + len(np.unique(t.step_times_s))
    # step_bound >= travel_bound holds exactly; in floating point they are two sums in different
    # orders, equal to round-off where one actuator sets every step's time (as here)
    assert t.duration_s >= t.step_bound_s >= t.travel_bound_s * (1 - 1e-12) > 0


def test_position_limit_is_an_error_naming_actuator_step_and_value(tendon_sim3, path3_plan):
    """A plan that needs an actuator past max_position raises ActuatorLimitError for the first
    such step, naming the actuator and the value the map gives."""
    robot = with_limits(tendon_sim3, max_position=20.0)
    planned = np.array(path3_plan["configs"])
    positions = ActuatorMap.from_robot(robot).positions(planned)
    step, actuator = np.argwhere(positions > 20.0 + 1e-9)[0]
    with pytest.raises(ActuatorLimitError) as info:
        trajectory_from_result(path3_plan, robot)
    error = info.value
    assert (error.step, error.limit) == (step, 20.0)
    assert error.actuator == ActuatorMap.from_robot(robot).names[actuator]
    assert error.value == pytest.approx(positions[step, actuator])
    assert f"step {step}" in str(error) and error.actuator in str(error)


def test_early_stopped_result_is_timed_to_its_last_step(tendon_sim3, path3_plan):
    """A result that stopped early is timed through all its configurations and says so."""
    stopped = dict(path3_plan, configs=path3_plan["configs"][:21], status="stopped at step 20")
    t = trajectory_from_result(stopped, tendon_sim3)
    assert not t.completed and "stopped early" in t.status and "step 20" in t.status
    assert len(t.step_times_s) == 21 and t.step[-1] == 20
    whole = trajectory_from_result(path3_plan, tendon_sim3)
    assert whole.completed and whole.status == "ok"


def test_result_of_another_robot_is_refused(tendon_sim3, path3_plan):
    """A result planned for other segment limits is a TrajectoryError naming both robots."""
    other = dict(path3_plan, robot={"name": "proto2", **load_robot("proto2").to_dict()})
    with pytest.raises(TrajectoryError, match="proto2"):
        trajectory_from_result(other, tendon_sim3)
    longer = load_robot("sim3").to_dict()
    longer["segments"][2]["length_max"] = 130.0
    with pytest.raises(TrajectoryError, match="length_max"):
        trajectory_from_result(dict(path3_plan, robot=longer), tendon_sim3)


def test_robots_without_tables_or_length_actuation(tendon_sim3, path3_plan):
    """No actuation, or no limits, or a length change of a segment without length actuation,
    are errors (RobotError for the missing actuation, else TrajectoryError)."""
    configs = np.array(path3_plan["configs"])
    with pytest.raises(RobotError, match=r"has no \[segment\.actuation\]"):
        time_optimal_trajectory(load_robot("sim3"), configs)
    from contiplan.kinematics.robot import Robot, Segment

    table = tendon_sim3.segments[0].actuation.to_dict()
    bare = Robot(
        tuple(Segment(s.length_min, s.length_max, actuation=table) for s in tendon_sim3.segments)
    )
    with pytest.raises(TrajectoryError, match=r"no \[segment\.limits\]"):
        time_optimal_trajectory(bare, configs)
    fixed = Robot(
        tuple(
            Segment(
                s.length_min, s.length_max, actuation=dict(table, extension="none"), limits=s.limits
            )
            for s in tendon_sim3.segments
        )
    )
    with pytest.raises(TrajectoryError, match="no length actuation"):
        time_optimal_trajectory(fixed, configs)
    with pytest.raises(TrajectoryError, match="rate"):
        time_optimal_trajectory(tendon_sim3, configs, rate_hz=0.0)


def test_a_plan_that_does_not_move(tendon_sim3):
    """Repeated start configurations give one sample at rest, duration 0."""
    start = tendon_sim3.initial_config()
    t = time_optimal_trajectory(tendon_sim3, np.array([start, start, start]))
    assert t.duration_s == 0.0 and len(t.time_s) == 1
    np.testing.assert_array_equal(t.step_times_s, 0.0)
    assert t.step[0] == 2


def test_two_configurations_without_jerk_limit_is_bang_bang(tendon_sim3):
    """One extension step of D mm: the fastest rest-to-rest move is triangular
    (2 sqrt(D / a)) or trapezoidal (D / v + v / a); toppra's time is within 1 %."""
    robot = with_limits(tendon_sim3, max_jerk=None)
    start = robot.initial_config()
    for extension in (4.0, 30.0):
        end = start.copy()
        end[0] += extension
        t = time_optimal_trajectory(robot, np.array([start, end]), rate_hz=1000.0)
        v, a = 20.0, 200.0
        best = 2 * np.sqrt(extension / a) if extension < v * v / a else extension / v + v / a
        assert best <= t.duration_s <= best * 1.01


def test_one_step_with_jerk_limit_is_the_s_curve(tendon_sim3):
    """One extension step of 30 mm reaching every limit: the fastest rest-to-rest S-curve takes
    D / v + v / a + a / j (closed form); ruckig's time matches it."""
    start = tendon_sim3.initial_config()
    end = start.copy()
    end[0] += 30.0
    t = time_optimal_trajectory(tendon_sim3, np.array([start, end]), rate_hz=1000.0)
    v, a, j = 20.0, 200.0, 5000.0
    assert t.jerk_limited
    assert t.duration_s == pytest.approx(30.0 / v + v / a + a / j, rel=1e-9)


def test_independent_chambers_without_extension_motor():
    """proto2 with four independent chambers a segment: a PAHF plan on P1P2 is timed within its
    limits and passes through every planned configuration."""
    from contiplan.paths.path import Path
    from contiplan.planners.pahf import PAHF
    from contiplan.scenarios import PROTO2_PATHS

    from .conftest import EXAMPLES

    robot = load_robot(str(EXAMPLES / "proto2_chambers.toml"))
    plan = PAHF(robot, iv=(0.0, 0.0, 0.0)).track(Path.from_pcc(robot, PROTO2_PATHS["P1P2"]))
    t = time_optimal_trajectory(robot, plan.configs)
    assert t.joint_names[0] == "seg1_chamber1" and len(t.joint_names) == 8 and not t.jerk_limited
    at = np.searchsorted(t.time_s, t.step_times_s)
    np.testing.assert_allclose(
        t.positions_mm[at], ActuatorMap.from_robot(robot).positions(plan.configs), atol=1e-9
    )
    velocity = _divided(t.positions_mm, t.time_s)
    assert np.all(np.abs(velocity) <= t.limits.max_velocity * (1 + RELATIVE))
