"""A tracking run as the drawing code reads it from a ``contiplan.track/1`` result.

:class:`RunData` holds the file's numbers, checked for consistent shapes, plus the geometry that
drawing needs (backbone samples, the reference track ``Gamma_k``), obtained with the library's
own kinematics and metric helpers; nothing here plans or re-measures a run.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from contiplan.errors import ContiplanError, FileFormatError, InvalidInputError
from contiplan.io import read_result, result_stop
from contiplan.kinematics.pcc import backbone_points
from contiplan.kinematics.robot import Robot, Segment
from contiplan.metrics import SAMPLES_PER_SEGMENT, reference_track
from contiplan.paths.path import MAX_COORDINATE_MM
from contiplan.planners.base import RESULT_FORMAT, TrackResult
from contiplan.planners.outcome import Outcome, Stop
from contiplan.viz.shapes import Shape, safe_distance_from_scene, shapes_from_scene

# Slack on the robot's limits when checking a file's configurations (mm or rad), and the
# largest phi accepted (rad; writers wrap phi to (-pi, pi]).
CONFIG_TOLERANCE = 1e-6
MAX_ANGLE_RAD = 1e3
# Keys a result file may use for its obstacles (the scene itself or a list of primitives).
_SCENE_KEYS = ("scene", "obstacles")


def _array(data: Mapping[str, Any], key: str, source: str, ndim: int) -> np.ndarray:
    if key not in data:
        raise FileFormatError(f"result file {source} has no {key!r}")
    try:
        # null entries (non-finite numbers in the writer) come back as NaN.
        values = np.array(data[key], dtype=float)
    except (TypeError, ValueError):
        raise FileFormatError(f"result file {source}: {key!r} is not an array of numbers") from None
    if values.ndim != ndim and not (values.size == 0 and ndim == 2):
        raise FileFormatError(f"result file {source}: {key!r} must be a {ndim}-d array")
    return values


def _check_configs(robot: Robot, configs: np.ndarray, source: str) -> None:
    """Refuse configurations that are not finite or leave the robot's limits (phi: any angle
    of at most :data:`MAX_ANGLE_RAD`): drawing them would overflow or fail deep in numpy."""
    lower, upper = robot.config_bounds
    lower = np.where(np.isfinite(lower), lower - CONFIG_TOLERANCE, -MAX_ANGLE_RAD)
    upper = np.where(np.isfinite(upper), upper + CONFIG_TOLERANCE, MAX_ANGLE_RAD)
    inside = (configs >= lower) & (configs <= upper)  # NaN is outside
    if not np.all(inside):
        step, entry = np.argwhere(~inside)[0]
        raise FileFormatError(
            f"result file {source}: configuration {step} entry {entry} = "
            f"{configs[step, entry]:g} is not finite or outside the robot's limits"
        )


def _optional_float(value: object) -> float | None:
    if isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value):
        return float(value)
    return None


def _summary(values: np.ndarray, reduce: Any) -> float:
    finite = values[np.isfinite(values)]
    return float(reduce(finite)) if finite.size else float("nan")


def describe_planner(name: str, params: Mapping[str, Any]) -> str:
    """A short label: the planner name, with PAHF's IV ``[k_L, theta_rot, theta_y]``."""
    iv = params.get("iv") if isinstance(params, Mapping) else None
    if isinstance(iv, list | tuple) and len(iv) == 3:
        try:
            return f"{name} IV=[{', '.join(f'{float(v):.3g}' for v in iv)}]"
        except (TypeError, ValueError):
            pass
    return name


