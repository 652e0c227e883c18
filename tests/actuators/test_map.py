"""The configuration <-> actuator map: closed forms, round trips, the robot's tables."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from contiplan.actuators import ActuatorMap
from contiplan.errors import ConfigurationError, RobotError
from contiplan.kinematics.robot import Robot, Segment

LIMITS = {"max_velocity": 20.0, "max_acceleration": 200.0, "min_position": -40.0}


def _robot(n: int = 3, **actuation) -> Robot:
    table = {"distance_mm": 8.0, **actuation}
    segments = tuple(
        Segment(50.0 + 10 * i, 100.0 + 20 * i, actuation=table, limits=LIMITS) for i in range(n)
    )
    return Robot(segments, name="tendon3")


def _config(lengths, phis, thetas) -> np.ndarray:
    return np.concatenate([lengths, phis, thetas]).astype(float)


def test_names_follow_the_issue():
    """Names are seg{i}_tendon{j} then seg{i}_extension per segment; chambers name chambers."""
    amap = ActuatorMap.from_robot(_robot(2))
    assert amap.names == (
        "seg1_tendon1", "seg1_tendon2", "seg1_tendon3", "seg1_extension",
        "seg2_tendon1", "seg2_tendon2", "seg2_tendon3", "seg2_extension",
    )  # fmt: skip
    chambers = ActuatorMap.from_robot(_robot(1, kind="chambers", count=4, extension="tendons"))
    assert chambers.names == tuple(f"seg1_chamber{j}" for j in range(1, 5))


def test_single_bent_segment_tendons_sum_to_zero():
    """Three evenly spaced tendons of a bent segment at its initial length change by
    -d theta cos(phi - beta_j), which sum to zero."""
    robot = _robot(1, extension="tendons")
    amap = ActuatorMap.from_robot(robot)
    phi, theta = 0.7, 1.1
    positions = amap.positions(_config([50.0], [phi], [theta]))
    beta = 2 * math.pi * np.arange(3) / 3
    np.testing.assert_allclose(positions, -8.0 * theta * np.cos(phi - beta), atol=1e-12)
    assert abs(positions.sum()) < 1e-12


def test_coupled_distal_tendon_through_bent_proximal_segment():
    """A segment-2 tendon, routed through a bent segment 1, takes up both segments' lengths and
    segment 1's bending at its own angle; independent routing sees segment 2 only."""
    phi1, theta1, phi2, theta2 = 0.3, 0.9, -2.0, 0.4
    config = _config([70.0, 75.0], [phi1, phi2], [theta1, theta2])
    offset = 0.25
    beta = offset + 2 * math.pi * np.arange(3) / 3
    coupled = ActuatorMap.from_robot(_robot(2, offset_rad=offset)).positions(config)
    bending = 8.0 * theta1 * np.cos(phi1 - beta) + 8.0 * theta2 * np.cos(phi2 - beta)
    expected = (70 - 50) + (75 - 60) - bending
    np.testing.assert_allclose(coupled[4:7], expected, atol=1e-12)
    np.testing.assert_allclose(coupled[[3, 7]], [20.0, 15.0], atol=1e-12)  # extension motors
    independent = ActuatorMap.from_robot(_robot(2, offset_rad=offset, routing="independent"))
    np.testing.assert_allclose(
        independent.positions(config)[4:7], 15 - 8.0 * theta2 * np.cos(phi2 - beta), atol=1e-12
    )


def test_initial_configuration_is_zero():
    """Every actuator is at 0 in C_init."""
    robot = _robot(3)
    amap = ActuatorMap.from_robot(robot)
    np.testing.assert_array_equal(amap.positions(robot.initial_config()), 0)


@st.composite
def _case(draw):
    n = draw(st.integers(1, 3))
    actuation = {
        "count": draw(st.integers(3, 6)),
        "offset_rad": draw(st.floats(-math.pi, math.pi)),
        "routing": draw(st.sampled_from(["coupled", "independent"])),
        "extension": draw(st.sampled_from(["motor", "tendons", "none"])),
        "kind": draw(st.sampled_from(["tendons", "chambers"])),
    }
    robot = _robot(n, **actuation)
    m = draw(st.integers(1, 5))
    unit = st.floats(0.0, 1.0)
    rows = [[draw(unit) for _ in range(3 * n)] for _ in range(m)]
    fractions = np.array(rows)
    lower = np.concatenate([robot.length_min, np.full(n, -math.pi), np.zeros(n)])
    upper = np.concatenate([robot.length_max, np.full(n, math.pi), robot.theta_max])
    return robot, lower + fractions * (upper - lower)


@settings(max_examples=60, deadline=None)
@given(_case())
def test_round_trip_configuration_actuators_configuration(case):
    """configs(positions(C)) gives C back (phi compared through theta cos phi, theta sin phi),
    for any count, routing, extension, kind, one or many configurations."""
    robot, configs = case
    amap = ActuatorMap.from_robot(robot)
    back = amap.configs(amap.positions(configs))
    assert back.shape == configs.shape
    n = robot.n

    def planar(c):
        return np.concatenate([c[:, :n], c[:, 2 * n :] * np.cos(c[:, n : 2 * n]),
                               c[:, 2 * n :] * np.sin(c[:, n : 2 * n])], axis=1)  # fmt: skip

    np.testing.assert_allclose(planar(back), planar(configs), atol=1e-9)
    single = amap.configs(amap.positions(configs[0]))
    np.testing.assert_allclose(planar(single[None]), planar(back[:1]), atol=1e-12)


def test_more_actuators_are_a_least_squares_fit():
    """With a motor beside three tendons, inconsistent positions get the least-squares fit: the
    residual is orthogonal to the map's columns."""
    amap = ActuatorMap.from_robot(_robot(2))
    rng = np.random.default_rng(0)
    positions = rng.normal(size=amap.count)
    fitted = amap.positions(amap.configs(positions))
    residual = positions - fitted
    np.testing.assert_allclose(amap.matrix.T @ residual, 0.0, atol=1e-10)


def test_calibrated_parameters_change_the_map():
    """Replacing gains and offsets (as a calibration would) scales and shifts the positions."""
    robot = _robot(1)
    amap = ActuatorMap.from_robot(robot)
    config = _config([60.0], [0.4], [0.8])
    gain, offset = np.array([1.0, 2.0, 0.5, 1.5]), np.array([0.1, 0.0, -0.2, 0.3])
    calibrated = dataclasses.replace(amap, gain=gain, offset_mm=offset)
    np.testing.assert_allclose(
        calibrated.positions(config), gain * amap.positions(config) + offset, atol=1e-12
    )
    np.testing.assert_allclose(calibrated.configs(calibrated.positions(config)), config, atol=1e-9)


def test_limits_per_actuator():
    """Each actuator gets its segment's limits; absent limits are infinite."""
    amap = ActuatorMap.from_robot(_robot(2))
    np.testing.assert_array_equal(amap.limits.max_velocity, 20.0)
    np.testing.assert_array_equal(amap.limits.min_position, -40.0)
    assert np.all(np.isinf(amap.limits.max_jerk)) and np.all(amap.limits.max_position == np.inf)


def test_bad_shapes_and_missing_tables():
    """Wrong shapes are ConfigurationErrors; a segment without actuation is a RobotError."""
    amap = ActuatorMap.from_robot(_robot(2))
    with pytest.raises(ConfigurationError):
        amap.positions(np.zeros(5))
    with pytest.raises(ConfigurationError):
        amap.configs(np.zeros(3))
    with pytest.raises(RobotError, match="segment 1"):
        ActuatorMap.from_robot(Robot((Segment(50.0, 100.0),)))
