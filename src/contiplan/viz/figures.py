"""Static figures of tracking runs (matplotlib, Agg canvas): 3D view, top view, deviation plot.

The 3D and top views show the robot at several steps along the run (earlier postures in grey,
the last one coloured by segment), the path, the blue *deviation region* between the body and
the track its head laid (its width at a body point is that point's distance to ``Gamma_k``,
so its widest place is the step's deviation ``d_k``), and the obstacles of the run's scene.
All lengths are in mm.
"""

from __future__ import annotations

import io
import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from contiplan.errors import InvalidInputError
from contiplan.io import atomic_write_bytes, check_output_file
from contiplan.viz._deps import check_dpi, new_figure
from contiplan.viz.geometry import deviation_ribbon, shape_mesh, shape_outline_xy
from contiplan.viz.run import RunData
from contiplan.viz.shapes import FIGURE_TRIANGLES, shapes_bounds

# Segment i of the final posture is drawn in SEGMENT_COLORS[i % len]; the blue of the deviation
# region (as in the paper's Fig. 7) is kept out of this palette so the two never look alike.
SEGMENT_COLORS = ("#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2")
REGION_COLOR = "#1f77b4"
PATH_COLOR = "#000000"
GHOST_COLOR = "#7f7f7f"
OBSTACLE_COLOR = "#8c8c8c"
IMAGE_FORMATS = ("png", "svg", "pdf", "jpg", "jpeg")
_SHARED_LABELS = ("path", "deviation region", "obstacle")


def snapshot_steps(run: RunData, count: int = 5) -> list[int]:
    """``count`` steps spread evenly over the run, 0 and the last step included, ascending."""
    if count < 1:
        raise InvalidInputError(f"the number of snapshots must be at least 1, got {count}")
    if count == 1 or run.steps == 0:
        return [run.steps]
    return sorted({round(float(s)) for s in np.linspace(0, run.steps, count)})


def _path_line(run: RunData) -> np.ndarray:
    """The path from the initial tip through ``Q_1..Q_p``, shape (p+1, 3)."""
    start = run.body(0)[-1, -1]
    return np.vstack([start, run.path_points])


def scene_bounds(runs: Sequence[RunData]) -> tuple[np.ndarray, np.ndarray]:
    """Bounding box ``(lower, upper)`` (each (3,), mm) of bodies, paths and obstacles."""
    points = []
    for run in runs:
        points.append(_path_line(run))
        points.extend(run.body(k).reshape(-1, 3) for k in range(0, run.steps + 1))
        box = shapes_bounds(run.obstacles)
        if box is not None:
            points.extend(box)
    stacked = np.vstack(points)
    return stacked.min(axis=0), stacked.max(axis=0)


def _view_azimuth(run: RunData) -> float:
    """Azimuth (deg) looking across the path's main horizontal direction, so bends show."""
    xy = _path_line(run)[:, :2]
    xy = xy - xy.mean(axis=0)
    if not np.any(np.abs(xy) > 1e-9):
        return -60.0
    direction = np.linalg.svd(xy, full_matrices=False)[2][0]
    if direction[0] < 0:
        direction = -direction
    return math.degrees(math.atan2(direction[1], direction[0])) - 90.0 + 15.0


def axis_limits(
    lower: np.ndarray, upper: np.ndarray, min_fraction: float = 0.3, pad: float = 0.06
) -> np.ndarray:
    """Limits (d, 2) around a box (each (d,), mm), every axis at least ``min_fraction`` of the
    widest one (so a planar run keeps some depth), padded; drawn at one scale on all axes."""
    lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    center = (lower + upper) / 2
    widest = max(float(np.max(upper - lower)), 1.0)
    half = np.maximum(upper - lower, min_fraction * widest) / 2 + pad * widest
    return np.stack([center - half, center + half], axis=1)


