"""The calibration report (``contiplan.calibration/1`` JSON) and its figure."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from contiplan.calibration.fit import CalibrationResult, Errors
from contiplan.calibration.recording import Recording
from contiplan.errors import InvalidInputError

REPORT_FORMAT = "contiplan.calibration/1"


def _errors(errors: Errors | None) -> dict[str, Any] | None:
    if errors is None:
        return None
    return {
        "rows": errors.rows,
        "rmse_mm": errors.rmse_mm,
        "centered_rmse_mm": errors.centered_rmse_mm,
        "max_mm": errors.max_mm,
        "per_label": {
            label: {"rows": rows, "rmse_mm": rmse, "centered_rmse_mm": centered}
            for label, (rows, rmse, centered) in errors.per_label.items()
        },
    }


def report_dict(result: CalibrationResult, sources: dict[str, str] | None = None) -> dict:
    """JSON-ready report: errors (train, validation, per label), parameters, ablation, timing.

    ``centered_rmse_mm`` is the RMSE after removing the mean error vector. ``ablation`` has
    one row per parameter group, left out of the chosen model (``-group``) or added to it
    (``+group``), with the chosen model first and the base model last.
    """
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    fit = result.fit
    return {
        "format": REPORT_FORMAT,
        "robot": result.robot.name,
        "sources": {k: v for k, v in (sources or {}).items() if v is not None},
        "groups": list(fit.groups),
        "fit": {
            "seconds": fit.seconds,
            "evaluations": fit.evaluations,
            "cost": fit.cost,
            "cpus": os.cpu_count(),
            "load_average": list(load),
        },
        "train": _errors(result.train),
        "validation": _errors(result.validation),
        "parameters": [value._asdict() for value in fit.values],
        "ablation": [row._asdict() for row in result.ablation],
    }


def calibrated_toml(result: CalibrationResult, source: str) -> str:
    """The calibrated robot as TOML, headed by a comment naming its recording and its errors."""
    errors = f"train {result.train.centered_rmse_mm:.2f} mm"
    if result.validation is not None:
        errors += f", validation {result.validation.centered_rmse_mm:.2f} mm"
    return (
        f"# calibrated by contiplan calibrate from {source} "
        f"(tip RMSE without mean offset: {errors})\n" + result.robot.to_toml()
    )


def summary(result: CalibrationResult) -> str:
    """A few lines for people: fit size and time, errors, the ablation's validation errors."""
    fit = result.fit
    line = (
        f"{result.robot.name}: {result.train.rows} rows, {len(fit.values)} parameters "
        f"({', '.join(fit.groups) or 'base only'}) in {fit.seconds:.1f} s; tip RMSE train "
        f"{result.train.rmse_mm:.2f} mm ({result.train.centered_rmse_mm:.2f} without mean offset)"
    )
    if result.validation is not None:
        line += (
            f", validation {result.validation.rmse_mm:.2f} mm "
            f"({result.validation.centered_rmse_mm:.2f})"
        )
    lines = [line]
    for row in result.ablation[1:]:
        lines.append(
            f"  {row.change:12s} validation {row.validation_centered_mm:.2f} mm "
            f"(train {row.train_centered_mm:.2f} mm)"
        )
    return "\n".join(lines)


def check_figure_file(path: str | os.PathLike) -> None:
    """Fail early (before a fit) on a figure name without an image suffix or without matplotlib."""
    from contiplan.viz._deps import require_matplotlib
    from contiplan.viz.figures import IMAGE_FORMATS

    require_matplotlib()
    if Path(path).suffix.lstrip(".").lower() not in IMAGE_FORMATS:
        raise InvalidInputError(f"cannot write {path}: choose a .png, .svg, .pdf or .jpg file")


def calibration_figure(
    result: CalibrationResult, train: Recording, validation: Recording | None, dpi: float = 100.0
) -> Any:
    """Measured and predicted tip coordinates over the rows, and the ablation (if any)."""
    from contiplan.viz._deps import new_figure

    figure = new_figure(12.0, 8.0, dpi)
    grid = figure.add_gridspec(2, 2, width_ratios=(3, 1))
    model = result.fit.model
    panels = [("train", train, result.train)]
    if validation is not None:
        panels.append(("validation", validation, result.validation))
    for row, (name, recording, errors) in enumerate(panels):
        axes = figure.add_subplot(grid[row, 0])
        predicted = model.predict(recording.positions).tips
        for k, axis in enumerate("xyz"):
            line = axes.plot(recording.tips[:, k], lw=1.2, label=f"measured {axis}")[0]
            axes.plot(predicted[:, k], lw=0.9, ls="--", color=line.get_color(),
                      label=f"predicted {axis}")  # fmt: skip
        axes.set_title(
            f"{name}: tip RMSE {errors.rmse_mm:.2f} mm, without mean offset "
            f"{errors.centered_rmse_mm:.2f} mm ({errors.rows} rows)"
        )
        axes.set_xlabel("row")
        axes.set_ylabel("tip (mm, measurement frame)")
        axes.legend(ncol=3, fontsize=7)
    bars = figure.add_subplot(grid[:, 1])
    rows = [r for r in result.ablation if r.validation_centered_mm is not None]
    if rows:
        values = [r.validation_centered_mm for r in rows]
        bars.barh(np.arange(len(rows)), values, color=["C2"] + ["C0"] * (len(rows) - 1))
        bars.set_yticks(np.arange(len(rows)), [r.change for r in rows])
        bars.invert_yaxis()
        bars.set_xlabel("validation RMSE without mean offset (mm)")
        bars.set_title("ablation")
        for y, v in enumerate(values):
            bars.text(v, y, f" {v:.2f}", va="center", fontsize=8)
    else:
        bars.set_axis_off()
    figure.tight_layout()
    return figure


def plot_calibration(
    result: CalibrationResult,
    train: Recording,
    validation: Recording | None,
    out: str | os.PathLike,
    dpi: float = 100.0,
) -> Path:
    """Write :func:`calibration_figure` to ``out`` (png, svg, pdf or jpg)."""
    from contiplan.viz.figures import save_figure

    check_figure_file(out)
    return save_figure(calibration_figure(result, train, validation, dpi), out)
