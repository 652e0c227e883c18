"""Figures as a person sees them: rendered pixels in known places, and the artists drawn."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.colors import to_rgb

from contiplan.errors import InvalidInputError
from contiplan.paths.polyline import nearest_points
from contiplan.viz.figures import (
    OBSTACLE_COLOR,
    SEGMENT_COLORS,
    grid_figure,
    plot_result,
    result_figure,
    snapshot_steps,
)
from contiplan.viz.geometry import deviation_ribbon
from contiplan.viz.run import load_run, run_from_dict, run_from_result


def _pixels(figure) -> np.ndarray:
    """The rendered figure as an (H, W, 3) uint8 array."""
    figure.canvas.draw()
    return np.asarray(figure.canvas.buffer_rgba())[..., :3].copy()


def _crop(pixels: np.ndarray, ax) -> np.ndarray:
    """The pixels inside an axes' box (display coordinates have y upwards)."""
    box = ax.get_window_extent()
    height = pixels.shape[0]
    return pixels[int(height - box.y1) : int(height - box.y0), int(box.x0) : int(box.x1)]


def _count_near(pixels: np.ndarray, color: str, tolerance: float = 40) -> int:
    target = np.array(to_rgb(color)) * 255
    return int(np.sum(np.linalg.norm(pixels.astype(float) - target, axis=2) < tolerance))


def _at(pixels: np.ndarray, ax, point) -> np.ndarray:
    """The pixel colour at data point ``point`` (x, y) of a 2D axes."""
    x, y = ax.transData.transform(point)
    return pixels[round(float(pixels.shape[0] - y)), round(float(x))].astype(float)


@pytest.fixture(scope="module")
def plain_figure(path3_result):
    """The figure of the Path3 run (no scene) and its run."""
    run = run_from_result(path3_result)
    return result_figure(run), run


def test_figure_has_its_panels_title_and_legend(plain_figure):
    """Three panels (3D, top, deviation), a title naming planner and error, a full legend."""
    figure, run = plain_figure
    ax3d, top, dev = figure.axes[:3]
    title = figure.texts[0].get_text() if figure.texts else figure._suptitle.get_text()
    assert "pahf" in title and f"{run.error_mm:.2f} mm" in title
    labels = [t.get_text() for t in ax3d.get_legend().get_texts()]
    assert labels[:2] == ["path", "deviation region"]
    assert all(f"segment {i}" in " ".join(labels) for i in (1, 2, 3))
    assert ax3d.get_zlabel() == "z [mm]" and top.get_xlabel() == "x [mm]"
    assert dev.get_ylabel() == "deviation [mm]"
    line = dev.get_lines()[0]
    np.testing.assert_allclose(line.get_ydata(), run.deviation_mm)


def test_figure_is_not_blank_and_draws_every_segment(plain_figure):
    """The 3D panel shows each segment's colour, the top panel the blue region and the path."""
    figure, run = plain_figure
    pixels = _pixels(figure)
    assert pixels.std() > 20
    ax3d, top = figure.axes[:2]
    for color in SEGMENT_COLORS[: run.robot.n]:
        assert _count_near(_crop(pixels, ax3d), color) > 80, color
    # Path3 leaves the plane: the region shows light blue in the top view, at the rung midpoint
    # farthest (in x, y) from every line drawn there.
    k = run.steps
    quads = deviation_ribbon(run.body(k), run.track(k))
    middles = (quads[:, 0] + quads[:, 3]) / 2 * [1, 1, 0]
    lines = [run.body(s).reshape(-1, 3) for s in snapshot_steps(run)] + [run.track(k)]
    clear = np.min(
        [np.linalg.norm(nearest_points(middles, line * [1, 1, 0])[1], axis=1) for line in lines],
        axis=0,
    )
    assert clear.max() > 2.0
    inside = middles[np.argmax(clear), :2]
    r, g, b = _at(pixels, top, inside)
    assert b > r + 20 and b > 200, (r, g, b)
    assert _count_near(_crop(pixels, top), "#000000", 60) > 30  # the dashed path


def test_obstacles_are_drawn_where_they_are(scene_data):
    """With a scene, each obstacle is an artist, and the sphere's top-view centre is grey."""
    run = run_from_dict(scene_data)
    figure = result_figure(run)
    ax3d, top, dev = figure.axes[:3]
    assert sum(1 for c in ax3d.collections if c.get_label() == "obstacle") == 1
    assert len(top.patches) == 3
    pixels = _pixels(figure)
    grey = _at(pixels, top, run.obstacles[0].center[:2])
    expected = 0.3 * np.array(to_rgb(OBSTACLE_COLOR)) * 255 + 0.7 * 255
    np.testing.assert_allclose(grey, expected, atol=12)
    above = np.array([0.0, 2.5 * run.obstacles[0].radius])
    white = _at(pixels, top, run.obstacles[0].center[:2] + above)
    assert white.min() > 240
    labels = [t.get_text() for t in dev.get_legend().get_texts()]
    assert "clearance" in labels and "safe distance" in labels
    assert "min clearance 6.00 mm" in figure._suptitle.get_text()


def test_snapshots_cover_the_run(path3_result):
    """Snapshot steps start at 0, end at the last step and are ascending and distinct."""
    run = run_from_result(path3_result)
    assert snapshot_steps(run, 5) == [0, 12, 25, 38, 50]
    assert snapshot_steps(run, 1) == [50]
    with pytest.raises(InvalidInputError):
        snapshot_steps(run, 0)


def test_grid_has_a_3d_and_top_panel_per_run(path3_result):
    """A 1x2 grid has 2 3D panels, 2 top views and one deviation panel with both curves."""
    runs = [run_from_result(path3_result, "A"), run_from_result(path3_result, "B")]
    figure = grid_figure([runs], ["Path3"], "test")
    names = [ax.name for ax in figure.axes]
    assert names.count("3d") == 2 and names.count("rectilinear") == 3
    deviation = figure.axes[-1]
    assert len(deviation.get_lines()) == 2
    assert _pixels(figure).std() > 20


def test_plot_writes_png_atomically(tmp_path, result_file):
    """plot_result writes a PNG; a bad suffix fails before drawing and leaves nothing."""
    out = plot_result(load_run(result_file), tmp_path / "fig.png", dpi=50)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(InvalidInputError, match=r"\.png"):
        plot_result(load_run(result_file), tmp_path / "fig.bmp")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fig.png", "run.json"]
