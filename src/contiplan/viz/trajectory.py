"""Figure of a ``contiplan.trajectory/1`` file: actuator positions, velocities and accelerations
over time, each actuator's limits drawn as dashed lines in its colour (mm, s)."""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from contiplan.errors import FileFormatError
from contiplan.viz._deps import new_figure, require_matplotlib
from contiplan.viz.figures import save_figure

_ROWS = (
    ("positions", "position (mm)", ("min_position", "max_position")),
    ("velocities", "velocity (mm/s)", ("max_velocity",)),
    ("accelerations", "acceleration (mm/s²)", ("max_acceleration",)),
)


def trajectory_figure(data: dict[str, Any], dpi: float = 100.0) -> Any:
    """Three stacked plots over time; ``data`` as :func:`contiplan.export.read_trajectory`."""
    names = data["joint_names"]
    try:
        times = np.array([p["time_from_start"] for p in data["points"]], dtype=float)
        series = {
            key: np.array([p[key] for p in data["points"]], dtype=float).reshape(len(times), -1)
            for key, _, _ in _ROWS
        }
    except (KeyError, TypeError, ValueError):
        raise FileFormatError("trajectory points lack times, positions, velocities or "
                              "accelerations") from None  # fmt: skip
    figure = new_figure(11.0, 9.0, dpi)
    axes = figure.subplots(3, 1, sharex=True)
    palette = require_matplotlib().colormaps["tab10" if len(names) <= 10 else "tab20"]
    colors = [palette(i % palette.N) for i in range(len(names))]
    limits = data.get("limits", {})
    for ax, (key, label, limit_keys) in zip(axes, _ROWS, strict=True):
        for a, name in enumerate(names):
            ax.plot(times, series[key][:, a], color=colors[a], lw=1.2, label=name)
            bounds = limits.get(name, {})
            for limit_key in limit_keys:
                value = bounds.get(limit_key)
                if not isinstance(value, int | float) or not math.isfinite(value):
                    continue
                levels = (value,) if key == "positions" else (value, -value)
                for level in levels:
                    ax.axhline(level, color=colors[a], ls="--", lw=0.8, alpha=0.6)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time (s)")
    axes[0].legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    status = "" if data.get("completed", True) else " (plan stopped early)"
    duration = data.get("duration_s", times[-1] if times.size else 0.0)
    figure.suptitle(
        f"{data.get('robot', {}).get('name', 'robot')}: {len(names)} actuators, "
        f"{duration:.3f} s{status}; dashed: limits"
    )
    figure.tight_layout()
    return figure


def plot_trajectory(data: dict[str, Any], out: str | os.PathLike, dpi: float = 100.0) -> Path:
    """Draw :func:`trajectory_figure` to ``out`` (png, svg, pdf or jpg), atomically."""
    return save_figure(trajectory_figure(data, dpi), out, dpi)
