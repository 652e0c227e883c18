"""The quasi-static tendon model: closed forms, its inverse, and the uncalibrated limit."""

from __future__ import annotations

import math

import numpy as np
import pytest

from contiplan.actuators import ActuatorMap
from contiplan.calibration import TendonModel, predict
from contiplan.errors import RobotError
from contiplan.kinematics.pcc import forward_kinematics

from .synthetic import nominal_robot, pulls, true_model


def test_one_pulled_tendon_bends_its_segment_by_the_closed_form():
    """One segment, one taut tendon: ``theta = -d b / (K + d^2)`` towards the tendon."""
    start = TendonModel.from_robot(nominal_robot())
    d, K, beta = 4.5, 9.0, start.angles[1]
    single = start.replace(
        lengths=start.lengths[:1], tendon_segment=start.tendon_segment[:3],
        routing=start.routing[:3, :1], angles=start.angles[:3], distance=np.array([d]),
        stiffness=np.array([K]), slack=np.array([5.0, 0.3, 5.0]), hysteresis=np.zeros(1),
    )  # fmt: skip
    q = np.array([[10.0, -2.0, 10.0]])
    config = single.configs(q)[0]
    assert config[2] == pytest.approx(-d * (-2.0 + 0.3) / (K + d * d), rel=1e-9)
    assert config[1] == pytest.approx(beta, abs=1e-9)


def test_a_distal_tendon_bends_every_segment_it_passes_by_its_compliance():
    """A pulled segment-3 tendon's tension T bends segment h by ``T d_h / K_h``, same direction."""
    model = true_model(np.random.default_rng(3)).replace(slack=np.zeros(9))
    q = np.full((1, 9), 10.0)
    q[0, 6] = -3.0
    u = model.bending(q).reshape(3, 2)
    tension = model.coupling()[6] @ u.ravel() + 3.0  # stretch of tendon 7 (k = 1)
    for h in range(3):
        expected = tension * model.distance[h] / model.stiffness[h]
        assert np.hypot(*u[h]) == pytest.approx(expected, rel=1e-9)
        assert math.atan2(u[h, 1], u[h, 0]) == pytest.approx(
            math.remainder(model.angles[6], 2 * math.pi), abs=1e-9
        )


def _configs(model: TendonModel, bending: np.ndarray) -> np.ndarray:
    u = bending.reshape(-1, model.n, 2)
    lengths = np.broadcast_to(model.lengths, u.shape[:2])
    return np.concatenate([lengths, np.arctan2(u[..., 1], u[..., 0]), np.hypot(*u.T).T], axis=1)


def test_positions_is_the_inverse_of_the_equilibrium():
    """Configurations -> least-tension positions -> equilibrium gives the configurations back."""
    rng = np.random.default_rng(7)
    model = true_model(rng)
    bending = model.bending(pulls(rng, 50))
    configs = _configs(model, bending)
    positions = model.positions(configs)
    np.testing.assert_allclose(model.bending(positions), bending, atol=1e-8)
    # least tension: in every segment at least one of its own tendons is just taut, none slack
    stretch = model.bending(positions) @ model.coupling().T - (positions + model.slack)
    assert np.all(stretch > -1e-9)
    assert np.all(np.min(stretch.reshape(-1, 3, 3), axis=2) < 1e-9)


def test_hysteresis_leaves_the_tip_towards_the_previous_bend():
    """With a friction element, releasing a pull leaves a bend of at most the gap, towards it."""
    model = true_model(np.random.default_rng(5)).replace(slack=np.zeros(9))
    q = np.full((3, 9), 10.0)
    q[1, 0] = -4.0  # pull seg1_tendon1, then release everything
    plain = model.bending(q).reshape(3, 3, 2)
    width = np.array([0.05, 0.05, 0.05])
    sticky = model.replace(hysteresis=width).bending(q).reshape(3, 3, 2)
    assert np.allclose(plain[2], 0.0, atol=1e-12)
    left = sticky[2, 0]
    assert 0 < np.hypot(*left) <= width[0] + 1e-12
    assert left @ sticky[1, 0] > 0


def test_forward_of_an_uncalibrated_robot_is_the_map_inverse_then_kinematics():
    """``predict`` of a nominal robot: ActuatorMap.configs, then PCC forward kinematics."""
    robot = nominal_robot()
    positions = pulls(np.random.default_rng(11), 20)
    prediction = predict(robot, positions)
    configs = ActuatorMap.from_robot(robot).configs(positions)
    for row, config in enumerate(configs):
        joints, _ = forward_kinematics(config)
        np.testing.assert_allclose(prediction.joints[row], joints, atol=1e-9)
        np.testing.assert_allclose(prediction.tips[row], joints[-1], atol=1e-9)


def test_a_calibrated_robot_description_reproduces_its_model(tmp_path):
    """Model -> robot TOML -> read back -> ActuatorMap and predict equal the model."""
    from contiplan.kinematics.robot import robot_from_toml

    rng = np.random.default_rng(2)
    model = true_model(rng)
    path = tmp_path / "calibrated.toml"
    path.write_text(model.to_robot(nominal_robot()).to_toml())
    robot = robot_from_toml(path)
    positions = pulls(rng, 30)
    np.testing.assert_allclose(predict(robot, positions).tips, model.predict(positions).tips,
                               atol=1e-9)  # fmt: skip
    amap = ActuatorMap.from_robot(robot)
    configs = model.configs(positions)
    np.testing.assert_allclose(amap.positions(configs), model.positions(configs), atol=1e-9)
    assert amap.positions(configs[0]).shape == (9,)


def test_the_model_needs_fixed_length_tendon_segments():
    with pytest.raises(RobotError, match="fixed-length"):
        TendonModel.from_robot(nominal_robot(extension="motor"))


def test_a_calibrated_robot_is_timed_with_its_calibrated_map():
    """The trajectory of a calibrated robot passes the model's positions of each planned step."""
    import dataclasses

    from contiplan.kinematics.robot import Robot
    from contiplan.timing import time_optimal_trajectory

    limits = {"max_velocity": 20.0, "max_acceleration": 200.0}
    nominal = nominal_robot()
    with_limits = Robot(
        tuple(dataclasses.replace(s, limits=limits) for s in nominal.segments), name="limited"
    )
    rng = np.random.default_rng(8)
    model = true_model(rng)
    robot = model.to_robot(with_limits)
    positions = np.linspace(np.full(9, 4.0), pulls(rng, 1)[0], 4)
    configs = model.configs(positions)
    trajectory = time_optimal_trajectory(robot, configs, 50.0)
    at_steps = np.searchsorted(trajectory.time_s, trajectory.step_times_s - 1e-9)
    np.testing.assert_allclose(
        trajectory.positions_mm[at_steps], model.positions(configs), atol=1e-6
    )
    rigid = time_optimal_trajectory(with_limits, configs, 50.0)
    assert np.max(np.abs(rigid.positions_mm[-1] - trajectory.positions_mm[-1])) > 0.5