@dataclass(frozen=True, eq=False)
class RunData:
    """One tracking run, ready to draw.

    Attributes:
        robot: The robot of the run.
        planner: Planner name.
        params: Planner options, as in the file.
        step_mm: Path step, mm.
        path_points: ``Q_1..Q_p``, shape (p, 3), mm.
        configs: Row 0 the initial configuration, row k after ``Q_k``; shape (k+1, 3n).
        deviation_mm: ``d_k`` per step, shape (k,), mm.
        tip_error_mm: ``|P_n - Q_k|`` per step, shape (k,), mm.
        error_mm: ``Error_path`` as the file states it, mm.
        mean_deviation_mm: Mean ``d_k`` as the file states it, mm.
        status: ``"ok"`` or why the run stopped (prose).
        stop: Where and why the run stopped (the file's ``stop`` object); None when it completed
            or when the file predates ``stop`` (then only ``status`` tells).
        clearance_mm: Per-step clearance (k,), mm, when the run had a scene; else None.
        min_clearance_mm: Smallest clearance of the run, mm, when given.
        obstacles: Obstacle primitives to draw (empty without a scene).
        safe_distance_mm: The scene's safe distance, mm, when given.
        label: Name shown in legends and titles.
        source: Where the run came from (a file name), for messages.
    """

    robot: Robot
    planner: str
    params: dict[str, Any]
    step_mm: float
    path_points: np.ndarray
    configs: np.ndarray
    deviation_mm: np.ndarray
    tip_error_mm: np.ndarray
    error_mm: float
    mean_deviation_mm: float
    status: str = "ok"
    stop: Stop | None = None
    clearance_mm: np.ndarray | None = None
    min_clearance_mm: float | None = None
    obstacles: tuple[Shape, ...] = ()
    safe_distance_mm: float | None = None
    label: str = ""
    source: str = "result"
    _track: np.ndarray = field(init=False, repr=False)
    _track_start: int = field(init=False, repr=False)

    def __post_init__(self) -> None:
        k = len(self.configs) - 1
        if k < 0 or self.configs.ndim != 2 or self.configs.shape[1] != 3 * self.robot.n:
            raise FileFormatError(
                f"result file {self.source}: configs must have rows of {3 * self.robot.n} numbers"
                f" for a {self.robot.n}-segment robot"
            )
        if self.path_points.ndim != 2 or self.path_points.shape[1:] != (3,):
            raise FileFormatError(f"result file {self.source}: path_points must be rows of x,y,z")
        if k > len(self.path_points):
            raise FileFormatError(
                f"result file {self.source}: {k} configurations after the start but only "
                f"{len(self.path_points)} path points"
            )
        for name in ("deviation_mm", "tip_error_mm", "clearance_mm"):
            values = getattr(self, name)
            if values is not None and values.shape != (k,):
                raise FileFormatError(
                    f"result file {self.source}: {name} has {values.size} values for {k} steps"
                )
        if not np.all(np.abs(self.path_points) <= MAX_COORDINATE_MM):  # NaN fails too
            raise FileFormatError(
                f"result file {self.source}: path_points must be finite and at most "
                f"{MAX_COORDINATE_MM:g} mm in size"
            )
        _check_configs(self.robot, self.configs, self.source)
        if not self.label:
            object.__setattr__(self, "label", describe_planner(self.planner, self.params))
        track, start = reference_track(self.configs[0], self.path_points, SAMPLES_PER_SEGMENT)
        object.__setattr__(self, "_track", track)
        object.__setattr__(self, "_track_start", start)

    @property
    def steps(self) -> int:
        """Number of steps the run made (k; the configs have k+1 rows)."""
        return len(self.configs) - 1

    @property
    def completed(self) -> bool:
        """Whether the run reached every path point (files without ``stop``: by ``status``)."""
        return self.stop is None and self.status == "ok"

    @property
    def outcome(self) -> Outcome | None:
        """:attr:`Outcome.OK`, the stop's reason, or None for an older file that stopped."""
        if self.stop is not None:
            return self.stop.reason
        return Outcome.OK if self.status == "ok" else None

    def check_step(self, k: int) -> int:
        """``k`` as an int in 0..steps, or InvalidInputError."""
        if isinstance(k, bool) or not isinstance(k, int | np.integer) or not 0 <= k <= self.steps:
            raise InvalidInputError(f"step must be an integer in 0..{self.steps}, got {k!r}")
        return int(k)

    def body(self, k: int, samples_per_segment: int = SAMPLES_PER_SEGMENT) -> np.ndarray:
        """Backbone samples at step ``k``, shape (n, m, 3), mm (m per segment, ends included)."""
        k = self.check_step(k)
        points = backbone_points(self.configs[k], samples_per_segment)
        return points.reshape(self.robot.n, samples_per_segment, 3)

    def track(self, k: int) -> np.ndarray:
        """Vertices of ``Gamma_k`` (initial backbone, then ``Q_1..Q_k``), shape (r0 + k, 3), mm."""
        k = self.check_step(k)
        return self._track[: self._track_start + k]

    def with_label(self, label: str) -> RunData:
        """The same run under another label."""
        return replace(self, label=label)

    def value_at(self, name: str, k: int) -> float | None:
        """Per-step ``deviation_mm``, ``tip_error_mm`` or ``clearance_mm`` at step ``k`` >= 1."""
        values = getattr(self, name)
        k = self.check_step(k)
        if values is None or k == 0:
            return None
        value = float(values[k - 1])
        return value if math.isfinite(value) else None


