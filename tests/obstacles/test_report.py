"""Tests of contiplan.obstacles.report and of PAHF with a scene (batch and streaming)."""

from __future__ import annotations

import numpy as np
import pytest

from contiplan.errors import SceneError
from contiplan.obstacles.clearance import body_clearance, clearance_profile
from contiplan.obstacles.loading import load_scene
from contiplan.obstacles.report import path_blockage
from contiplan.obstacles.scene import Box, Scene, Sphere
from contiplan.paths.path import Path
from contiplan.planners.outcome import Outcome, Stop
from contiplan.planners.pahf import PAHF
from contiplan.scenarios import SIM3_PATHS


@pytest.fixture(scope="module")
def path4(request):
    from contiplan.kinematics.robot import BUILTIN_ROBOTS

    return Path.from_pcc(BUILTIN_ROBOTS["sim3"], SIM3_PATHS["Path4"])


def test_no_obstacle_equals_plain_pahf(sim3, path4):
    """Without a scene, or with an empty one, PAHF gives exactly the plain run."""
    plain = PAHF(sim3).track(path4)
    empty = PAHF(sim3, scene=Scene(())).track(path4)
    far = PAHF(sim3, scene=Scene((Sphere([500.0, 0, 0], 1.0),))).track(path4)
    np.testing.assert_array_equal(empty.configs, plain.configs)
    np.testing.assert_array_equal(far.configs, plain.configs)
    assert "min_clearance_mm" not in plain.extra
    assert far.extra["adjusted_steps"] == 0 and far.extra["min_clearance_mm"] > 300


def test_fig9_scene_adjustment_keeps_the_body_clear(sim3, path4):
    """On the Fig. 9 scene plain PAHF touches the post, the adjusted run stays clear and the
    tip is on every path point; the result's clearance matches an independent recomputation."""
    scene = load_scene("fig9_path4")
    plain = PAHF(sim3).track(path4, scene=scene)
    adjusted = PAHF(sim3, scene=scene).track(path4)
    assert plain.completed and adjusted.completed
    assert plain.extra["min_clearance_mm"] < 0
    assert adjusted.extra["min_clearance_mm"] >= 0.9 * scene.safe_distance
    assert adjusted.tip_error_mm.max() <= 1e-6
    assert adjusted.extra["adjusted_steps"] > 0
    again = clearance_profile(sim3, adjusted.configs[1:], scene)
    np.testing.assert_allclose(adjusted.extra["clearance_mm"], again)
    k = int(np.argmin(again))
    fine = body_clearance(sim3, adjusted.configs[k + 1], scene, samples_per_segment=400)
    assert fine == pytest.approx(adjusted.extra["min_clearance_mm"], abs=0.1)
    assert adjusted.params["control_points"] == 20 and adjusted.params["scene"] == "fig9_path4"


def test_streaming_equals_batch(sim3, path4):
    """Stepping by hand gives the batch run's configurations (the adjustment is per step)."""
    scene = load_scene("fig9_path4")
    batch = PAHF(sim3, scene=scene).track(path4)
    planner = PAHF(sim3, scene=scene)
    planner.reset()
    configs = [planner.step(q).config for q in path4.points]
    np.testing.assert_allclose(np.array(configs), batch.configs[1:], atol=1e-12)
    assert sum(i > 0 for i in planner.adjust_iterations_) == batch.extra["adjusted_steps"]


def test_blocked_path_stops_with_status(sim3, path4):
    """An obstacle on the path ends the run before the blocked point; the status says where."""
    point = path4.points[30]
    scene = Scene((Sphere(point, 3.0),), safe_distance=2.0)
    result = PAHF(sim3, scene=scene).track(path4)
    distances = np.linalg.norm(path4.points - point, axis=1) - 3.0 - 5.0
    k = int(np.flatnonzero(distances < 0)[0]) + 1
    assert result.stop == Stop(k, Outcome.BLOCKED, ()) and result.outcome == Outcome.BLOCKED
    assert len(result.deviation_mm) == k - 1
    assert "sphere #1" in result.status


def test_overlap_with_start_raises(sim3, path4):
    """An obstacle overlapping the initial body (or the path's start) is a SceneError."""
    for obstacle in (Box([0.0, 0.0, 30.0], [4.0, 4.0, 4.0]), Sphere([0.0, 0.0, 170.0], 1.0)):
        scene = Scene((obstacle,))
        with pytest.raises(SceneError, match="overlaps the robot's starting body"):
            PAHF(sim3, scene=scene)
        with pytest.raises(SceneError):
            PAHF(sim3).track(path4, scene=scene)
        with pytest.raises(SceneError):
            path_blockage(scene, sim3, sim3.initial_config(), path4.points)


def test_params_round_trip(sim3, path4):
    """A PAHF with a shipped scene is rebuilt from its params and gives the same run."""
    from contiplan.planners.registry import make_planner

    planner = PAHF(sim3, scene="fig9_path4", control_points=10, max_adjust_iterations=7)
    again = make_planner("pahf", sim3, **planner.params)
    assert again.params == planner.params
    np.testing.assert_array_equal(again.track(path4).configs, planner.track(path4).configs)
