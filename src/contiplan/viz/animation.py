"""Animations of tracking runs: GIF (Pillow) or MP4 (ffmpeg, when a writer is installed).

Each frame shows the robot at one step in 3D, the track laid so far, the deviation region at
that step and the deviation curve with the current step marked.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from contiplan.errors import InvalidInputError, MissingDependencyError
from contiplan.io import atomic_write_bytes, check_output_file
from contiplan.viz._deps import new_figure
from contiplan.viz.figures import draw_3d, draw_deviation, run_title, scene_bounds
from contiplan.viz.run import RunData

ANIMATION_FORMATS = ("gif", "mp4")


def frame_steps(run: RunData, max_frames: int = 120) -> list[int]:
    """The steps shown, 0 to the last, at most ``max_frames`` of them, evenly spread."""
    if max_frames < 2:
        raise InvalidInputError(f"an animation needs at least 2 frames, got {max_frames}")
    count = min(run.steps + 1, max_frames)
    return sorted({round(float(s)) for s in np.linspace(0, run.steps, count)})


def _ffmpeg_available() -> bool:
    """Whether matplotlib can write MP4: ffmpeg on PATH, or the one imageio-ffmpeg ships."""
    from matplotlib import animation, rcParams

    if animation.writers.is_available("ffmpeg"):
        return True
    try:
        import imageio_ffmpeg
    except ImportError:
        return False
    rcParams["animation.ffmpeg_path"] = imageio_ffmpeg.get_ffmpeg_exe()
    return animation.writers.is_available("ffmpeg")


def _writer(fmt: str, fps: float):
    from matplotlib import animation

    if fmt == "gif":
        return animation.PillowWriter(fps=fps)
    if not _ffmpeg_available():
        raise MissingDependencyError(
            "writing MP4 needs ffmpeg (apt-get install ffmpeg, or pip install imageio-ffmpeg);"
            " write a .gif instead"
        )
    return animation.FFMpegWriter(fps=fps, codec="libx264", extra_args=["-pix_fmt", "yuv420p"])


def animate_result(
    run: RunData,
    out: str | os.PathLike,
    *,
    fps: float = 10.0,
    max_frames: int = 120,
    dpi: float = 80.0,
    progress: bool = False,
) -> Path:
    """Write an animation of a run to ``out`` (``.gif`` or ``.mp4``), atomically.

    Args:
        run: The run.
        out: Target file; its suffix picks the format.
        fps: Frames per second.
        max_frames: Most frames (steps are subsampled evenly beyond that).
        dpi: Resolution of the frames.
        progress: Show a progress bar over the frames.

    Returns:
        The written path.

    Raises:
        InvalidInputError: Unknown suffix, or bad fps / frame count.
        MissingDependencyError: MP4 asked for but no ffmpeg writer is available.
    """
    out = check_output_file(out, "animation file")  # before any frame is drawn
    fmt = out.suffix.lstrip(".").lower()
    if fmt not in ANIMATION_FORMATS:
        raise InvalidInputError(f"cannot write {out}: an animation is a .gif or .mp4 file")
    if not (np.isfinite(fps) and 0 < fps <= 60):
        raise InvalidInputError(f"fps must be in (0, 60], got {fps}")
    steps = frame_steps(run, max_frames)
    writer = _writer(fmt, fps)
    limits = scene_bounds([run])
    figure = new_figure(10.0, 6.0, dpi)
    grid = figure.add_gridspec(1, 2, width_ratios=(1.5, 1.0), wspace=0.2)
    ax3d = figure.add_subplot(grid[0, 0], projection="3d")
    dev = figure.add_subplot(grid[0, 1])
    figure.suptitle(run_title(run), fontsize=11)
    figure.subplots_adjust(left=0.0, right=0.9, top=0.88, bottom=0.1)

    # The deviation panel is drawn once; each frame moves its marker (redrawing it is slow).
    draw_deviation(dev, run)
    marker = dev.plot([], [], "o", color="k", ms=6, zorder=10)[0]

    def draw(k: int) -> None:
        ax3d.cla()
        draw_3d(ax3d, run, [k], limits=limits)
        ax3d.set_title(f"step {k} of {run.steps}", fontsize=10)
        deviation = run.value_at("deviation_mm", k)
        marker.set_data(*(([k], [deviation]) if deviation is not None else ([], [])))
        dev.set_title(
            "deviation per step" + ("" if deviation is None else f": d_{k} = {deviation:.2f} mm"),
            fontsize=10,
        )

    frames: Any = steps
    if progress:
        from tqdm import tqdm

        frames = tqdm(steps, desc=f"animate {out.name}", unit="frame", leave=False)
    # The writers need a real file name: render into a private folder, then move the finished
    # bytes into place in one atomic write. Frames are grabbed one by one (a FuncAnimation
    # would draw every frame twice).
    with tempfile.TemporaryDirectory(prefix="contiplan-anim-") as folder:
        temporary = Path(folder) / f"run.{fmt}"
        with writer.saving(figure, str(temporary), dpi):
            for k in frames:
                draw(k)
                writer.grab_frame()
        atomic_write_bytes(out, temporary.read_bytes())
    return out
