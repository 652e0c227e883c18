"""Tip paths: PCC curves and polylines, resampled by arc length (docs/conventions.md#paths).

A path starts at the robot's initial tip. Its points ``Q_1..Q_p`` lie every ``step_mm`` of arc
length from the start, the start itself excluded, and the end point is always the last one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path as FilePath

import numpy as np

from contiplan.errors import FileFormatError, PathError
from contiplan.kinematics.pcc import chain_step_kernel, segment_local_kernel
from contiplan.kinematics.robot import Robot
from contiplan.safe_io import read_input_text

# A polyline's first vertex must be this close to the initial tip (mm).
START_TOLERANCE_MM = 1e-3
DEFAULT_STEP_MM = 2.0
# Most points a resampled path may have (checked before they are allocated; 1e6 points are
# 1 km at 1 mm) and the largest coordinate or PCC length accepted, mm.
MAX_PATH_POINTS = 1_000_000
MAX_COORDINATE_MM = 1e6


def _readonly(array: np.ndarray) -> np.ndarray:
    array = np.array(array, dtype=float)
    array.setflags(write=False)
    return array


def check_step(step_mm: float) -> float:
    """Validate a path step: a finite positive number of mm."""
    try:
        step = float(step_mm)
    except (TypeError, ValueError):
        raise PathError(f"step must be a number of mm, got {step_mm!r}") from None
    if not math.isfinite(step) or step <= 0:
        raise PathError(f"step must be positive and finite, got {step_mm} mm")
    return step


@dataclass(frozen=True)
class Path:
    """A resampled tip path.

    Attributes:
        points: Path points ``Q_1..Q_p``, shape (p, 3), mm, in the base frame.
        start: The start point (the initial tip), shape (3,), mm.
        step_mm: The arc-length step used for resampling, mm.
        description: How the path was given (``pcc:...`` or a file name).
        pcc_params: The PCC parameters (3n,) when the path is a PCC curve, else None.
    """

    points: np.ndarray
    start: np.ndarray
    step_mm: float
    description: str = ""
    pcc_params: np.ndarray | None = field(default=None)

    def __post_init__(self) -> None:
        points = _readonly(self.points)
        if points.ndim != 2 or points.shape[1] != 3 or len(points) == 0:
            raise PathError(f"path points must have shape (p, 3) with p >= 1, got {points.shape}")
        if not np.all(np.isfinite(points)):
            raise PathError("path points must be finite")
        object.__setattr__(self, "points", points)
        object.__setattr__(self, "start", _readonly(self.start).reshape(3))
        object.__setattr__(self, "step_mm", check_step(self.step_mm))
        if self.pcc_params is not None:
            object.__setattr__(self, "pcc_params", _readonly(self.pcc_params))

    def __len__(self) -> int:
        return len(self.points)

    @property
    def length_mm(self) -> float:
        """Arc length of the resampled polyline start -> Q_1 -> ... -> Q_p, mm."""
        vertices = np.vstack([self.start, self.points])
        return float(np.linalg.norm(np.diff(vertices, axis=0), axis=1).sum())

    @classmethod
    def from_pcc(cls, robot: Robot, params: object, step_mm: float = DEFAULT_STEP_MM) -> Path:
        """A PCC path ``[L.., phi.., theta..]`` (3m,) chained from the robot's initial tip frame.

        Segments of zero length are allowed (their rotation still applies).
        """
        params = check_pcc_params(params)
        step = check_step(step_mm)
        start_frame = _initial_tip_frame(robot)
        points = _sample_pcc(params, start_frame, step)
        spec = "pcc:" + ",".join(f"{v:.10g}" for v in params)
        return cls(points, start_frame[:3, 3], step, spec, params)

    @classmethod
    def from_polyline(
        cls,
        robot: Robot,
        vertices: object,
        step_mm: float = DEFAULT_STEP_MM,
        description: str = "polyline",
    ) -> Path:
        """A polyline path through ``vertices`` (v, 3), mm; the first vertex is the initial tip."""
        vertices = np.array(vertices, dtype=float)
        if vertices.ndim != 2 or vertices.shape[1] != 3 or len(vertices) < 2:
            raise PathError("a polyline needs at least two points of three coordinates each")
        if not np.all(np.abs(vertices) <= MAX_COORDINATE_MM):  # NaN fails too
            raise PathError(
                f"polyline points must be finite and at most {MAX_COORDINATE_MM:g} mm in size"
            )
        step = check_step(step_mm)
        start = _initial_tip_frame(robot)[:3, 3]
        offset = float(np.linalg.norm(vertices[0] - start))
        if offset > START_TOLERANCE_MM:
            raise PathError(
                f"the path must start at the initial tip {_fmt_point(start)}, "
                f"its first point {_fmt_point(vertices[0])} is {offset:.3g} mm away"
            )
        vertices[0] = start
        points = resample_polyline(vertices, step)
        if len(points) == 0:
            raise PathError("the polyline has zero length")
        return cls(points, start, step, description)


def _fmt_point(point: np.ndarray) -> str:
    return "(" + ", ".join(f"{v:g}" for v in point) + ")"


def check_pcc_params(params: object) -> np.ndarray:
    """Validate PCC path parameters: 3m finite numbers, lengths >= 0; returns shape (3m,)."""
    try:
        values = np.array(params, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise PathError(f"PCC path parameters must be numbers, got {params!r}") from None
    if values.size == 0 or values.size % 3:
        raise PathError(
            f"a PCC path needs 3m numbers (m lengths, m phis, m thetas), got {values.size}"
        )
    if not np.all(np.isfinite(values)):
        raise PathError("PCC path parameters must be finite (no NaN or inf)")
    if np.any(np.abs(values) > MAX_COORDINATE_MM):
        raise PathError(f"PCC path parameters must be at most {MAX_COORDINATE_MM:g} in size")
    m = values.size // 3
    if np.any(values[:m] < 0):
        raise PathError("PCC path lengths must be non-negative")
    if values[:m].sum() <= 0:
        raise PathError("a PCC path needs a positive total length")
    return values


def _initial_tip_frame(robot: Robot) -> np.ndarray:
    frame = np.eye(4)
    frame[2, 3] = robot.length_min.sum()
    return frame


def _sample_pcc(params: np.ndarray, start_frame: np.ndarray, step: float) -> np.ndarray:
    m = params.size // 3
    lengths, phis, thetas = params[:m], params[m : 2 * m], params[2 * m :]
    cumulative = np.concatenate([[0.0], np.cumsum(lengths)])
    stations = _stations(cumulative[-1], step)
    points = np.empty((len(stations), 3))
    rotation = np.ascontiguousarray(start_frame[:3, :3])
    origin = np.ascontiguousarray(start_frame[:3, 3])
    local_r, local_p = np.empty((3, 3)), np.empty(3)
    next_r, next_p = np.empty((3, 3)), np.empty(3)
    index = 0
    for j in range(m):
        last = j == m - 1
        while index < len(stations) and (stations[index] <= cumulative[j + 1] or last):
            s = min(stations[index] - cumulative[j], lengths[j])
            u = s / lengths[j] if lengths[j] > 0 else 0.0
            segment_local_kernel(s, phis[j], thetas[j] * u, local_r, local_p)
            points[index] = origin + rotation @ local_p
            index += 1
        chain_step_kernel(rotation, origin, lengths[j], phis[j], thetas[j], next_r, next_p)
        rotation, origin = next_r.copy(), next_p.copy()
    return points


def _stations(total: float, step: float) -> np.ndarray:
    """Arc lengths ``step, 2 step, ...`` up to ``total``, ending exactly at ``total``.

    Raises:
        PathError: More than :data:`MAX_PATH_POINTS` points (checked before allocating).
    """
    ratio = float(total) / step  # a Python float: inf, not a numpy overflow warning
    if not ratio < MAX_PATH_POINTS:
        raise PathError(
            f"a {total:.6g} mm path at a {step:g} mm step has more than {MAX_PATH_POINTS} "
            "points; use a larger --step"
        )
    count = math.floor(ratio + 1e-9)
    stations = step * np.arange(1, count + 1)
    if count == 0 or total - stations[-1] > 1e-9 * max(1.0, total):
        stations = np.append(stations, total)
    else:
        stations[-1] = total
    return stations


def resample_polyline(vertices: np.ndarray, step_mm: float) -> np.ndarray:
    """Points every ``step_mm`` of arc length along a polyline (v, 3), start excluded, end kept.

    Returns:
        Points of shape (p, 3); empty when the polyline has zero length.
    """
    vertices = np.asarray(vertices, dtype=float)
    lengths = np.linalg.norm(np.diff(vertices, axis=0), axis=1)
    keep = np.concatenate([[True], lengths > 0])
    vertices, lengths = vertices[keep], lengths[lengths > 0]
    if lengths.size == 0:
        return np.empty((0, 3))
    cumulative = np.concatenate([[0.0], np.cumsum(lengths)])
    stations = _stations(cumulative[-1], step_mm)
    return np.column_stack([np.interp(stations, cumulative, vertices[:, k]) for k in range(3)])


def read_polyline_csv(path: str | FilePath) -> np.ndarray:
    """Read ``x,y,z`` rows (mm) from a CSV file; returns shape (v, 3).

    Blank lines and lines starting with ``#`` are skipped; one header line of names is allowed.
    """
    path = FilePath(path)
    text = read_input_text(path, "path file")
    rows = []
    for number, line in enumerate(text.splitlines(), start=1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        fields = [f.strip() for f in line.split(",")]
        if len(fields) != 3:
            raise FileFormatError(
                f"path file {path}, line {number}: expected x,y,z, got {len(fields)} field(s)"
            )
        try:
            rows.append([float(f) for f in fields])
        except ValueError:
            if not rows and all(f.isidentifier() for f in fields):
                continue  # a header line
            raise FileFormatError(
                f"path file {path}, line {number}: not numbers: {line!r}"
            ) from None
        if not all(abs(v) <= MAX_COORDINATE_MM for v in rows[-1]):  # NaN fails too
            raise FileFormatError(
                f"path file {path}, line {number}: coordinates must be finite and at most "
                f"{MAX_COORDINATE_MM:g} mm in size"
            )
    if len(rows) < 2:
        raise FileFormatError(f"path file {path} needs at least two points")
    return np.array(rows)


def parse_pcc_spec(text: str) -> np.ndarray:
    """Parse ``pcc:L1,..,Lm,phi1,..,phim,theta1,..,thetam`` into parameters (3m,)."""
    body = text[len("pcc:") :] if text.startswith("pcc:") else text
    fields = [f.strip() for f in body.split(",")]
    try:
        values = [float(f) for f in fields]
    except ValueError:
        raise PathError(f"malformed PCC path {text!r}: expected comma-separated numbers") from None
    return check_pcc_params(values)


def load_path(spec: str, robot: Robot, step_mm: float = DEFAULT_STEP_MM) -> Path:
    """A path from ``pcc:...`` parameters or a CSV file of points (docs/conventions.md#paths)."""
    step = check_step(step_mm)
    if spec.startswith("pcc:"):
        return Path.from_pcc(robot, parse_pcc_spec(spec), step)
    return Path.from_polyline(robot, read_polyline_csv(spec), step, description=spec)
