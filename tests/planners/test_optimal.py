"""The offline reference planner: constraints, a known optimum, against PAHF, options, hook."""

from __future__ import annotations

import numpy as np
import pytest

from contiplan.errors import PlannerError
from contiplan.kinematics.pcc import backbone_points
from contiplan.metrics import step_deviation
from contiplan.paths.path import Path
from contiplan.planners.optimal import Optimal
from contiplan.planners.pahf import PAHF
from contiplan.planners.registry import make_planner
from contiplan.scenarios import SIM3_PATHS


def test_beats_pahf_on_path1_and_meets_the_constraints(sim3):
    """On Path1 optimal's Error_path is at most PAHF's, the tip is on every Q_k, limits hold."""
    path = Path.from_pcc(sim3, SIM3_PATHS["Path1"])
    result = Optimal(sim3).track(path)
    reference = PAHF(sim3).track(path)
    assert result.completed, result.status
    assert result.tip_error_mm.max() < 1e-6
    assert result.error_mm <= reference.error_mm
    lower, upper = sim3.config_bounds
    assert np.all(result.configs >= lower - 1e-9) and np.all(result.configs <= upper + 1e-9)
    # docs/conventions.md#reference-figures: about 1.5 mm for this reference on Path1.
    assert result.error_mm == pytest.approx(1.5, abs=0.1)


def test_straight_reachable_line_is_followed_with_zero_deviation(sim3):
    """A path along the robot's axis needs only extension: the optimum deviation is 0."""
    start = backbone_points(sim3.initial_config())[-1]
    path = Path.from_polyline(sim3, [start, start + np.array([0.0, 0.0, 20.0])])
    result = Optimal(sim3, starts=2).track(path)
    assert result.completed, result.status
    assert result.error_mm < 1e-6


def test_each_step_is_no_worse_than_its_starts(sim3):
    """A step's deviation is at most that of the previous configuration refitted to Q_k."""
    path = Path.from_pcc(sim3, SIM3_PATHS["Path3"])
    planner = Optimal(sim3, starts=2)
    planner.reset()
    for point in path.points[:6]:
        previous = planner.config_.copy()
        projected = previous.copy()
        planner._project(projected, point)
        config = planner.step(point).config
        points = np.array(planner.track_points_)
        ours = step_deviation(config, planner.initial_config_, points)
        start = step_deviation(projected, planner.initial_config_, points)
        assert ours <= start + 1e-9


class _Sphere(Optimal):
    """Optimal with every backbone sample kept outside a sphere (the extra-constraint hook)."""

    def __init__(self, robot, center, radius, **options):
        self.center = np.asarray(center, dtype=float)
        self.radius = radius
        super().__init__(robot, **options)

    def _extra_constraints(self):
        def outside(samples, jacobian):
            offset = samples - self.center
            values = np.einsum("sr,sr->s", offset, offset) - self.radius**2
            return values, 2.0 * np.einsum("sr,srj->sj", offset, jacobian)

        return (outside,)


def test_extra_constraints_are_enforced(sim3):
    """A constraint given through the hook holds at every step where it binds."""
    path = Path.from_pcc(sim3, SIM3_PATHS["Path1"])
    points = Path.from_polyline(sim3, np.vstack([path.start, path.points[:8]]), path.step_mm)
    free = Optimal(sim3, starts=2).track(points)
    # A ball touching the free solution's body from the inside of its bend at the last step.
    body = backbone_points(free.configs[-1])
    center = body[25] + np.array([-4.0, 0.0, 0.0])
    radius = 5.0
    assert np.linalg.norm(body - center, axis=1).min() < radius
    constrained = _Sphere(sim3, center, radius, starts=2).track(points)
    assert constrained.completed, constrained.status
    for config in constrained.configs[1:]:
        clearance = np.linalg.norm(backbone_points(config) - center, axis=1).min()
        assert clearance >= radius - 1e-6


@pytest.mark.parametrize(
    "options",
    [{"starts": 0}, {"starts": 1.5}, {"max_iterations": 0}, {"seed": -1},
     {"samples_per_segment": 1}, {"starts": True}, {"bogus": 1}],
)  # fmt: skip
def test_bad_options_are_rejected(sim3, options):
    """Out-of-range or unknown options raise PlannerError."""
    with pytest.raises(PlannerError):
        make_planner("optimal", sim3, **options)
