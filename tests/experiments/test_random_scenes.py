"""Tests of contiplan.experiments.random_scenes: random scenes that plain PAHF runs into."""

from __future__ import annotations

import numpy as np

from contiplan.experiments.random_scenes import random_blocking_case
from contiplan.obstacles.clearance import body_clearance, point_distances


def test_cases_block_the_plain_run_but_not_the_path(sim3):
    """Each case: plain PAHF within safe_distance, path and start at least safe_distance clear,
    and the same seed gives the same case."""
    rng = np.random.default_rng(7)
    cases = [random_blocking_case(sim3, rng) for _ in range(4)]
    for case in cases:
        safe = case.scene.safe_distance
        assert case.plain.completed
        assert case.plain.extra["min_clearance_mm"] < safe
        path_clearance = point_distances(case.scene, case.path.points)[0] - 5.0
        assert path_clearance.min() >= safe
        assert body_clearance(sim3, case.plain.configs[0], case.scene) >= safe
    again = random_blocking_case(sim3, np.random.default_rng(7))
    np.testing.assert_array_equal(again.path.points, cases[0].path.points)
    assert again.scene.to_dict() == cases[0].scene.to_dict()
