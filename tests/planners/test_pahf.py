"""PAHF head-following: tip on the path, limits, invariances and the reference figures."""

from __future__ import annotations

import math

import numpy as np
import pytest

from contiplan.errors import PlannerError
from contiplan.kinematics.pcc import joint_points
from contiplan.kinematics.robot import Robot, Segment, wrap_angle
from contiplan.metrics import deviations
from contiplan.paths.path import Path
from contiplan.planners.outcome import Outcome, SegmentLimit, Stop
from contiplan.planners.pahf import DEFAULT_IV, PAHF
from contiplan.scenarios import SIM3_PATHS, TABLE2_IVS
from tests import plain_trig


@pytest.mark.parametrize("name", ["Path1", "Path2", "Path3", "Path4"])
@pytest.mark.parametrize("iv", [TABLE2_IVS["IV1"], TABLE2_IVS["IV3"], None])
def test_tip_is_on_every_path_point_and_limits_hold(sim3, name, iv):
    """The tip lands on every Q_k (< 1e-6 mm) and every configuration respects the limits."""
    planner = PAHF(sim3) if iv is None else PAHF(sim3, iv=iv)
    result = planner.track(Path.from_pcc(sim3, SIM3_PATHS[name]))
    assert result.completed, result.status
    assert result.tip_error_mm.max() < 1e-6
    lower, upper = sim3.config_bounds
    assert np.all(result.configs >= lower - 1e-9) and np.all(result.configs <= upper + 1e-9)


@pytest.mark.parametrize(
    ("name", "expected_mm"), [("Path1", 11.8), ("Path2", 11.4), ("Path3", 15.1)]
)
def test_iv1_matches_the_independent_sketch(sim3, name, expected_mm):
    """IV1 gives the Error_path of docs/conventions.md#reference-figures (11.8 / 11.4 / 15.1 mm)."""
    result = PAHF(sim3, iv=TABLE2_IVS["IV1"]).track(Path.from_pcc(sim3, SIM3_PATHS[name]))
    assert result.error_mm == pytest.approx(expected_mm, abs=0.15)


def test_straight_path_is_followed_exactly(sim3):
    """On a straight path along the axis the robot only extends: zero deviation, uniform growth."""
    result = PAHF(sim3, iv=(0, 0, 0)).track(Path.from_pcc(sim3, [30.0, 0.0, 0.0]))
    assert result.error_mm == pytest.approx(0.0, abs=1e-9)
    lengths = result.configs[-1, :3]
    np.testing.assert_allclose(lengths / lengths.sum(), sim3.length_min / sim3.length_min.sum())
    assert lengths.sum() == pytest.approx(200.0)


def test_step_lengths_follow_eq_8_9(sim3):
    """Joint P_{i-1} moves k_{i-1} = (L_1..L_{i-1})/(L_1..L_i) times the step of P_i."""
    planner = PAHF(sim3, iv=(3.0, 1.0, 0.4))
    path = Path.from_pcc(sim3, SIM3_PATHS["Path3"])
    planner.reset()
    before = joint_points(planner.config_)
    planner.step(path.points[0])
    after = joint_points(planner.config_)
    moves = np.linalg.norm(after - before, axis=1)
    cumulative = np.cumsum(sim3.length_min)
    # lengths only change by clamping; none happens on this first step
    assert moves[0] == 0.0
    assert moves[2] == pytest.approx(moves[3] * cumulative[1] / cumulative[2], rel=1e-9)
    assert moves[1] == pytest.approx(moves[2] * cumulative[0] / cumulative[1], rel=1e-9)


@pytest.mark.parametrize("beta", [0.7, -2.0])
def test_rotating_the_path_about_z_rotates_the_motion(sim3, beta):
    """PAHF is equivariant under rotation about z: phis shift by beta, the error is unchanged."""
    params = np.array(SIM3_PATHS["Path3"])
    rotated = params.copy()
    rotated[2:4] += beta
    iv = (6.0, math.pi, 1.2)
    base = PAHF(sim3, iv=iv).track(Path.from_pcc(sim3, params))
    turned = PAHF(sim3, iv=iv).track(Path.from_pcc(sim3, rotated))
    assert turned.error_mm == pytest.approx(base.error_mm, abs=1e-7)
    np.testing.assert_allclose(turned.configs[:, [0, 1, 2, 6, 7, 8]],
                               base.configs[:, [0, 1, 2, 6, 7, 8]], atol=1e-7)  # fmt: skip
    bent = base.configs[:, 6:] > 1e-6
    shift = wrap_angle(turned.configs[:, 3:6] - base.configs[:, 3:6] - beta)
    np.testing.assert_allclose(shift[bent], 0.0, atol=1e-6)


