"""Arc fitting: the inverse of forward kinematics, and its clamping to the limits."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from contiplan.kinematics.arcfit import (
    LIMIT_LENGTH_MAX,
    LIMIT_LENGTH_MIN,
    LIMIT_NONE,
    LIMIT_THETA_MAX,
    fit_arc,
    fit_arc_terms_kernel,
    fit_configuration,
    fit_configuration_kernel,
)
from contiplan.kinematics.pcc import forward_kinematics
from contiplan.kinematics.robot import Robot, Segment, wrap_angle
from tests import plain_trig
from tests.conftest import configs


def _roomy_robot(n: int) -> Robot:
    return Robot(tuple(Segment(1.0, 1000.0, 2 * math.pi) for _ in range(n)))


@settings(max_examples=100, deadline=None)
@given(configs(theta_max=math.pi * 0.999))
def test_fit_of_forward_kinematics_returns_the_joint_points(config):
    """Fitting arcs through FK joint points reproduces the points and the configuration."""
    n = config.size // 3
    joints, _ = forward_kinematics(config)
    fitted, fitted_joints, limits = fit_configuration(_roomy_robot(n), joints, config)
    np.testing.assert_allclose(fitted_joints, joints, atol=1e-7)
    np.testing.assert_array_equal(limits, LIMIT_NONE)
    np.testing.assert_allclose(fitted[:n], config[:n], rtol=1e-7, atol=1e-7)
    np.testing.assert_allclose(fitted[2 * n :], config[2 * n :], atol=1e-6)
    bent = config[2 * n :] > 1e-4
    phase = wrap_angle(fitted[n : 2 * n] - config[n : 2 * n])
    np.testing.assert_allclose(phase[bent], 0.0, atol=1e-5)


@settings(deadline=None)  # the first example compiles fit_arc's kernel
@given(st.floats(0.1, 100.0))
def test_point_straight_ahead_is_a_straight_segment(distance):
    """A target on the tangent gives theta = 0 and L equal to the distance."""
    length, _, theta = fit_arc(np.eye(3), np.zeros(3), np.array([0.0, 0.0, distance]))
    assert theta == 0.0
    assert math.isclose(length, distance, rel_tol=1e-12)


def test_half_circle_target():
    """A target beside the base, 2r away, is reached by a half circle of length pi r."""
    length, phi, theta = fit_arc(np.eye(3), np.zeros(3), np.array([0.0, 20.0, 0.0]))
    assert math.isclose(theta, math.pi, rel_tol=1e-12)
    assert math.isclose(phi, math.pi / 2, rel_tol=1e-12)
    assert math.isclose(length, math.pi * 10.0, rel_tol=1e-12)


def test_clamped_segment_reports_its_limit():
    """Out-of-range targets are clamped to the limits and the limit is reported."""
    robot = Robot((Segment(10.0, 20.0, math.pi / 2),))
    far = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 50.0]])
    config, joints, limits = fit_configuration(robot, far)
    assert config[0] == 20.0
    assert limits[0] == LIMIT_LENGTH_MAX
    np.testing.assert_allclose(joints[1], [0.0, 0.0, 20.0])
    behind = np.array([[0.0, 0.0, 0.0], [5.0, 0.0, -1.0]])
    config, _, limits = fit_configuration(robot, behind)
    assert config[2] == math.pi / 2
    assert limits[0] & LIMIT_THETA_MAX
    assert limits[0] & LIMIT_LENGTH_MIN


_rotations = st.lists(st.floats(-math.pi, math.pi), min_size=3, max_size=3).map(
    lambda angles: (
        plain_trig.segment(1.0, angles[0], angles[1] + math.pi)[0]
        @ plain_trig.segment(1.0, angles[2], 1.0)[0]
    )
)
# Bending angles near 0 (the series), lateral chords down to 1e-13 of the chord, and up to 2 pi.
_thetas = st.one_of(
    st.floats(0.0, 2 * math.pi), st.floats(0.0, 1e-3), st.floats(1e-13, 1e-9), st.just(0.0)
)


@settings(max_examples=300, deadline=None)
@given(
    _rotations,
    st.floats(1e-3, 500.0),
    st.floats(-math.pi, math.pi),
    _thetas,
    st.floats(-math.pi, math.pi),
)
def test_the_fit_takes_its_sines_from_the_chord_exactly(rotation, chord, phi, theta, previous):
    """fit_arc_terms_kernel's sines and cosines are those of its angles and its length the
    plain formula's, to round-off: chords of any direction, bending angles near 0 (where the
    lateral part vanishes and phi is kept), and bent back up to 2 pi."""
    origin = np.array([3.0, -2.0, 7.0])
    local = chord * np.array(
        [math.sin(theta / 2) * math.cos(phi), math.sin(theta / 2) * math.sin(phi),
         math.cos(theta / 2)]
    )  # fmt: skip
    target = origin + rotation @ local
    length, phi_fit, theta_fit, cos_phi, sin_phi, cos_theta, sin_theta, half_sine = (
        fit_arc_terms_kernel(rotation, origin, target, previous)
    )
    assert math.isclose(cos_phi, math.cos(phi_fit), abs_tol=1e-12)
    assert math.isclose(sin_phi, math.sin(phi_fit), abs_tol=1e-12)
    assert math.isclose(cos_theta, math.cos(theta_fit), abs_tol=1e-12)
    assert math.isclose(sin_theta, math.sin(theta_fit), abs_tol=1e-12)
    assert math.isclose(half_sine, math.sin(theta_fit / 2), abs_tol=1e-12)
    expected = plain_trig.arc(rotation, origin, target, previous)
    assert (phi_fit, theta_fit) == pytest.approx(expected[1:], abs=1e-12)
    # the plain formula divides by sin(theta/2), which is only as accurate as theta near 2 pi
    assert math.isclose(length, expected[0], rel_tol=1e-12 + 1e-15 / max(half_sine, 1e-300))


@settings(max_examples=200, deadline=None)
# tightness below 1: with zero noise a limit equal to the fitted value would be hit or not by
# round-off, differently in the two fits
@given(configs(), st.floats(0.2, 0.99), st.lists(st.floats(-1.0, 1.0), min_size=15, max_size=15))
# found by CI: a subnormal lateral offset, a bend of 1e-311 rad, once overflowed the reference
@example(np.array([5.0, 0.0, 0.0]), 0.99, [0.0] * 4 + [2.225073858507e-311] + [0.0] * 10)
def test_the_fitted_chain_equals_the_plain_trigonometry_fit(config, tightness, noise):
    """fit_configuration_kernel (configuration, joints, frames, limit masks) equals the fit with
    the trigonometry of the angles (tests/plain_trig.py) to round-off, clamps included: the
    limits are drawn tighter than the configuration the targets come from, so theta_max and
    the length limits cut in."""
    n = config.size // 3
    targets = forward_kinematics(config)[0] + 5.0 * np.array(noise[: 3 * (n + 1)]).reshape(-1, 3)
    targets[0] = 0.0
    robot = Robot(
        tuple(
            Segment(0.5 * tightness * config[i], config[i] / tightness, tightness * math.pi)
            for i in range(n)
        )
    )
    expected = plain_trig.fit(robot, targets, config)
    fitted = config.copy()
    joints, frames = np.empty((n + 1, 3)), np.empty((n + 1, 3, 3))
    limits = np.zeros(n, dtype=np.int64)
    fit_configuration_kernel(targets, robot.length_min, robot.length_max, robot.theta_max,
                             fitted, joints, frames, limits)  # fmt: skip
    np.testing.assert_array_equal(limits, expected[3])
    # phi only as well as the bend defines it: its round-off grows as 1/theta, so the bending
    # vectors theta (cos phi, sin phi) are compared, and phi alone where the bend is clear
    bends = [q[2 * n :] * np.array([np.cos(q[n : 2 * n]), np.sin(q[n : 2 * n])])
             for q in (fitted, expected[0])]  # fmt: skip
    np.testing.assert_allclose(bends[0], bends[1], atol=1e-11)
    clear = expected[0][2 * n :] > 1e-3
    phase = wrap_angle(fitted[n : 2 * n] - expected[0][n : 2 * n])
    np.testing.assert_allclose(phase[clear], 0.0, atol=1e-11)
    np.testing.assert_allclose(fitted[:n], expected[0][:n], rtol=1e-12)
    np.testing.assert_allclose(fitted[2 * n :], expected[0][2 * n :], atol=1e-12)
    np.testing.assert_allclose(joints, expected[1], atol=1e-10)
    np.testing.assert_allclose(frames, expected[2], atol=1e-12)
    # the chain the fit leaves is forward_kinematics of its configuration, to round-off
    fk_joints, fk_frames = forward_kinematics(fitted)
    np.testing.assert_allclose(joints, fk_joints, atol=1e-10)
    np.testing.assert_allclose(frames, fk_frames, atol=1e-12)