def draw_3d(
    ax: Any,
    run: RunData,
    steps: Sequence[int] | None = None,
    *,
    region: bool = True,
    limits: tuple[np.ndarray, np.ndarray] | None = None,
    legend: bool = True,
    zoom: float = 1.0,
) -> None:
    """Draw a run on a 3D axes.

    Args:
        ax: A matplotlib ``Axes3D``.
        run: The run.
        steps: Steps at which the robot is drawn (default :func:`snapshot_steps`); the last is
            drawn coloured by segment, the others in grey.
        region: Draw the deviation region at the last drawn step.
        limits: Bounding box to frame (default the run's own, see :func:`scene_bounds`).
        legend: Add a legend.
        zoom: Magnification of the 3D box within the axes.
    """
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    steps = list(snapshot_steps(run) if steps is None else steps)
    path = _path_line(run)
    ax.plot(*path.T, color=PATH_COLOR, ls="--", lw=1.2, label="path", zorder=5)
    if region and steps[-1] > 0:
        quads = deviation_ribbon(run.body(steps[-1]), run.track(steps[-1]))
        collection = Poly3DCollection(
            quads, facecolor=REGION_COLOR, edgecolor=REGION_COLOR, linewidths=0.3, alpha=0.35,
            label="deviation region",
        )  # fmt: skip
        ax.add_collection3d(collection)
    for shape in run.obstacles:
        vertices, faces = shape_mesh(shape, FIGURE_TRIANGLES)
        ax.add_collection3d(
            Poly3DCollection(
                vertices[faces], facecolor=OBSTACLE_COLOR, edgecolor="none", alpha=0.3,
                label="obstacle" if shape is run.obstacles[0] else None,
            )
        )  # fmt: skip
    for index, k in enumerate(steps[:-1]):
        body = run.body(k).reshape(-1, 3)
        alpha = 0.35 + 0.4 * index / max(len(steps) - 1, 1)
        label = f"robot at steps {', '.join(map(str, steps[:-1]))}" if index == 0 else None
        ax.plot(*body.T, color=GHOST_COLOR, lw=2.0, alpha=alpha, label=label)
    final = run.body(steps[-1])
    for i, segment in enumerate(final):
        ax.plot(*segment.T, color=SEGMENT_COLORS[i % len(SEGMENT_COLORS)], lw=3.0,
                label=f"segment {i + 1} (step {steps[-1]})")  # fmt: skip
    joints = np.vstack([final[:, 0], final[-1:, -1]])
    ax.scatter(*joints.T, color="k", s=10, depthshade=False, zorder=6)
    lower, upper = scene_bounds([run]) if limits is None else limits
    box = axis_limits(lower, upper)
    ax.set_xlim(*box[0])
    ax.set_ylim(*box[1])
    ax.set_zlim(*box[2])
    # Box sides proportional to the ranges: one mm is as long along every axis.
    ax.set_box_aspect(tuple(box[:, 1] - box[:, 0]), zoom=zoom)
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_zlabel("z [mm]", labelpad=8)
    ax.set_proj_type("ortho")
    ax.view_init(elev=18, azim=_view_azimuth(run))
    if legend:
        ax.legend(loc="upper left", fontsize=7, framealpha=0.8)


def draw_top(
    ax: Any,
    run: RunData,
    steps: Sequence[int] | None = None,
    *,
    region: bool = True,
    limits: tuple[np.ndarray, np.ndarray] | None = None,
    legend: bool = False,
) -> None:
    """Draw the top view (looking down the base z axis) of a run on a 2D axes (see draw_3d)."""
    from matplotlib.collections import PolyCollection
    from matplotlib.patches import Polygon

    steps = list(snapshot_steps(run) if steps is None else steps)
    for index, shape in enumerate(run.obstacles):
        outline = Polygon(
            shape_outline_xy(shape), closed=True, facecolor=OBSTACLE_COLOR, edgecolor="none",
            alpha=0.3, label="obstacle" if index == 0 else None,
        )  # fmt: skip
        ax.add_patch(outline)
    if region and steps[-1] > 0:
        quads = deviation_ribbon(run.body(steps[-1]), run.track(steps[-1]))
        ax.add_collection(
            PolyCollection(
                quads[:, :, :2], facecolor=REGION_COLOR, edgecolor=REGION_COLOR, linewidths=0.3,
                alpha=0.35, label="deviation region",
            )
        )  # fmt: skip
    path = _path_line(run)
    ax.plot(path[:, 0], path[:, 1], color=PATH_COLOR, ls="--", lw=1.2, label="path", zorder=5)
    for index, k in enumerate(steps[:-1]):
        body = run.body(k).reshape(-1, 3)
        alpha = 0.25 + 0.45 * index / max(len(steps) - 1, 1)
        ax.plot(body[:, 0], body[:, 1], color=GHOST_COLOR, lw=1.5, alpha=alpha)
    final = run.body(steps[-1])
    for i, segment in enumerate(final):
        ax.plot(segment[:, 0], segment[:, 1], color=SEGMENT_COLORS[i % len(SEGMENT_COLORS)],
                lw=3.0, label=f"segment {i + 1}")  # fmt: skip
    lower, upper = scene_bounds([run]) if limits is None else limits
    box = axis_limits(lower[:2], upper[:2], min_fraction=0.5)
    ax.set_xlim(*box[0])
    ax.set_ylim(*box[1])
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.grid(True, lw=0.3, alpha=0.5)
    if legend:
        ax.legend(loc="best", fontsize=7, framealpha=0.8)


