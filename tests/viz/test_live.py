"""The live steering viewer: the head follows the target, misses hold it, Record, Chromium."""

from __future__ import annotations

import numpy as np
import pytest

from contiplan.errors import InvalidInputError
from contiplan.obstacles.loading import scene_from_dict
from contiplan.planners.outcome import Outcome
from contiplan.serving.session import Session
from contiplan.viz.live import LiveViewer
from contiplan.viz.run import load_run
from tests.viz.test_viewer import (  # noqa: F401  (browser is a fixture)
    _hue_counts,
    _keep,
    _page_text,
    _scene_mask,
    _screenshot,
    _wait_until,
    assert_only_local_requests,
    browser,
)

SCENE = {"safe_distance": 2.0, "sphere": [{"center": [60.0, 40.0, 150.0], "radius": 12.0}]}


def test_the_head_moves_to_the_target_a_step_at_a_time():
    """Each advance lays the next point step_mm toward the target; at the target it stops."""
    session = Session("sim3", "pahf", step_mm=2.0)
    viewer = LiveViewer(session)
    start = session.last_point
    viewer.set_target(start + np.array([6.0, 0.0, 8.0]))  # 10 mm away: five steps
    steps = [viewer.advance() for _ in range(7)]
    assert [s is not None for s in steps] == [True] * 5 + [False] * 2
    np.testing.assert_allclose(session.last_point, start + np.array([6.0, 0.0, 8.0]))
    gaps = np.linalg.norm(np.diff(np.vstack([start, session.path_points]), axis=0), axis=1)
    np.testing.assert_allclose(gaps, 2.0)
    with pytest.raises(InvalidInputError):
        viewer.set_target([0.0, float("nan"), 1.0])


def test_a_miss_holds_the_head_until_the_target_moves():
    session = Session("sim3", "pahf")
    viewer = LiveViewer(session)
    viewer.set_target(session.last_point + np.array([0.0, 0.0, 400.0]))  # far out of reach
    while (step := viewer.advance()) is not None and step.outcome == Outcome.OK:
        pass
    assert step is not None and step.outcome == Outcome.LIMIT
    held = session.steps
    assert viewer.advance() is None and session.steps == held
    viewer.set_target(session.last_point - np.array([0.0, 0.0, 1.0]))
    assert viewer.advance() is not None and session.steps == held + 1


def test_browser_shows_the_body_follow_a_target_moved_by_the_server(browser, tmp_path):  # noqa: F811
    """Moving the target from the server side moves the drawn body (the screenshot changes,
    the step number and deviation in the panel update); Record writes a result file the
    viewer reads; no request leaves 127.0.0.1."""
    from selenium.webdriver.common.by import By

    session = Session("sim3", "pahf-refine", scene=scene_from_dict(SCENE))
    out = tmp_path / "live.json"
    viewer = LiveViewer(session, rate_hz=40, record_path=out).start(port=0)
    try:
        browser.get(viewer.url)
        mask_holder = {}

        def robot_drawn() -> bool:
            shot = _screenshot(browser)
            mask_holder["mask"] = _scene_mask(browser, shot.shape)
            counts = _hue_counts(shot, mask_holder["mask"])
            return all(counts[c] > 100 for c in ("orange", "green", "red"))

        _wait_until(robot_drawn, 45, "the robot to be drawn")
        assert "step 0" in _page_text(browser)
        before = _screenshot(browser)
        _keep("live_start", before)
        mask = mask_holder["mask"]
        goal = session.last_point + np.array([40.0, 0.0, 20.0])
        viewer.set_target(goal)
        _wait_until(lambda: np.allclose(session.last_point, goal), 30, "the head to reach it")
        steps = session.steps
        assert steps == int(np.ceil(np.linalg.norm([40.0, 0.0, 20.0]) / 2.0))
        _wait_until(lambda: f"step {steps}" in _page_text(browser), 15, "the panel to update")
        deviation = session.result().deviation_mm[-1]
        assert f"deviation {deviation:.2f}" in _page_text(browser)

        def moved() -> bool:
            after = _screenshot(browser)
            changed = np.any(np.abs(after.astype(int) - before.astype(int)) > 40, axis=2) & mask
            return changed.sum() > 500

        _wait_until(moved, 15, "the drawn body to move")
        _keep("live_moved", _screenshot(browser))
        browser.find_element(By.XPATH, "//button[normalize-space()='Record']").click()
        _wait_until(out.exists, 15, "Record to write the file")
        run = load_run(out)
        assert run.steps == steps and run.clearance_mm is not None
        np.testing.assert_allclose(run.path_points[-1], goal)
    finally:
        viewer.stop()
    assert_only_local_requests(browser)
