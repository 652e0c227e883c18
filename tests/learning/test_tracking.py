"""The compiled whole-run kernel against the planner API (PAHF.track + metrics)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from contiplan.errors import PlannerError
from contiplan.kinematics.pcc import backbone_points, forward_kinematics_kernel
from contiplan.learning.grid import IVGrid, mirror_permutation
from contiplan.learning.sampling import sample_paths
from contiplan.learning.tracking import (
    _SERIES_ALPHA,
    COVER_MARGIN_MM,
    STRAIGHT_MM,
    _small_angle_kernel,
    grid_errors,
    path_error,
    segment_axes_kernel,
)
from contiplan.metrics import deviations
from contiplan.paths.path import Path
from contiplan.planners.pahf import PAHF
from contiplan.scenarios import SIM3_PATHS, TABLE2_IVS
from tests.conftest import configs


def _reference(robot, path, iv) -> float:
    result = PAHF(robot, iv).track(path)
    return result.error_mm if result.completed else math.inf


@pytest.mark.parametrize("name", ["Path1", "Path2", "Path3"])
@pytest.mark.parametrize("iv", list(TABLE2_IVS.values()))
def test_kernel_equals_track_error_on_the_paper_paths(sim3, name, iv):
    """path_error equals PAHF(robot, iv).track(path).error_mm to 1e-9 mm (the same PAHF
    configurations; the kernel samples the bodies on the frames PAHF's fit leaves, which equal
    forward_kinematics' to round-off)."""
    path = Path.from_pcc(sim3, SIM3_PATHS[name])
    assert path_error(sim3, path, iv) == pytest.approx(_reference(sim3, path, iv), abs=1e-9)


def test_kernel_equals_track_error_on_random_paths_and_ivs(sim3, proto2):
    """On random paths of both robots and random IVs, kernel and planner agree to 1e-9 mm (inf
    included): the kernel's shortcuts skip only samples that cannot raise the maximum."""
    rng = np.random.default_rng(5)
    for robot in (sim3, proto2):
        for c_path in sample_paths(robot, 11, np.arange(4)):
            path = Path.from_pcc(robot, c_path)
            ivs = np.column_stack(
                [rng.uniform(0, 60, 4), rng.uniform(0, 2 * np.pi, 4), rng.uniform(0, np.pi, 4)]
            )
            expected = [_reference(robot, path, iv) for iv in ivs]
            np.testing.assert_allclose(grid_errors(robot, path, ivs), expected, rtol=0, atol=1e-9)


def test_kernel_equals_track_error_where_the_deviation_peaks_before_the_end(sim3):
    """The kernel measures the steps last first; where the largest deviation is at an earlier
    step (the backward pass must still raise its maximum there), it agrees to 1e-9 mm."""
    ivs = IVGrid.for_robot(sim3).ivs()[::23]
    peaked_early = 0
    for c_path in sample_paths(sim3, 4, np.arange(3)):
        path = Path.from_pcc(sim3, c_path)
        errors = grid_errors(sim3, path, ivs)
        for iv, error in zip(ivs, errors, strict=True):
            result = PAHF(sim3, iv).track(path)
            if not result.completed:
                assert error == math.inf
                continue
            per_step = deviations(result.configs, path.points)
            peaked_early += int(np.argmax(per_step) < len(per_step) - 1)
            assert error == pytest.approx(per_step.max(), abs=1e-9)
    assert peaked_early >= 5  # the case this test is about does occur


def test_a_run_stopped_by_a_limit_has_infinite_error(sim3):
    """A straight path beyond the robot's total length stops PAHF; the kernel reports inf."""
    path = Path.from_pcc(sim3, [200.0, 0.0, 0.0])  # tip would need 370 mm > 340 mm
    assert not PAHF(sim3, (0, 0, 0)).track(path).completed
    assert path_error(sim3, path, (0, 0, 0)) == math.inf


def test_errors_are_invariant_under_rotation_and_mirror_of_the_path(sim3):
    """Rotating a path about z changes no error; mirroring it maps theta_rot to -theta_rot."""
    ivs = IVGrid(k_l=(0.0, 5.0, 20.0)).ivs()
    c_path = np.array([70.0, 50.0, 0.4, 1.9, 0.7, 0.9])
    base = grid_errors(sim3, Path.from_pcc(sim3, c_path), ivs)
    rotated = c_path + np.array([0, 0, 1.234, 1.234, 0, 0])
    mirrored = c_path * np.array([1, 1, -1, -1, 1, 1])
    np.testing.assert_allclose(
        grid_errors(sim3, Path.from_pcc(sim3, rotated), ivs), base, atol=1e-8
    )
    np.testing.assert_allclose(
        grid_errors(sim3, Path.from_pcc(sim3, mirrored), ivs)[mirror_permutation(ivs)],
        base,
        atol=1e-8,
    )


@pytest.mark.parametrize("bad", [[-1.0, 0.0, 0.0], [np.nan, 0.0, 0.0], [1.0, np.inf, 0.0]])
def test_a_bad_iv_row_anywhere_in_the_grid_is_refused(sim3, bad):
    """An IV grid with one negative or non-finite row is a PlannerError, before any run."""
    ivs = np.array([[1.0, 0.0, 0.0]] * 5 + [bad] + [[2.0, 1.0, 0.5]])
    with pytest.raises(PlannerError):
        grid_errors(sim3, Path.from_pcc(sim3, SIM3_PATHS["Path1"]), ivs)


@settings(max_examples=200, deadline=None)
@given(configs(theta_max=2 * math.pi), st.sampled_from([2, 3, 20]))
def test_cheap_positions_are_the_backbone_samples_to_round_off(config, m):
    """The bound's positions (segment_axes_kernel's circle axes, angle addition of its series'
    1 - cos, sin alpha) agree with backbone_kernel's samples to far below COVER_MARGIN_MM, for
    every bend up to 2 pi (chord direction up to pi, cosines beyond) and nearly straight ones."""
    n = len(config) // 3
    joints, frames = np.empty((n + 1, 3)), np.empty((n + 1, 3, 3))
    forward_kinematics_kernel(config, joints, frames)
    exact = backbone_points(config, m).reshape(n, m, 3)
    for i in range(n):
        spacing = config[i] / (m - 1)
        if config[i] * config[2 * n + i] <= STRAIGHT_MM:  # straight positions along R_i z
            for j in range(1, m):
                cheap = joints[i] + spacing * j * frames[i, :, 2]
                assert np.abs(cheap - exact[i, j]).max() <= COVER_MARGIN_MM / 100
            continue
        ax, ay, az, bx, by, bz, v1, s1 = segment_axes_kernel(config, joints, frames, i, m)
        vj, sj = 0.0, 0.0
        for j in range(1, m):
            vj, sj = vj + v1 - vj * v1 + sj * s1, sj + s1 - sj * v1 - vj * s1
            cheap = joints[i] + vj * np.array([ax, ay, az]) + sj * np.array([bx, by, bz])
            assert np.abs(cheap - exact[i, j]).max() <= COVER_MARGIN_MM / 100


@given(st.floats(0.0, _SERIES_ALPHA))
def test_small_angle_series_are_cosine_and_sine_to_the_last_bits(alpha):
    """1 - cos and sin of the sample angle by series: within 4 ulp of 2 sin^2(a/2) and sin a."""
    cosine, sine = _small_angle_kernel(alpha)
    half = math.sin(0.5 * alpha)
    assert abs(cosine - 2.0 * half * half) <= 4 * math.ulp(cosine)
    assert abs(sine - math.sin(alpha)) <= 4 * math.ulp(sine)
