"""Robot model: extensible, bendable segments in series (frozen value objects).

Lengths are in mm, angles in rad. A configuration vector follows the paper's order
``C = [L_1..L_n, phi_1..phi_n, theta_1..theta_n]`` (shape ``(3n,)``).
"""

from __future__ import annotations

import math
import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from contiplan.errors import ConfigurationError, FileFormatError, RobotError
from contiplan.safe_io import read_input_text

# Largest segment length and radius, mm (1 km: keeps every position far from overflow).
MAX_LENGTH_MM = 1e6
# Most segments a robot may have (sizes of every per-segment array stay small).
MAX_SEGMENTS = 64
_SEGMENT_KEYS = {"length_min", "length_max", "theta_max", "radius"}


def _finite_float(value: object, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise RobotError(f"{what} must be a number, got {value!r}")
    number = float(value)
    if not math.isfinite(number):
        raise RobotError(f"{what} must be finite, got {number}")
    return number


@dataclass(frozen=True)
class Segment:
    """One constant-curvature segment.

    Attributes:
        length_min: Shortest arc length in mm (> 0).
        length_max: Longest arc length in mm (>= length_min).
        theta_max: Largest bending angle in rad, in (0, 2 pi]; default pi.
        radius: Body radius in mm used for clearance (>= 0); default 5.
    """

    length_min: float
    length_max: float
    theta_max: float = math.pi
    radius: float = 5.0

    def __post_init__(self) -> None:
        for name in ("length_min", "length_max", "theta_max", "radius"):
            object.__setattr__(self, name, _finite_float(getattr(self, name), name))
        if self.length_min <= 0:
            raise RobotError(f"length_min must be positive, got {self.length_min} mm")
        if self.length_min > self.length_max:
            raise RobotError(
                f"length_min ({self.length_min} mm) is greater than "
                f"length_max ({self.length_max} mm)"
            )
        if not 0 < self.theta_max <= 2 * math.pi:
            raise RobotError(f"theta_max must be in (0, 2*pi] rad, got {self.theta_max}")
        if self.radius < 0:
            raise RobotError(f"radius must be non-negative, got {self.radius} mm")
        if max(self.length_max, self.radius) > MAX_LENGTH_MM:
            raise RobotError(f"lengths and radius must be at most {MAX_LENGTH_MM:g} mm")


@dataclass(frozen=True)
class Robot:
    """A multi-segment continuum robot, segments numbered 1..n from the base.

    Attributes:
        segments: The segments from base to tip.
        name: A label for reports and files.
    """

    segments: tuple[Segment, ...]
    name: str = "robot"
    _bounds: tuple[np.ndarray, np.ndarray] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        segments = tuple(self.segments)
        if not segments:
            raise RobotError("a robot needs at least one segment")
        if len(segments) > MAX_SEGMENTS:
            raise RobotError(f"a robot has at most {MAX_SEGMENTS} segments, got {len(segments)}")
        if not all(isinstance(s, Segment) for s in segments):
            raise RobotError("segments must be Segment objects")
        object.__setattr__(self, "segments", segments)
        lower = np.concatenate([self.length_min, np.full(self.n, -np.inf), np.zeros(self.n)])
        upper = np.concatenate([self.length_max, np.full(self.n, np.inf), self.theta_max])
        lower.setflags(write=False)
        upper.setflags(write=False)
        object.__setattr__(self, "_bounds", (lower, upper))

    @property
    def n(self) -> int:
        """Number of segments."""
        return len(self.segments)

    @property
    def length_min(self) -> np.ndarray:
        """Shortest lengths in mm, shape (n,)."""
        return np.array([s.length_min for s in self.segments])

    @property
    def length_max(self) -> np.ndarray:
        """Longest lengths in mm, shape (n,)."""
        return np.array([s.length_max for s in self.segments])

    @property
    def theta_max(self) -> np.ndarray:
        """Largest bending angles in rad, shape (n,)."""
        return np.array([s.theta_max for s in self.segments])

    @property
    def radius(self) -> np.ndarray:
        """Body radii in mm, shape (n,)."""
        return np.array([s.radius for s in self.segments])

    @property
    def config_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper bounds of a configuration, each shape (3n,); phi is unbounded."""
        return self._bounds

    def initial_config(self) -> np.ndarray:
        """The paper's ``C_init``: straight, every segment at ``length_min``; shape (3n,)."""
        return np.concatenate([self.length_min, np.zeros(2 * self.n)])

    def to_dict(self) -> dict:
        """JSON-ready ``{"segments": [{length_min, length_max, theta_max, radius}, ...]}``."""
        return {
            "segments": [
                {
                    "length_min": s.length_min,
                    "length_max": s.length_max,
                    "theta_max": s.theta_max,
                    "radius": s.radius,
                }
                for s in self.segments
            ]
        }


def check_config(robot: Robot, config: object, *, tolerance: float = 1e-9) -> np.ndarray:
    """Validate a configuration against a robot.

    Args:
        robot: The robot.
        config: Configuration ``[L.., phi.., theta..]``, shape (3n,).
        tolerance: Slack on the limits (mm or rad).

    Returns:
        A fresh float array of shape (3n,).

    Raises:
        ConfigurationError: Wrong shape, non-finite entries, or limits violated.
    """
    c = np.array(config, dtype=float).reshape(-1)
    if c.shape != (3 * robot.n,):
        raise ConfigurationError(
            f"a configuration of a {robot.n}-segment robot has {3 * robot.n} entries, got {c.size}"
        )
    if not np.all(np.isfinite(c)):
        raise ConfigurationError("configuration has non-finite entries")
    lower, upper = robot.config_bounds
    bad = np.flatnonzero((c < lower - tolerance) | (c > upper + tolerance))
    if bad.size:
        i = int(bad[0])
        raise ConfigurationError(
            f"configuration entry {i} = {c[i]:g} is outside [{lower[i]:g}, {upper[i]:g}]"
        )
    return c


def split_config(config: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Split ``[L.., phi.., theta..]`` (shape (3n,)) into lengths, phis and thetas (each (n,))."""
    n = config.shape[-1] // 3
    return config[..., :n], config[..., n : 2 * n], config[..., 2 * n :]


def wrap_angle(angle: np.ndarray | float) -> np.ndarray | float:
    """Wrap angles in rad to (-pi, pi]."""
    wrapped = np.pi - np.mod(np.pi - np.asarray(angle, dtype=float), 2 * np.pi)
    return float(wrapped) if np.ndim(wrapped) == 0 else wrapped


BUILTIN_ROBOTS: dict[str, Robot] = {
    # The paper's three-segment simulation robot (Section 3); SPEC 3 fixes the maxima.
    "sim3": Robot((Segment(50.0, 100.0), Segment(60.0, 120.0), Segment(60.0, 120.0)), name="sim3"),
    # The paper's two-segment prototype (Section 4.1).
    "proto2": Robot((Segment(105.0, 170.0), Segment(170.0, 245.0)), name="proto2"),
}


def robot_from_toml(path: str | Path) -> Robot:
    """Read a robot from a TOML file with one ``[[segment]]`` table per segment.

    Each table has ``length_min`` and ``length_max`` (mm) and optional ``theta_max`` (rad) and
    ``radius`` (mm).

    Raises:
        FileFormatError: The file is missing, unreadable or not TOML.
        RobotError: The tables are missing, have unknown keys, or give invalid limits.
    """
    path = Path(path)
    text = read_input_text(path, "robot file")
    try:
        data = tomllib.loads(text)
    except (tomllib.TOMLDecodeError, RecursionError) as exc:
        raise FileFormatError(f"robot file {path} is not valid TOML: {exc}") from None
    tables = data.get("segment")
    if not isinstance(tables, list) or not tables:
        raise RobotError(f"robot file {path} has no [[segment]] tables")
    if len(tables) > MAX_SEGMENTS:
        raise RobotError(f"robot file {path} has {len(tables)} segments, at most {MAX_SEGMENTS}")
    segments = []
    for index, table in enumerate(tables, start=1):
        if not isinstance(table, dict):
            raise RobotError(
                f"robot file {path}, segment {index}: expected a [[segment]] table with "
                f"length_min and length_max, got {table!r}"
            )
        unknown = set(table) - _SEGMENT_KEYS
        if unknown:
            raise RobotError(
                f"robot file {path}, segment {index}: unknown key(s) {', '.join(sorted(unknown))}"
                f" (allowed: {', '.join(sorted(_SEGMENT_KEYS))})"
            )
        missing = {"length_min", "length_max"} - set(table)
        if missing:
            raise RobotError(
                f"robot file {path}, segment {index}: missing {', '.join(sorted(missing))}"
            )
        try:
            segments.append(Segment(**table))
        except RobotError as exc:
            raise RobotError(f"robot file {path}, segment {index}: {exc}") from None
    return Robot(tuple(segments), name=path.stem)


def load_robot(spec: str | Path | Robot) -> Robot:
    """A robot from a built-in name (``sim3``, ``proto2``), a TOML file path, or a Robot."""
    if isinstance(spec, Robot):
        return spec
    text = str(spec)
    if text in BUILTIN_ROBOTS:
        return BUILTIN_ROBOTS[text]
    if text.endswith(".toml") or os.path.exists(text):
        return robot_from_toml(text)
    raise RobotError(
        f"unknown robot {text!r}: use one of {', '.join(BUILTIN_ROBOTS)} or a .toml file"
    )
