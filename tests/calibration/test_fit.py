"""Calibration on synthetic recordings of a known robot recovers it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from contiplan.calibration import GROUPS, TendonModel, calibrate, fit_model, tip_errors
from contiplan.errors import RecordingError, RobotError
from contiplan.kinematics.robot import Robot, Segment

from .synthetic import nominal_robot, pulls, recording, true_model

NOISE_MM = 0.3


def _true_values(truth: TendonModel, fit_rotation: np.ndarray) -> dict[str, float]:
    """The parameters of ``truth`` under the names the fit reports.

    A rotation vector ``v`` and ``v + 2 pi k v/|v|`` are one rotation: the truth's is given
    in the form nearest the fitted one.
    """
    cal = truth.calibration
    values = dict(zip(("frame_tx", "frame_ty", "frame_tz"), cal.frame_translation_mm, strict=True))
    rotation = np.array(cal.frame_rotation_rad)
    axis = rotation / np.linalg.norm(rotation)
    rotation = min((rotation + 2 * math.pi * k * axis for k in (-1, 0, 1)),
                   key=lambda v: np.linalg.norm(v - fit_rotation))  # fmt: skip
    values |= dict(zip(("frame_rx", "frame_ry", "frame_rz"), rotation, strict=True))
    values |= dict(zip(("marker_x", "marker_y", "marker_z"), cal.marker_mm, strict=True))
    for i in range(3):
        seg = f"seg{i + 1}"
        values[f"{seg}_offset"] = truth.angles[3 * i]
        values[f"{seg}_distance"] = truth.distance[i]
        values[f"{seg}_stiffness"] = truth.stiffness[i]
        for j in range(3):
            name = f"{seg}_tendon{j + 1}"
            values[f"{name}_slack"] = truth.slack[3 * i + j]
            spacing = truth.angles[3 * i + j] - truth.angles[3 * i] - 2 * math.pi * j / 3
            values[f"{name}_deviation"] = spacing
    return values


@pytest.fixture(scope="module")
def synthetic():
    rng = np.random.default_rng(20261215)
    truth = true_model(rng)
    train = recording(truth, pulls(rng, 400), NOISE_MM, rng)
    held_out = recording(truth, pulls(rng, 150), NOISE_MM, rng)
    groups = tuple(g for g in GROUPS if g != "hysteresis")
    fit = fit_model(TendonModel.from_robot(nominal_robot()), train, groups)
    return truth, train, held_out, fit


def test_calibration_recovers_the_parameters_within_their_uncertainty(synthetic):
    truth, _, _, fit = synthetic
    expected = _true_values(truth, np.array(fit.model.calibration.frame_rotation_rad))
    assert len(fit.values) == 3 + 3 + 3 + 2 + 6 + 3 + 9 + 3
    scores = []
    for value in fit.values:
        true = expected[value.name]
        if value.unit == "rad":  # angles modulo a turn
            gap = math.remainder(value.value - true, 2 * math.pi)
        else:
            gap = value.value - true
        assert 0 < value.std < 1.0, value
        assert abs(gap) < 4 * value.std, (value, true)
        scores.append(gap / value.std)
    # and the uncertainties are not inflated: the errors fill them (correlated, so loosely)
    assert 0.3 < np.sqrt(np.mean(np.square(scores))) < 2.0


def test_calibration_predicts_held_out_rows_to_the_noise_level(synthetic):
    _, train, held_out, fit = synthetic
    noise_3d = NOISE_MM * math.sqrt(3)
    on_train = tip_errors(fit.model.predict(train.positions).tips, train)
    on_held_out = tip_errors(fit.model.predict(held_out.positions).tips, held_out)
    assert on_train.rmse_mm < 1.1 * noise_3d
    assert on_held_out.rmse_mm < 1.2 * noise_3d
    # the nominal robot is far off: the fit, not the data, makes the difference
    nominal = TendonModel.from_robot(nominal_robot())
    assert tip_errors(nominal.predict(held_out.positions).tips, held_out).rmse_mm > 20 * noise_3d


def test_calibrate_reports_and_ablates():
    """calibrate(): calibrated robot, per-label errors, one ablation row per group."""
    rng = np.random.default_rng(4)
    truth = true_model(rng)
    train = recording(truth, pulls(rng, 150), NOISE_MM, rng)
    val = recording(truth, pulls(rng, 60), NOISE_MM, rng)
    result = calibrate(nominal_robot(), train, validation=val, groups=("offset", "slack"))
    changes = [row.change for row in result.ablation]
    assert changes[0] == "chosen" and changes[-1] == "base"
    assert {c[1:] for c in changes[1:-1]} == set(GROUPS)
    assert "-slack" in changes and "+frame" in changes
    assert set(result.validation.per_label) == {"pattern0", "pattern1"}
    assert result.robot.segments[0].calibration is not None
    rows = dict(zip(changes, result.ablation, strict=True))
    # slack (which the truth has) matters: leaving it out costs validation error
    assert rows["-slack"].validation_centered_mm > rows["chosen"].validation_centered_mm


def test_fewer_rows_than_parameters_is_refused():
    rng = np.random.default_rng(1)
    truth = true_model(rng)
    short = recording(truth, pulls(rng, 8), NOISE_MM, rng)
    with pytest.raises(RecordingError, match="parameters"):
        fit_model(TendonModel.from_robot(nominal_robot()), short)


def test_a_robot_without_actuation_is_refused():
    bare = Robot((Segment(100.0, 100.0),), name="bare")
    rng = np.random.default_rng(1)
    with pytest.raises(RobotError, match="actuation"):
        calibrate(bare, recording(true_model(rng), pulls(rng, 40), NOISE_MM, rng))


def test_hysteresis_is_fitted_after_the_rest():
    """A robot with friction: the second stage halves the error the frictionless fit leaves.

    It does not reach the noise level (a local minimum: the gaps come out 0.030 / 0.026 /
    0.018 rad for 0.03 / 0.02 / 0.04; docs/calibration.md), but it keeps the first stage's
    values meaningful: the tendon angles stay those of the truth.
    """
    rng = np.random.default_rng(12)
    truth = true_model(rng).replace(hysteresis=np.array([0.03, 0.02, 0.04]))
    train = recording(truth, pulls(rng, 200), NOISE_MM, rng)
    start = TendonModel.from_robot(nominal_robot()).replace(
        distance=truth.distance, stiffness=truth.stiffness
    )
    groups = ("frame", "offset", "deviation", "slack")
    without = fit_model(start, train, groups)
    fit = fit_model(start, train, (*groups, "hysteresis"))
    rmse = [
        tip_errors(f.model.predict(train.positions).tips, train).rmse_mm for f in (without, fit)
    ]
    assert rmse[1] < 0.6 * rmse[0]
    values = {v.name: v for v in fit.values}
    assert all(values[f"seg{i}_hysteresis"].value > 0.01 for i in (1, 2, 3))
    spacing = truth.angles[4] - truth.angles[3] - 2 * math.pi / 3
    assert abs(values["seg2_tendon2_deviation"].value - spacing) < 0.02
