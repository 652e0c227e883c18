"""Fitting the quasi-static model to a recording: scipy ``least_squares`` with a robust loss.

Parameter groups (each can be left out; the report's ablation says what each one buys):

- always: the base origin in the measurement frame (3) and, unless ``stiffness`` is fitted, one
  stiffness shared by all segments (1);
- ``frame``: rotation of the base frame in the measurement frame (3);
- ``marker``: marker position in the tip frame (3);
- ``offset``: each segment's tendon angular offset (n, or n - 1 with ``frame``: a turn of every
  tendon about the base z axis is the same as a turn of the frame);
- ``deviation``: each tendon's angle beyond even spacing (a - n);
- ``distance``: each segment's effective tendon distance (gain) (n);
- ``slack``: each tendon's slack (a);
- ``stiffness``: each segment's bending stiffness over the tendon stiffness (n);
- ``hysteresis``: each segment's friction element (n), fitted after the rest (the energy is
  then no longer a function of the current row alone).

Angles start on a coarse grid (frame yaw, then each segment's offset), the rest at nominal
values; the uncertainties are the usual ones of (reweighted) least squares, ``s^2 (J^T W J)^-1``,
assuming independent errors per row (consecutive rows are not quite, so they are optimistic).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from scipy.optimize import least_squares

from contiplan.calibration.model import TendonModel
from contiplan.calibration.recording import Recording
from contiplan.errors import InvalidInputError, RecordingError
from contiplan.kinematics.robot import Calibration, Robot

GROUPS = ("frame", "marker", "offset", "deviation", "distance", "slack", "stiffness", "hysteresis")
# Chosen by the ablation on the shared three-segment robot (docs/calibration.md): the marker
# offset raised the validation error, hysteresis left it within the spread of fits at twice the
# fit time; the others lowered it, or left it within 0.1 mm at no cost.
DEFAULT_GROUPS = ("frame", "offset", "deviation", "distance", "slack", "stiffness")
_GRID = 12  # angles tried per grid coordinate (30 degrees apart)
_HYSTERESIS_START, _HYSTERESIS_MAX = 0.005, 0.2  # rad


def parse_groups(text: str | None) -> tuple[str, ...]:
    """``"frame,offset"`` -> the groups; None -> :data:`DEFAULT_GROUPS`; ``"all"`` -> all."""
    if text is None:
        return DEFAULT_GROUPS
    if text.strip() == "all":
        return GROUPS
    groups = tuple(g.strip() for g in text.split(",") if g.strip())
    unknown = set(groups) - set(GROUPS)
    if unknown:
        raise InvalidInputError(
            f"unknown parameter group(s) {', '.join(sorted(unknown))} (known: {', '.join(GROUPS)})"
        )
    return groups


class FittedValue(NamedTuple):
    """One fitted parameter: ``name`` (e.g. ``seg2_offset``), value, 1-sigma, unit."""

    name: str
    group: str
    value: float
    std: float
    unit: str


class Errors(NamedTuple):
    """Tip errors of a model on a recording (mm).

    Attributes:
        rows: Number of rows.
        rmse_mm: Root mean square of the 3D tip error.
        centered_rmse_mm: The same after removing the mean error vector (a constant offset).
        max_mm: Largest 3D tip error.
        per_label: ``{label: (rows, rmse_mm, centered_rmse_mm)}``, ``_hold`` rows counted with
            their pattern.
    """

    rows: int
    rmse_mm: float
    centered_rmse_mm: float
    max_mm: float
    per_label: dict[str, tuple[int, float, float]]


class Fit(NamedTuple):
    """One least-squares fit of some parameter groups.

    Attributes:
        model: The fitted model.
        groups: The groups fitted.
        values: Every fitted parameter with its uncertainty.
        cost: Final robust cost (``least_squares``'s ``cost``).
        evaluations: Residual evaluations (Jacobian columns included).
        seconds: Wall time of the fit.
    """

    model: TendonModel
    groups: tuple[str, ...]
    values: tuple[FittedValue, ...]
    cost: float
    evaluations: int
    seconds: float


def tip_errors(predicted: np.ndarray, recording: Recording) -> Errors:
    """RMSE, offset-free RMSE and max of predicted (m, 3) against measured tips, per label."""
    assert recording.tips is not None
    error = predicted - recording.tips

    def summary(e: np.ndarray) -> tuple[int, float, float]:
        rmse = float(np.sqrt(np.mean(np.sum(e**2, axis=1))))
        centered = float(np.sqrt(np.mean(np.sum((e - e.mean(axis=0)) ** 2, axis=1))))
        return len(e), rmse, centered

    patterns = np.array([label.removesuffix("_hold") for label in recording.labels])
    per_label = {str(p): summary(error[patterns == p]) for p in dict.fromkeys(patterns)}
    rows, rmse, centered = summary(error)
    return Errors(rows, rmse, centered, float(np.max(np.linalg.norm(error, axis=1))), per_label)


class _Block(NamedTuple):
    group: str
    names: tuple[str, ...]
    unit: str
    start: np.ndarray
    lower: float
    upper: float


def _blocks(start: TendonModel, groups: Sequence[str], names: Sequence[str]) -> list[_Block]:
    """The parameter vector's layout for ``groups``, starting at ``start``."""
    n, seg = start.n, start.tendon_segment
    cal = start.calibration
    first = [int(np.flatnonzero(seg == i)[0]) for i in range(n)]
    segments = [f"seg{i + 1}" for i in range(n)]
    blocks = [
        _Block("base", tuple(f"frame_t{a}" for a in "xyz"), "mm",
               np.array(cal.frame_translation_mm), -np.inf, np.inf),
    ]  # fmt: skip
    if "frame" in groups:
        blocks.append(_Block("frame", tuple(f"frame_r{a}" for a in "xyz"), "rad",
                             np.array(cal.frame_rotation_rad), -np.inf, np.inf))  # fmt: skip
    if "marker" in groups:
        blocks.append(_Block("marker", tuple(f"marker_{a}" for a in "xyz"), "mm",
                             np.array(cal.marker_mm), -np.inf, np.inf))  # fmt: skip
    if "offset" in groups:
        free = range(1 if "frame" in groups else 0, n)
        blocks.append(_Block("offset", tuple(f"{segments[i]}_offset" for i in free), "rad",
                             start.angles[[first[i] for i in free]], -np.inf, np.inf))  # fmt: skip
    if "deviation" in groups:
        others = [j for j in range(start.count) if j not in first]
        blocks.append(_Block("deviation", tuple(f"{names[j]}_deviation" for j in others), "rad",
                             np.zeros(len(others)), -math.pi / 6, math.pi / 6))  # fmt: skip
    if "distance" in groups:
        blocks.append(_Block("distance", tuple(f"{s}_distance" for s in segments), "mm",
                             start.distance.copy(), 0.05 * start.distance.min(),
                             np.inf))  # fmt: skip
    if "slack" in groups:
        blocks.append(_Block("slack", tuple(f"{name}_slack" for name in names), "mm",
                             start.slack.copy(), -np.inf, np.inf))  # fmt: skip
    if "stiffness" in groups:
        blocks.append(_Block("stiffness", tuple(f"{s}_log_stiffness" for s in segments), "log mm^2",
                             np.log(start.stiffness), -np.inf, np.inf))  # fmt: skip
    else:
        shared = np.mean(np.log(start.stiffness), keepdims=True)
        blocks.append(_Block("base", ("log_stiffness",), "log mm^2", shared, -np.inf, np.inf))
    if "hysteresis" in groups:
        blocks.append(_Block("hysteresis", tuple(f"{s}_hysteresis" for s in segments), "rad",
                             np.maximum(start.hysteresis, _HYSTERESIS_START), 0.0,
                             _HYSTERESIS_MAX))  # fmt: skip
    return blocks


def _apply(x: np.ndarray, blocks: list[_Block], start: TendonModel) -> TendonModel:
    """The model of parameter vector ``x`` (layout ``blocks``) on top of ``start``."""
    n, seg = start.n, start.tendon_segment
    first = [int(np.flatnonzero(seg == i)[0]) for i in range(n)]
    spacing = start.angles - start.angles[first][seg]  # each tendon from its segment's first
    offsets = start.angles[first].copy()
    deviation = np.zeros(start.count)
    cal = dict(start.calibration.to_dict())
    fields: dict[str, object] = {}
    at = 0
    for block in blocks:
        value = x[at : at + len(block.names)]
        at += len(block.names)
        name = block.names[0]
        if name == "frame_tx":
            cal["frame_translation_mm"] = tuple(value)
        elif name == "frame_rx":
            cal["frame_rotation_rad"] = tuple(value)
        elif name == "marker_x":
            cal["marker_mm"] = tuple(value)
        elif block.group == "offset":
            offsets[n - len(value) :] = value
        elif block.group == "deviation":
            deviation[[j for j in range(start.count) if j not in first]] = value
        elif block.group == "distance":
            fields["distance"] = value.copy()
        elif block.group == "slack":
            fields["slack"] = value.copy()
        elif "log_stiffness" in name:
            fields["stiffness"] = np.broadcast_to(np.exp(value), (n,)).copy()
        elif block.group == "hysteresis":
            fields["hysteresis"] = value.copy()
    fields["angles"] = offsets[seg] + spacing + deviation
    return start.replace(calibration=Calibration(**cal), **fields)


def _residuals(model: TendonModel, recording: Recording) -> np.ndarray:
    return (model.predict(recording.positions).tips - recording.tips).ravel()


def _with_best_translation(model: TendonModel, recording: Recording) -> TendonModel:
    """The model with the base origin that removes the mean tip error."""
    error = model.predict(recording.positions).tips - recording.tips
    cal = model.calibration
    moved = np.array(cal.frame_translation_mm) - error.mean(axis=0)
    return model.replace(
        calibration=Calibration(cal.frame_rotation_rad, tuple(moved), cal.marker_mm)
    )


def _grid_start(
    start: TendonModel, recording: Recording, groups: Sequence[str], scale: float
) -> TendonModel:
    """Coarse start for the angles: frame yaw, then each segment's offset, on a 30 degree grid."""

    def cost(model: TendonModel) -> float:
        residual = _residuals(_with_best_translation(model, recording), recording)
        return float(np.sum(np.log1p((residual / scale) ** 2)))

    def rotated(model: TendonModel, segment: int | None, angle: float) -> TendonModel:
        if segment is None:
            cal = model.calibration
            rx, ry, _ = cal.frame_rotation_rad
            return model.replace(calibration=Calibration((rx, ry, angle), cal.frame_translation_mm,
                                                         cal.marker_mm))  # fmt: skip
        angles = model.angles.copy()
        own = model.tendon_segment == segment
        angles[own] += angle - angles[own][0]
        return model.replace(angles=angles)

    coordinates: list[int | None] = []
    if "frame" in groups:
        coordinates.append(None)
    if "offset" in groups:
        coordinates += list(range(0 if "frame" not in groups else 1, start.n))
    best = start
    for _sweep in range(2):
        for coordinate in coordinates:
            trials = [rotated(best, coordinate, 2 * math.pi * k / _GRID) for k in range(_GRID)]
            best = min([*trials, best], key=cost)
    return _with_best_translation(best, recording)


def fit_model(
    start: TendonModel,
    recording: Recording,
    groups: Sequence[str] = DEFAULT_GROUPS,
    *,
    robust_scale_mm: float = 2.0,
    max_evaluations: int = 600,
) -> Fit:
    """Fit ``groups`` of the model to a recording's tips (``least_squares``, soft-L1 loss).

    Args:
        start: The start model (``TendonModel.from_robot`` of the nominal robot).
        recording: Positions and measured tips, m rows in time order.
        groups: Parameter groups to fit (see the module docstring); the others stay at
            ``start``'s values.
        robust_scale_mm: Residual (per coordinate, mm) beyond which the loss grows linearly.
        max_evaluations: Bound on residual evaluations per least-squares stage.

    Raises:
        InvalidInputError: Unknown group.
        RecordingError: No tips, or fewer rows than parameters.
    """
    parse_groups(",".join(groups))  # unknown names fail
    if recording.tips is None:
        raise RecordingError("calibration needs measured tips (tip_x, tip_y, tip_z)")
    groups = tuple(g for g in GROUPS if g in groups)
    names = recording.names
    size = sum(len(b.names) for b in _blocks(start, groups, names))
    if len(recording.tips) < size:
        raise RecordingError(
            f"the recording has {len(recording.tips)} rows for {size} parameters: "
            "record more rows or fit fewer groups"
        )
    began = time.perf_counter()
    grid = _grid_start(start, recording, groups, robust_scale_mm)
    evaluations = 0
    # hysteresis makes the problem depend on the row order: fit it last, from the rest (its
    # block comes last, so the first stage's solution starts the second)
    stages = [tuple(g for g in groups if g != "hysteresis")]
    if "hysteresis" in groups:
        stages.append(groups)
    solved = np.empty(0)
    for stage in stages:
        blocks = _blocks(grid, stage, names)
        x0 = np.concatenate([b.start for b in blocks])
        x0[: solved.size] = solved
        lower = np.concatenate([np.full(len(b.names), b.lower) for b in blocks])
        upper = np.concatenate([np.full(len(b.names), b.upper) for b in blocks])
        solution = least_squares(
            lambda x, b=blocks: _residuals(_apply(x, b, grid), recording),
            np.clip(x0, lower, upper),
            bounds=(lower, upper),
            loss="soft_l1",
            f_scale=robust_scale_mm,
            x_scale="jac",
            max_nfev=max_evaluations,
        )
        evaluations += solution.nfev * (1 + x0.size)
        solved = solution.x
    model = _apply(solved, blocks, grid)
    values = _uncertainties(solution, blocks, robust_scale_mm)
    return Fit(
        model, groups, values, float(solution.cost), evaluations, time.perf_counter() - began
    )


def _uncertainties(solution, blocks: list[_Block], scale: float) -> tuple[FittedValue, ...]:
    """1-sigma of every parameter from the reweighted Gauss-Newton covariance at the solution."""
    residual = solution.fun
    z = (residual / scale) ** 2
    weight = 1.0 / np.sqrt(1.0 + z)  # soft-L1: rho'(z)
    jac = np.asarray(solution.jac)  # least_squares scales it by sqrt(rho'), undo
    jac = jac / np.sqrt(weight)[:, None]
    dof = max(residual.size - solution.x.size, 1)
    variance = float(np.sum(weight * residual**2) / dof)
    info = jac.T @ (weight[:, None] * jac)
    covariance = variance * np.linalg.pinv(info)
    std = np.sqrt(np.maximum(np.diag(covariance), 0.0))
    values, at = [], 0
    for block in blocks:
        for name in block.names:
            value, sigma, unit = float(solution.x[at]), float(std[at]), block.unit
            if unit.startswith("log "):  # report the stiffness itself
                value, sigma, unit = math.exp(value), math.exp(value) * sigma, unit[4:]
                name = name.replace("log_", "")
            values.append(FittedValue(name, block.group, value, sigma, unit))
            at += 1
    return tuple(values)


class AblationRow(NamedTuple):
    """The model with one group toggled: ``change`` is ``"-group"`` or ``"+group"``."""

    change: str
    train_centered_mm: float
    validation_centered_mm: float | None
    validation_rmse_mm: float | None
    seconds: float


class CalibrationResult(NamedTuple):
    """Outcome of :func:`calibrate`.

    Attributes:
        robot: The calibrated robot description.
        fit: The fit of the chosen groups.
        train: Tip errors on the training recording.
        validation: Tip errors on the validation recording, or None.
        ablation: One row per group (left out of the chosen model, or added to it), with the
            chosen model first (``change`` ``"chosen"``) and the base model (no group) last.
    """

    robot: Robot
    fit: Fit
    train: Errors
    validation: Errors | None
    ablation: tuple[AblationRow, ...]


def calibrate(
    robot: Robot,
    train: Recording,
    *,
    validation: Recording | None = None,
    groups: Sequence[str] = DEFAULT_GROUPS,
    ablation: bool = True,
    robust_scale_mm: float = 2.0,
) -> CalibrationResult:
    """Fit the robot's quasi-static model to a recording; optionally check it on another.

    Args:
        robot: The nominal robot (fixed-length tendon segments with actuation tables).
        train: The recording to fit.
        validation: A recording to evaluate on (never fitted).
        groups: Parameter groups to fit.
        ablation: With a validation recording, also fit the model with each group toggled.
        robust_scale_mm: See :func:`fit_model`.

    Raises:
        RobotError: The robot has no (tendon, fixed-length) actuation.
        RecordingError: See :func:`fit_model`; a recording's actuators differ from the robot's.
    """
    start = TendonModel.from_robot(robot)
    from contiplan.actuators import ActuatorMap

    names = ActuatorMap.from_robot(robot).names
    for rec in (train, validation):
        if rec is not None and tuple(rec.names) != tuple(names):
            raise RecordingError("the recording's actuators differ from the robot's")
    chosen = fit_model(start, train, groups, robust_scale_mm=robust_scale_mm)

    def evaluate(fit: Fit) -> tuple[Errors, Errors | None]:
        on_train = tip_errors(fit.model.predict(train.positions).tips, train)
        if validation is None:
            return on_train, None
        return on_train, tip_errors(fit.model.predict(validation.positions).tips, validation)

    def row(change: str, fit: Fit) -> AblationRow:
        on_train, on_val = evaluate(fit)
        return AblationRow(
            change,
            on_train.centered_rmse_mm,
            None if on_val is None else on_val.centered_rmse_mm,
            None if on_val is None else on_val.rmse_mm,
            fit.seconds,
        )

    rows = [row("chosen", chosen)]
    if ablation and validation is not None:
        for group in GROUPS:
            toggled = [g for g in chosen.groups if g != group]
            change = f"-{group}" if group in chosen.groups else f"+{group}"
            if change.startswith("+"):
                toggled.append(group)
            fit = fit_model(start, train, toggled, robust_scale_mm=robust_scale_mm)
            rows.append(row(change, fit))
        rows.append(row("base", fit_model(start, train, (), robust_scale_mm=robust_scale_mm)))
    on_train, on_val = evaluate(chosen)
    return CalibrationResult(chosen.model.to_robot(robot), chosen, on_train, on_val, tuple(rows))