def draw_deviation(ax: Any, runs: RunData | Sequence[RunData], mark_step: int | None = None) -> Any:
    """Deviation ``d_k`` per step (mm) of one or several runs; clearance on a twin axis.

    Returns the twin axes of the clearance when some run has per-step clearance, else None.
    """
    runs = [runs] if isinstance(runs, RunData) else list(runs)
    single = len(runs) == 1
    twin = None
    for index, run in enumerate(runs):
        steps = np.arange(1, run.steps + 1)
        color = REGION_COLOR if single else f"C{index % 10}"
        max_tip = float(np.nanmax(run.tip_error_mm)) if run.steps else float("nan")
        label = f"deviation $d_k$ (max {run.error_mm:.2f} mm)" if single else (
            f"{run.label}: max {run.error_mm:.2f} mm"
        )  # fmt: skip
        ax.plot(steps, run.deviation_mm, color=color, lw=1.6, label=label)
        if single:
            ax.axhline(run.error_mm, color=color, lw=0.8, ls=":")
            ax.plot([], [], " ", label=f"max tip error {max_tip:.2g} mm")
        if mark_step is not None and 1 <= mark_step <= run.steps:
            ax.plot(mark_step, run.deviation_mm[mark_step - 1], "o", color=color, ms=5)
        if run.clearance_mm is not None:
            if twin is None:
                twin = ax.twinx()
                twin.set_ylabel("clearance [mm]")
            twin.plot(steps, run.clearance_mm, color="#d62728" if single else color, lw=1.0,
                      ls="-." , label=f"clearance{'' if single else ' ' + run.label}")  # fmt: skip
            if run.safe_distance_mm is not None:
                twin.axhline(run.safe_distance_mm, color="#d62728", lw=0.8, ls=":",
                             label="safe distance")  # fmt: skip
    ax.set_xlabel("step k")
    ax.set_ylabel("deviation [mm]")
    ax.set_ylim(bottom=0)
    ax.grid(True, lw=0.3, alpha=0.5)
    handles, labels = ax.get_legend_handles_labels()
    if twin is not None:
        more_handles, more_labels = twin.get_legend_handles_labels()
        handles, labels = handles + more_handles, labels + more_labels
    ax.legend(handles, labels, loc="best", fontsize=7, framealpha=0.8)
    return twin


def run_title(run: RunData) -> str:
    """``label on robot: Error_path x mm (mean y mm)``, plus the status if the run stopped."""
    title = (
        f"{run.label} on {run.robot.name}: Error_path {run.error_mm:.2f} mm "
        f"(mean {run.mean_deviation_mm:.2f} mm)"
    )
    if run.min_clearance_mm is not None:
        title += f", min clearance {run.min_clearance_mm:.2f} mm"
    if not run.completed:
        title += f"\n{run.status}"
    return title


def result_figure(run: RunData, snapshots: int = 5, dpi: float = 100.0) -> Any:
    """The figure of one run: 3D view (left), top view and deviation per step (right).

    Args:
        run: The run.
        snapshots: Number of steps at which the robot is drawn (first and last included).
        dpi: Resolution.

    Returns:
        A ``matplotlib.figure.Figure`` on an Agg canvas.
    """
    steps = snapshot_steps(run, snapshots)
    figure = new_figure(13.0, 7.0, dpi)
    grid = figure.add_gridspec(2, 2, width_ratios=(1.35, 1.0), hspace=0.3, wspace=0.15)
    ax3d = figure.add_subplot(grid[:, 0], projection="3d")
    draw_3d(ax3d, run, steps)
    ax3d.set_title("3D view", fontsize=10)
    top = figure.add_subplot(grid[0, 1])
    draw_top(top, run, steps)
    top.set_title("top view", fontsize=10)
    dev = figure.add_subplot(grid[1, 1])
    draw_deviation(dev, run)
    dev.set_title("deviation per step", fontsize=10)
    figure.suptitle(run_title(run), fontsize=12)
    figure.subplots_adjust(left=0.02, right=0.95, top=0.9, bottom=0.08)
    return figure