def run_from_dict(
    data: Mapping[str, Any], source: str = "result", base_dir: str | os.PathLike = "."
) -> RunData:
    """A :class:`RunData` from a ``contiplan.track/1`` object (as :func:`contiplan.io.read_result`).

    A relative mesh ``file`` in its scene is read from ``base_dir`` (the result file's folder
    for :func:`load_run`); the files ``track`` writes name absolute paths.

    Raises:
        FileFormatError: Wrong format, missing fields or inconsistent shapes.
    """
    if not isinstance(data, Mapping) or data.get("format") != RESULT_FORMAT:
        found = data.get("format") if isinstance(data, Mapping) else None
        raise FileFormatError(f"result file {source} is not a {RESULT_FORMAT} file ({found!r})")
    robot_data = data.get("robot")
    if not isinstance(robot_data, Mapping) or not isinstance(robot_data.get("segments"), list):
        raise FileFormatError(f"result file {source} has no robot segments")
    try:
        segments = tuple(Segment(**s) for s in robot_data["segments"])
        robot = Robot(segments, name=str(robot_data.get("name", "robot")))
    except (ContiplanError, TypeError) as exc:
        raise FileFormatError(f"result file {source}: invalid robot ({exc})") from None
    planner = data.get("planner")
    if not isinstance(planner, Mapping) or not isinstance(planner.get("name"), str):
        raise FileFormatError(f"result file {source} has no planner name")
    params = planner.get("params") if isinstance(planner.get("params"), Mapping) else {}
    step_mm = _optional_float(data.get("step_mm"))
    if step_mm is None:
        raise FileFormatError(f"result file {source} has no valid step_mm")
    deviation = _array(data, "deviation_mm", source, 1)
    clearance = _array(data, "clearance_mm", source, 1) if "clearance_mm" in data else None
    scene = next((data[key] for key in _SCENE_KEYS if key in data), None)
    error = _optional_float(data.get("error_mm"))
    mean = _optional_float(data.get("mean_deviation_mm"))
    return RunData(
        robot=robot,
        planner=planner["name"],
        params=dict(params),
        step_mm=step_mm,
        path_points=_array(data, "path_points", source, 2).reshape(-1, 3),
        configs=_array(data, "configs", source, 2),
        deviation_mm=deviation,
        tip_error_mm=_array(data, "tip_error_mm", source, 1),
        error_mm=error if error is not None else _summary(deviation, np.max),
        mean_deviation_mm=mean if mean is not None else _summary(deviation, np.mean),
        status=str(data.get("status", "ok")),
        stop=result_stop(data, source),
        clearance_mm=clearance,
        min_clearance_mm=_optional_float(data.get("min_clearance_mm")),
        obstacles=shapes_from_scene(scene, base_dir),
        safe_distance_mm=safe_distance_from_scene(scene),
        source=source,
    )


def load_run(path: str | os.PathLike) -> RunData:
    """Read a result file into a :class:`RunData` (FileFormatError for anything else)."""
    return run_from_dict(read_result(path), source=str(path), base_dir=Path(path).parent)


def run_from_result(result: TrackResult, label: str = "") -> RunData:
    """A :class:`RunData` from an in-memory :class:`TrackResult` (same route as a file)."""
    run = run_from_dict(result.to_dict(), source=f"{result.planner} run")
    return run.with_label(label) if label else run
