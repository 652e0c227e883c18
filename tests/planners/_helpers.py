"""Checks shared by the tests of the iterative tip solvers (FABRIK, CRRIK, Jacobian DLS).

Each function holds the assertions of one property; the test files keep their own test
functions (with their docstrings and example strategies) and call these with their planner.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from contiplan.kinematics.arcfit import LIMIT_LENGTH_MAX, LIMIT_NONE
from contiplan.kinematics.pcc import joint_points
from contiplan.kinematics.robot import Robot, Segment, check_config
from contiplan.paths.path import Path
from contiplan.planners.base import Planner
from contiplan.planners.outcome import Outcome
from contiplan.planners.registry import make_planner
from contiplan.scenarios import SIM3_PATHS

ONE_SEGMENT = Robot((Segment(50.0, 100.0, theta_max=2.5),), name="one")

# 30 mm past ONE_SEGMENT's length_max, straight up: out of reach.
UNREACHABLE_TARGET = np.array([0.0, 0.0, 130.0])


def assert_tracks_sim3_path(planner: Planner, name: str) -> None:
    """Every point of sim3's path ``name`` is reached within 1e-3 mm by feasible configurations."""
    robot = planner.robot
    path = Path.from_pcc(robot, SIM3_PATHS[name])
    result = planner.track(path)
    assert result.completed, result.status
    assert len(result.configs) == len(path) + 1
    assert result.tip_error_mm.max() <= 1e-3
    for config in result.configs:
        check_config(robot, config)


def assert_runs_are_deterministic(make: Callable[[], Planner], name: str) -> None:
    """Two planners from ``make`` give bit-identical configurations on sim3's path ``name``."""
    first, second = make(), make()
    path = Path.from_pcc(first.robot, SIM3_PATHS[name])
    np.testing.assert_array_equal(first.track(path).configs, second.track(path).configs)


def assert_one_segment_target_reached(
    planner: Planner, length: float, phi: float, theta: float
) -> None:
    """One update of a ONE_SEGMENT planner reaches the tip of the arc (length, phi, theta)."""
    target = joint_points(np.array([length, phi, theta]))[-1]
    result = planner.step(target)
    check_config(ONE_SEGMENT, result.config)
    assert np.linalg.norm(joint_points(result.config)[-1] - target) <= 1e-3
    assert result.outcome == Outcome.OK and result.limit == ""
    np.testing.assert_array_equal(result.limit_flags, [LIMIT_NONE])


def assert_unreachable_target_reported(planner: Planner, iterations: int) -> None:
    """On UNREACHABLE_TARGET the tip error is the true one (30 mm), after the whole iteration
    budget, and the outcome is LIMIT with the segment's length_max flag (straight, so not at
    theta_max)."""
    target = UNREACHABLE_TARGET
    result = planner.step(target)
    true_error = np.linalg.norm(joint_points(result.config)[-1] - target)
    assert result.tip_error_mm == pytest.approx(true_error, abs=1e-9)
    assert result.tip_error_mm == pytest.approx(30.0, abs=1e-6)
    assert planner.iterations_ == iterations
    assert result.outcome == Outcome.LIMIT
    np.testing.assert_array_equal(result.limit_flags, [LIMIT_LENGTH_MAX])
    assert result.limit == "segment 1 at length_max"


def assert_bending_limit_respected(planner_class: type[Planner], sim3: Robot) -> None:
    """With theta_max 0.3 on sim3, no configuration along Path2 bends a segment further."""
    robot = Robot(tuple(Segment(s.length_min, s.length_max, theta_max=0.3) for s in sim3.segments))
    result = planner_class(robot).track(Path.from_pcc(robot, SIM3_PATHS["Path2"]))
    assert np.all(result.configs[:, 6:] <= 0.3 + 1e-12)


def assert_registered(
    name: str, planner_class: type[Planner], sim3: Robot, **options: float
) -> None:
    """``make_planner(name)`` builds ``planner_class`` with ``options`` as its params."""
    planner = make_planner(name, sim3, **options)
    assert isinstance(planner, planner_class)
    assert planner.params == options
    assert planner.tip_tolerance_mm == options["tolerance_mm"]


def assert_target_at_the_tip_keeps(planner: Planner, config: np.ndarray) -> None:
    """Started at ``config`` with Q_k = its tip, the update returns the same joints."""
    planner.reset(config)
    result = planner.step(joint_points(config)[-1])
    np.testing.assert_allclose(joint_points(result.config), joint_points(config), atol=1e-8)