def grid_figure(
    rows: Sequence[Sequence[RunData]],
    row_labels: Sequence[str],
    title: str,
    *,
    snapshots: int = 4,
    deviation_column: bool = True,
    panel_in: float = 3.2,
    dpi: float = 100.0,
) -> Any:
    """A grid of runs, as the paper's Figs. 7 and 8: per row of runs, a row of 3D views and a
    row of top views below it; optionally a last column comparing the rows' deviations.

    Args:
        rows: ``rows[r][c]``: the run of row r (a path), column c (an IV or a planner).
        row_labels: One label per row (e.g. the path name).
        title: Figure title.
        snapshots: Robot postures drawn per panel.
        deviation_column: Add a column with every run's deviation per step.
        panel_in: Panel size, inches.
        dpi: Resolution.
    """
    if len(rows) != len(row_labels) or not rows or not all(rows):
        raise InvalidInputError("grid_figure needs one label per row and at least one run a row")
    from matplotlib.ticker import MaxNLocator

    columns = max(len(r) for r in rows) + (1 if deviation_column else 0)
    figure = new_figure(panel_in * columns, panel_in * 2 * len(rows) * 0.8 + 0.8, dpi)
    grid = figure.add_gridspec(2 * len(rows), columns, height_ratios=(1.5, 0.8) * len(rows),
                               hspace=0.6, wspace=0.25)  # fmt: skip
    for r, (runs, row_label) in enumerate(zip(rows, row_labels, strict=True)):
        limits = scene_bounds(runs)
        for c, run in enumerate(runs):
            steps = snapshot_steps(run, snapshots)
            ax3d = figure.add_subplot(grid[2 * r, c], projection="3d")
            draw_3d(ax3d, run, steps, limits=limits, legend=False, zoom=1.2)
            ax3d.set_title(f"{row_label}, {run.label}\nError_path {run.error_mm:.2f} mm",
                           fontsize=9)  # fmt: skip
            ax3d.tick_params(labelsize=6, pad=0)
            for axis in (ax3d.xaxis, ax3d.yaxis, ax3d.zaxis):
                axis.label.set_size(7)
                axis.labelpad = 0
                axis.set_major_locator(MaxNLocator(3))
            top = figure.add_subplot(grid[2 * r + 1, c])
            draw_top(top, run, steps, limits=limits)
            top.tick_params(labelsize=6)
            top.xaxis.label.set_size(7)
            top.yaxis.label.set_size(7)
        if deviation_column:
            dev = figure.add_subplot(grid[2 * r : 2 * r + 2, columns - 1])
            draw_deviation(dev, runs)
            dev.set_title(f"{row_label}: deviation per step", fontsize=9)
    runs = [run for row in rows for run in row]
    figure.legend(
        handles=legend_handles(
            max(run.robot.n for run in runs), any(run.obstacles for run in runs), snapshots > 1
        ),
        loc="upper right", ncol=4, fontsize=9, frameon=False,
    )  # fmt: skip
    figure.suptitle(title, fontsize=13, x=0.02, ha="left")
    figure.subplots_adjust(left=0.03, right=0.98, top=1 - 1.1 / figure.get_figheight(),
                           bottom=0.03)  # fmt: skip
    return figure


def legend_handles(segments: int, obstacles: bool = False, ghosts: bool = True) -> list[Any]:
    """Legend entries shared by every panel: path, region, postures, segments, obstacles."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    handles = [
        Line2D([], [], color=PATH_COLOR, ls="--", lw=1.2, label="path"),
        Patch(facecolor=REGION_COLOR, alpha=0.35, label="deviation region (last step)"),
    ]
    if ghosts:
        handles.append(Line2D([], [], color=GHOST_COLOR, lw=2.0, alpha=0.6, label="earlier steps"))
    handles += [
        Line2D(
            [], [], color=SEGMENT_COLORS[i % len(SEGMENT_COLORS)], lw=3.0, label=f"segment {i + 1}"
        )
        for i in range(segments)
    ]
    if obstacles:
        handles.append(Patch(facecolor=OBSTACLE_COLOR, alpha=0.3, label="obstacle"))
    return handles


def figure_bytes(figure: Any, fmt: str = "png", dpi: float | None = None) -> bytes:
    """The rendered figure as bytes in ``fmt`` (png, svg, pdf, jpg)."""
    fmt = fmt.lower()
    if fmt not in IMAGE_FORMATS:
        choices = ", ".join("." + f for f in IMAGE_FORMATS)
        raise InvalidInputError(f"cannot write a .{fmt} figure: choose one of {choices}")
    buffer = io.BytesIO()
    figure.savefig(buffer, format=fmt, dpi=None if dpi is None else check_dpi(dpi))
    return buffer.getvalue()


def save_figure(figure: Any, path: str | os.PathLike, dpi: float | None = None) -> Path:
    """Write the figure atomically; the format follows the file suffix (png, svg, pdf, jpg)."""
    path = Path(path)
    fmt = path.suffix.lstrip(".").lower()
    if not fmt:
        raise InvalidInputError(f"{path}: give the figure file a suffix (.png, .svg or .pdf)")
    atomic_write_bytes(path, figure_bytes(figure, fmt, dpi))
    return path


def plot_result(
    run: RunData, out: str | os.PathLike, snapshots: int = 5, dpi: float = 100.0
) -> Path:
    """Draw :func:`result_figure` of a run and write it to ``out`` (format from the suffix)."""
    # Check the name before the (slower) drawing, so a bad one fails at once.
    suffix = check_output_file(out, "figure file").suffix.lstrip(".").lower()
    if suffix not in IMAGE_FORMATS:
        raise InvalidInputError(
            f"cannot write {out}: choose a .png, .svg, .pdf or .jpg file for the figure"
        )
    return save_figure(result_figure(run, snapshots, dpi), out)
