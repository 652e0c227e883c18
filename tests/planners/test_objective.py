"""The shared step objective (on the polyline kernels) agrees with the metric."""

from __future__ import annotations

import numpy as np
import pytest

from contiplan.kinematics.pcc import backbone_points, joint_points
from contiplan.metrics import reference_track
from contiplan.paths.path import Path
from contiplan.paths.polyline import (
    bounded_max_kernel,
    max_distance_kernel,
    nearest_points_chunked_kernel,
    nearest_points_kernel,
)
from contiplan.planners.objective import project_tip_kernel, step_reference
from contiplan.scenarios import SIM3_PATHS


def _random_cases(sim3, count, seed=3):
    rng = np.random.default_rng(seed)
    path = Path.from_pcc(sim3, SIM3_PATHS["Path3"])
    vertices, r0 = reference_track(sim3.initial_config(), path.points)
    initial = vertices[:r0]
    for _ in range(count):
        config = sim3.initial_config() + np.concatenate(
            [rng.uniform(0, 40, 3), rng.uniform(-3, 3, 3), rng.uniform(0, 1.2, 3)]
        )
        k = int(rng.integers(1, len(path) + 1))
        yield backbone_points(config), step_reference(initial, list(path.points[:k]))


def test_nearest_residuals_give_the_metric(sim3):
    """max of the squared distances is d_k^2, and each residual has the distance as its norm."""
    for samples, ref in _random_cases(sim3, 50):
        dist2 = np.empty(len(samples))
        residuals = np.empty_like(samples)
        nearest_points_kernel(samples, ref.vertices, ref.count, dist2, residuals)
        exact = max_distance_kernel(samples, ref.vertices, ref.count)
        assert np.sqrt(dist2.max()) == exact
        np.testing.assert_allclose(np.linalg.norm(residuals, axis=1) ** 2, dist2, atol=1e-9)


def test_chunked_nearest_points_equal_the_brute_force(sim3):
    """Skipping edge runs by their bounding spheres changes no distance."""
    for samples, ref in _random_cases(sim3, 100, seed=5):
        expected = np.empty(len(samples))
        nearest_points_kernel(samples, ref.vertices, ref.count, expected, np.empty_like(samples))
        dist2 = np.empty(len(samples))
        residuals = np.empty_like(samples)
        nearest_points_chunked_kernel(samples, ref.line, ref.count, dist2, residuals)
        np.testing.assert_array_equal(dist2, expected)
        np.testing.assert_allclose(np.linalg.norm(residuals, axis=1) ** 2, dist2, atol=1e-9)


def test_bounded_deviation_is_exact_below_the_bound(sim3):
    """The early-exit deviation equals the metric below its bound and exceeds the bound above."""
    rng = np.random.default_rng(4)
    for samples, ref in _random_cases(sim3, 200):
        exact = max_distance_kernel(samples, ref.vertices, ref.count)

        def bounded(bound, ref=ref, samples=samples):
            return np.sqrt(bounded_max_kernel(samples, ref.line, ref.count, bound * bound))

        assert bounded(np.inf) == exact
        bound = rng.uniform(0.0, 2.0 * exact)
        value = bounded(bound)
        if exact <= bound:
            assert value == exact
        else:
            assert value > bound


def test_projection_puts_the_tip_on_the_target(sim3):
    """Refitting the last segment lands the tip on a reachable target, keeping the others."""
    config = np.array([60.0, 70.0, 65.0, 0.3, -1.0, 2.0, 0.2, 0.4, 0.3])
    target = joint_points(config)[-1] + np.array([1.0, -0.5, 1.5])
    projected = config.copy()
    miss = project_tip_kernel(projected, target, sim3.length_min, sim3.length_max,
                              sim3.theta_max, np.empty((3, 3)), np.empty(3))  # fmt: skip
    assert miss == 0.0
    np.testing.assert_allclose(joint_points(projected)[-1], target, atol=1e-9)
    np.testing.assert_array_equal(projected[[0, 1, 3, 4, 6, 7]], config[[0, 1, 3, 4, 6, 7]])


def test_projection_reports_an_unreachable_target(sim3):
    """A target beyond the last segment's longest arc is clamped and its miss is reported."""
    config = sim3.initial_config()
    target = np.array([0.0, 0.0, 110.0 + 120.0 + 30.0])
    miss = project_tip_kernel(config, target, sim3.length_min, sim3.length_max,
                              sim3.theta_max, np.empty((3, 3)), np.empty(3))  # fmt: skip
    assert miss == pytest.approx(30.0)
    assert config[2] == sim3.length_max[2]
