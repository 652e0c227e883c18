"""The contract every registered planner keeps (one test suite, run against all of them)."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from contiplan.errors import ConfigurationError
from contiplan.kinematics.robot import BUILTIN_ROBOTS
from contiplan.paths.path import Path
from contiplan.planners.registry import make_planner, planner_names
from contiplan.scenarios import SIM3_PATHS

# Search-based planners take milliseconds a step: they run a prefix of the path.
SLOW_PLANNERS = {"optimal": 6, "pso": 6}


def _path(name: str) -> Path:
    robot = BUILTIN_ROBOTS["sim3"]
    path = Path.from_pcc(robot, SIM3_PATHS["Path1"])
    steps = SLOW_PLANNERS.get(name)
    if steps is None:
        return path
    return Path(path.points[:steps], path.start, path.step_mm, f"{path.description} (prefix)")


@pytest.fixture(scope="module", params=planner_names())
def run(request):
    """A planner (default options) and its batch run along Path1 on sim3."""
    robot = BUILTIN_ROBOTS["sim3"]
    planner = make_planner(request.param, robot)
    path = _path(request.param)
    return planner, path, planner.track(path)


def test_every_planner_is_covered():
    """The suite runs against at least the paper's planners (new ones join automatically)."""
    assert {"pahf", "pso", "optimal"} <= set(planner_names())


def test_tip_is_on_every_point(run):
    """The tip reaches every Path1 point within the planner's own tip tolerance."""
    planner, path, result = run
    assert result.completed, result.status
    assert len(result.configs) == len(path) + 1
    assert result.tip_error_mm.max() <= planner.tip_tolerance_mm


def test_limits_are_respected(run):
    """Every configuration lies within the length and bending limits."""
    planner, _, result = run
    lower, upper = planner.robot.config_bounds
    assert np.all(result.configs >= lower - 1e-9)
    assert np.all(result.configs <= upper + 1e-9)


def test_deterministic_for_a_seed(run):
    """A second planner with the same (default) options and seed gives the same configurations."""
    planner, path, result = run
    again = make_planner(planner.name, planner.robot).track(path)
    np.testing.assert_array_equal(again.configs, result.configs)


def test_streaming_equals_batch(run):
    """reset() then step() point by point gives the configurations of track()."""
    planner, path, result = run
    planner.reset()
    streamed = [planner.config_.copy()]
    for point in path.points:
        streamed.append(np.array(planner.step(point).config, dtype=float))
    np.testing.assert_allclose(np.array(streamed), result.configs, rtol=0, atol=1e-9)


def test_results_and_state_are_separate_arrays(run):
    """A step's ``config`` is the caller's: scribbling into it, or into a read ``config_``,
    changes neither the planner's state nor its next steps (pso, optimal and pahf-refine read
    the previous configuration, which an aliased array would have let the caller change)."""
    planner, path, result = run
    planner.reset()
    for k, point in enumerate(path.points[:4], start=1):
        step = planner.step(point)
        np.testing.assert_array_equal(planner.config_, step.config)
        step.config[:] = 1e3
        planner.config_[:] = -1e3
        np.testing.assert_allclose(planner.config_, result.configs[k], rtol=0, atol=1e-9)
    np.testing.assert_allclose(planner.step(path.points[4]).config, result.configs[5],
                               rtol=0, atol=1e-9)  # fmt: skip


BAD_TARGETS = {
    "nan": [0.0, float("nan"), 100.0],
    "inf": [0.0, 0.0, float("inf")],
    "two numbers": [0.0, 100.0],
    "column": [[0.0], [0.0], [100.0]],
    "row": [[0.0, 0.0, 100.0]],
    "matrix": np.zeros((3, 3)),
    "scalar": 100.0,
    "text": "0,0,100",
    "words": ["a", "b", "c"],
}


@pytest.mark.parametrize("case", sorted(BAD_TARGETS))
def test_bad_targets_are_refused_and_change_nothing(run, case):
    """A target that is not three finite numbers raises ConfigurationError before the step, so
    the planner's state (its configuration, and the next step) is as before."""
    planner, path, result = run
    planner.reset()
    planner.step(path.points[0])
    before = planner.config_.copy()
    with pytest.raises(ConfigurationError, match="three finite numbers"):
        planner.step(BAD_TARGETS[case])
    np.testing.assert_array_equal(planner.config_, before)
    np.testing.assert_allclose(planner.step(path.points[1]).config, result.configs[2], atol=1e-9)


def test_steps_are_numbered_from_the_reset(run):
    """``StepResult.step`` is ``k`` on the k-th step since the reset (the path point ``Q_k``, as
    a run's ``Stop.step`` counts); a refused target is no step, and a reset starts again at 1."""
    planner, path, result = run
    planner.reset()
    numbers = [planner.step(point).step for point in path.points[:2]]
    with pytest.raises(ConfigurationError):
        planner.step(BAD_TARGETS["nan"])
    numbers.append(planner.step(path.points[2]).step)
    assert numbers == [1, 2, 3]
    planner.reset(result.configs[3])
    assert planner.step(path.points[3]).step == 1


def test_a_copy_steps_on_like_the_original(run):
    """copy.deepcopy of a planner mid-path continues exactly as the original (its work arrays
    are its own, still views of one packed chain where the planner keeps one)."""
    planner, path, _ = run
    planner.reset()
    for point in path.points[:3]:
        planner.step(point)
    twin = copy.deepcopy(planner)
    for point in path.points[3:6]:
        np.testing.assert_array_equal(twin.step(point).config, planner.step(point).config)


def test_a_result_owns_its_configuration(run):
    """A step's ``config`` is a fresh array: later steps leave it as it was."""
    planner, path, _ = run
    planner.reset()
    first = planner.step(path.points[0])
    kept = first.config.copy()
    planner.step(path.points[1])
    np.testing.assert_array_equal(first.config, kept)
