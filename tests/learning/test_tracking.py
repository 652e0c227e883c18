"""The compiled whole-run kernel against the planner API (PAHF.track + metrics)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from contiplan.errors import PlannerError
from contiplan.learning.grid import IVGrid, mirror_permutation
from contiplan.learning.sampling import sample_paths
from contiplan.learning.tracking import grid_errors, path_error
from contiplan.metrics import deviations
from contiplan.paths.path import Path
from contiplan.planners.pahf import PAHF
from contiplan.scenarios import SIM3_PATHS, TABLE2_IVS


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