def test_streaming_equals_batch(sim3):
    """Feeding the points one by one gives the configurations of the batch run."""
    path = Path.from_pcc(sim3, SIM3_PATHS["Path2"])
    batch = PAHF(sim3).track(path)
    streaming = PAHF(sim3)
    streaming.reset()
    configs = [streaming.step(q).config for q in path.points]
    np.testing.assert_array_equal(np.array(configs), batch.configs[1:])


def test_streaming_from_a_given_configuration(sim3):
    """A planner started at a bent configuration keeps its tip on the points fed to it."""
    start = np.array([60, 70, 65, 0.3, -1.0, 2.0, 0.4, 0.5, 0.2])
    planner = PAHF(sim3)
    planner.reset(start)
    tip = joint_points(start)[-1]
    for k in range(1, 11):
        result = planner.step(tip + np.array([0.0, 0.5 * k, 1.5 * k]))
        assert result.tip_error_mm < 1e-6


def test_path_beyond_the_length_limits_stops_with_a_status():
    """A path longer than the robot can grow stops where the tip cannot follow and says why.

    Straight up from 100 mm in 2 mm steps, two segments of at most 60 mm: Q_10 (120 mm) is the
    last point in reach, so the run stops at step 11 with both segments at length_max.
    """
    robot = Robot((Segment(50.0, 60.0), Segment(50.0, 60.0)))
    result = PAHF(robot, iv=(0, 0, 0)).track(Path.from_pcc(robot, [40.0, 0.0, 0.0]))
    assert not result.completed and result.outcome == Outcome.LIMIT
    limits = (SegmentLimit(1, "length_max"), SegmentLimit(2, "length_max"))
    assert result.stop == Stop(11, Outcome.LIMIT, limits)
    assert len(result.configs) == 12 and result.tip_error_mm[-1] > 1e-6
    assert np.all(result.tip_error_mm[:-1] < 1e-6)
    assert np.all(result.configs[:, :2] <= 60.0 + 1e-9)


@pytest.mark.parametrize("iv", [(1, 2), (1, 2, 3, 4), (math.nan, 0, 0), (-1, 0, 0), "abc"])
def test_bad_iv_is_rejected(sim3, iv):
    """An IV that is not three finite numbers with k_L >= 0 raises PlannerError."""
    with pytest.raises(PlannerError):
        PAHF(sim3, iv=iv)


@pytest.mark.parametrize("name", ["Path1", "Path2", "Path3", "Path4"])
@pytest.mark.parametrize("iv", [TABLE2_IVS["IV1"], TABLE2_IVS["IV3"], DEFAULT_IV])
def test_run_equals_the_plain_trigonometry_reference(sim3, name, iv):
    """The compiled update (sines and cosines from the step vectors and chords) gives the
    configurations, joints and Error_path of the update with the trigonometry of its angles
    (tests/plain_trig.py) to 1e-9 mm and rad (measured: about 4e-13)."""
    path = Path.from_pcc(sim3, SIM3_PATHS[name])
    result = PAHF(sim3, iv).track(path)
    configs, tips, _ = plain_trig.pahf_run(sim3, iv, path.points)
    n = sim3.n
    np.testing.assert_allclose(result.configs[:, :n], configs[:, :n], rtol=0, atol=1e-9)
    np.testing.assert_allclose(result.configs[:, 2 * n :], configs[:, 2 * n :], rtol=0, atol=1e-9)
    phase = wrap_angle(result.configs[:, n : 2 * n] - configs[:, n : 2 * n])
    np.testing.assert_allclose(phase, 0.0, atol=1e-9)
    np.testing.assert_allclose(result.tip_error_mm, tips, rtol=0, atol=1e-9)
    assert result.error_mm == pytest.approx(deviations(configs, path.points).max(), abs=1e-9)


def test_run_at_a_limit_equals_the_plain_trigonometry_reference(sim3):
    """A bent path beyond reach: the run up to the step that hits the length limits, that
    step's configuration, tip error and limit masks are the reference's too."""
    path = Path.from_pcc(sim3, [200.0, 150.0, 0.3, 1.2, 0.8, 0.9])
    planner = PAHF(sim3, (3.0, 1.0, 0.4))
    result = planner.track(path)
    assert result.stop is not None and result.stop.reason == Outcome.LIMIT
    configs, tips, masks = plain_trig.pahf_run(sim3, planner.iv, path.points[: result.stop.step])
    assert tips[-1] > 0.1 and tips[:-1].max() < 1e-6
    np.testing.assert_allclose(result.configs, configs, rtol=0, atol=1e-9)
    np.testing.assert_allclose(result.tip_error_mm, tips, rtol=0, atol=1e-9)
    planner.reset(configs[-2])
    np.testing.assert_array_equal(planner.step(path.points[result.stop.step - 1]).limit_flags,
                                  masks[-1])  # fmt: skip
