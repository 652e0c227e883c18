"""The browser viewer: server life cycle, ports, per-step numbers, and what Chromium shows."""

from __future__ import annotations

import io
import json
import os
import shutil
import socket
import time

import numpy as np
import pytest

from contiplan.errors import InvalidInputError
from contiplan.viz.figures import scene_bounds
from contiplan.viz.run import run_from_dict, run_from_result
from contiplan.viz.viewer import (
    Viewer,
    check_loopback,
    check_port_free,
    numbers_markdown,
    run_offsets,
    serve,
)


def _wait_until(condition, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return
        time.sleep(0.1)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


def test_a_port_in_use_is_refused(path3_result):
    """A taken port gives InvalidInputError naming the port, before any server starts."""
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        with pytest.raises(InvalidInputError, match=f"port {port} on 127.0.0.1 is in use"):
            check_port_free("127.0.0.1", port)
        with pytest.raises(InvalidInputError, match="in use"):
            serve([run_from_result(path3_result)], port=port)


def test_only_loopback_hosts_are_served():
    """The viewer never binds a public interface."""
    assert check_loopback("127.0.0.1") == "127.0.0.1"
    assert check_loopback("::1") == "::1"
    for host in ("0.0.0.0", "192.168.1.2", "example.org"):
        with pytest.raises(InvalidInputError, match="loopback"):
            check_loopback(host)


def test_runs_are_side_by_side_without_overlap(path3_result, scene_data):
    """Each run's box, moved by its offset, lies strictly right of the previous one."""
    runs = [run_from_result(path3_result), run_from_dict(scene_data), run_from_result(path3_result)]
    offsets = run_offsets(runs)
    right = -np.inf
    for run, offset in zip(runs, offsets, strict=True):
        lower, upper = scene_bounds([run])
        assert lower[0] + offset[0] > right
        right = upper[0] + offset[0]


def test_numbers_follow_the_step(path3_result, scene_data):
    """The side panel lists each run's deviation, tip error and clearance at the step."""
    runs = [run_from_result(path3_result, "A"), run_from_dict(scene_data).with_label("B")]
    text = numbers_markdown(runs, 10)
    assert f"deviation {runs[0].deviation_mm[9]:.2f}" in text
    assert f"clearance {runs[1].clearance_mm[9]:.2f}" in text
    assert "clearance -" in text.splitlines()[2]  # run A has no scene
    assert "deviation -" in numbers_markdown(runs, 0)


def test_server_steps_plays_and_stops(path3_result):
    """The server starts on a free port, answers HTTP, moves and plays steps, then stops."""
    import urllib.request

    viewer = Viewer([run_from_result(path3_result)], fps=50).start(port=0)
    try:
        with urllib.request.urlopen(viewer.url, timeout=10) as page:
            assert page.status == 200
        viewer.set_step(3)
        assert viewer.step == 3
        assert "**step 3**" in viewer._handles["numbers"].content
        viewer.play()
        _wait_until(lambda: viewer.step > 3, 10, "the player to advance")
        viewer.pause()
        viewer.set_step(10_000)
        assert viewer.step == viewer.max_step
    finally:
        viewer.stop()
    with pytest.raises(OSError), urllib.request.urlopen(viewer.url, timeout=2):
        pass


# --- in a real browser ----------------------------------------------------------------------

CHROMIUM_FLAGS = (
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--window-size=1280,800",
)  # fmt: skip
# Where hues fall (HSV hue in [0, 1)): the segment colours and the deviation region's blue.
HUES = {"orange": (0.05, 0.11), "green": (0.28, 0.38), "red": (0.96, 0.02), "blue": (0.52, 0.62)}


@pytest.fixture
def browser(tmp_path, monkeypatch):
    """Headless Chromium driven by selenium (skipped where Chromium is not installed)."""
    webdriver = pytest.importorskip("selenium.webdriver", reason="selenium is not installed")
    from selenium.webdriver.chrome.service import Service

    binary = shutil.which("chromium")
    driver_path = shutil.which("chromedriver")
    if binary is None or driver_path is None:
        pytest.skip("chromium and chromium-driver are not installed (.ci/run installs them)")
    monkeypatch.setenv("SE_AVOID_STATS", "true")
    options = webdriver.ChromeOptions()
    for flag in CHROMIUM_FLAGS:
        options.add_argument(flag)
    options.add_argument(f"--user-data-dir={tmp_path / 'chromium-profile'}")
    options.binary_location = binary
    options.set_capability("goog:loggingPrefs", {"performance": "ALL"})
    driver = webdriver.Chrome(service=Service(executable_path=driver_path), options=options)
    driver.set_page_load_timeout(30)
    try:
        yield driver
    finally:
        driver.quit()


def _screenshot(driver) -> np.ndarray:
    from PIL import Image

    with Image.open(io.BytesIO(driver.get_screenshot_as_png())) as image:
        return np.asarray(image.convert("RGB"))


# Overlays that are not the 3D scene: the control panel (around the slider) and any toast.
_OVERLAYS_JS = """
const rects = [];
let panel = document.querySelector('[role=slider]');
while (panel && panel.getBoundingClientRect().width < 250) panel = panel.parentElement;
if (panel) { while (panel.parentElement && panel.parentElement.getBoundingClientRect().width
             < window.innerWidth * 0.6) panel = panel.parentElement; rects.push(panel); }
for (const el of document.querySelectorAll('[role=alert], .mantine-Notification-root'))
  rects.push(el);
return rects.map(e => { const r = e.getBoundingClientRect();
  return [r.left, r.top, r.right, r.bottom]; });
"""


def _scene_mask(driver, shape) -> np.ndarray:
    """True where the screenshot shows the 3D scene (overlays masked, with a margin)."""
    scale = shape[1] / driver.execute_script("return window.innerWidth;")
    mask = np.ones(shape[:2], dtype=bool)
    for left, top, right, bottom in driver.execute_script(_OVERLAYS_JS):
        rows = slice(max(int((top - 10) * scale), 0), int((bottom + 10) * scale))
        mask[rows, max(int((left - 10) * scale), 0) : int((right + 10) * scale)] = False
    # The client's software-rendering notice sits top left; keep clear of it whatever its markup.
    mask[: int(170 * scale), : int(330 * scale)] = False
    return mask


def _hue_counts(pixels: np.ndarray, mask: np.ndarray) -> dict[str, int]:
    from matplotlib.colors import rgb_to_hsv

    hsv = rgb_to_hsv(pixels / 255.0)
    vivid = mask & (hsv[..., 1] > 0.35) & (hsv[..., 2] > 0.2)
    light = mask & (hsv[..., 1] > 0.08) & (hsv[..., 2] > 0.6)
    counts = {}
    for name, (low, high) in HUES.items():
        hue = hsv[..., 0]
        inside = (hue >= low) & (hue < high) if low < high else (hue >= low) | (hue < high)
        counts[name] = int(np.sum(inside & (light if name == "blue" else vivid)))
    return counts


def _keep(name: str, pixels: np.ndarray) -> None:
    """Save a screenshot under $CONTIPLAN_SCREENSHOT_DIR, when set, for a person to look at."""
    folder = os.environ.get("CONTIPLAN_SCREENSHOT_DIR")
    if folder:
        from PIL import Image

        Image.fromarray(pixels).save(os.path.join(folder, f"{name}.png"))


def _page_text(driver) -> str:
    return driver.execute_script("return document.body.innerText;")


def test_browser_draws_the_robot_and_the_slider_moves_it(browser, path3_result):
    """Chromium shows every segment's colour and the blue region; Home on the slider goes to
    step 0 (region gone, picture changed), Play advances; no request leaves 127.0.0.1."""
    from selenium.webdriver.common.by import By
    from selenium.webdriver.common.keys import Keys

    viewer = Viewer([run_from_result(path3_result)], fps=20).start(port=0)
    try:
        browser.get(viewer.url)
        found: dict[str, int] = {}

        def robot_drawn() -> bool:
            found.update(
                _hue_counts(shot := _screenshot(browser), _scene_mask(browser, shot.shape))
            )
            return all(found[c] > 150 for c in ("orange", "green", "red")) and found["blue"] > 150

        _wait_until(robot_drawn, 45, "the robot to be drawn")
        before = _screenshot(browser)
        _keep("viewer_last_step", before)
        mask = _scene_mask(browser, before.shape)
        assert f"**step {viewer.max_step}**" not in _page_text(browser)  # rendered, not raw
        assert f"step {viewer.max_step}" in _page_text(browser)

        slider = browser.find_element(By.CSS_SELECTOR, "[role=slider]")
        slider.click()
        slider.send_keys(Keys.HOME)
        _wait_until(lambda: viewer.step == 0, 15, "the slider to reach the server")

        def region_gone() -> bool:
            return _hue_counts(_screenshot(browser), mask)["blue"] < 20

        _wait_until(region_gone, 15, "the picture of step 0")
        after = _screenshot(browser)
        _keep("viewer_step_0", after)
        changed = np.any(np.abs(after.astype(int) - before.astype(int)) > 40, axis=2) & mask
        assert changed.sum() > 500
        counts = _hue_counts(after, mask)
        assert all(counts[c] > 150 for c in ("orange", "green", "red"))  # still a robot
        assert "step 0" in _page_text(browser)

        browser.find_element(By.XPATH, "//button[normalize-space()='Play']").click()
        _wait_until(lambda: viewer.step > 0, 15, "Play to advance the step")
    finally:
        viewer.stop()
    assert_only_local_requests(browser)


def assert_only_local_requests(driver) -> None:
    """Chromium's network log holds requests, and none leaves 127.0.0.1."""
    requests = [
        json.loads(entry["message"])["message"]["params"]["request"]["url"]
        for entry in driver.get_log("performance")
        if json.loads(entry["message"])["message"]["method"] == "Network.requestWillBeSent"
    ]
    local = ("http://127.0.0.1:", "ws://127.0.0.1:", "data:", "blob:", "chrome:", "about:")
    assert requests and all(url.startswith(local) for url in requests), requests


def test_wait_stops_the_server_on_sigterm(path3_result):
    """wait() returns, with the server stopped, when the process gets SIGTERM (as from kill)."""
    import signal
    import threading

    viewer = Viewer([run_from_result(path3_result)]).start(port=0)
    before = signal.getsignal(signal.SIGTERM)
    timer = threading.Timer(0.5, os.kill, (os.getpid(), signal.SIGTERM))
    timer.start()
    started = time.monotonic()
    viewer.wait()
    timer.join()
    assert time.monotonic() - started < 10
    assert viewer._server is None
    assert signal.getsignal(signal.SIGTERM) == before
