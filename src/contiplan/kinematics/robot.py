"""Robot model: extensible, bendable segments in series (frozen value objects).

Lengths are in mm, angles in rad. A configuration vector follows the paper's order
``C = [L_1..L_n, phi_1..phi_n, theta_1..theta_n]`` (shape ``(3n,)``).

A segment may also describe how it is driven (:class:`Actuation`: tendons or chambers, their
routing, an extension actuator) and the limits of those actuators (:class:`ActuatorLimits`);
:mod:`contiplan.actuators` turns that into the configuration-to-actuator map.
"""

from __future__ import annotations

import math
import os
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from contiplan.errors import ConfigurationError, FileFormatError, RobotError
from contiplan.safe_io import read_input_text

# Largest segment length and radius, mm (1 km: keeps every position far from overflow).
MAX_LENGTH_MM = 1e6
# Most segments a robot may have (sizes of every per-segment array stay small).
MAX_SEGMENTS = 64
_SEGMENT_KEYS = {"length_min", "length_max", "theta_max", "radius", "actuation", "limits"}
ACTUATION_KINDS = ("tendons", "chambers")
ROUTINGS = ("coupled", "independent")
EXTENSIONS = ("motor", "tendons", "none")


def _finite_float(value: object, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise RobotError(f"{what} must be a number, got {value!r}")
    number = float(value)
    if not math.isfinite(number):
        raise RobotError(f"{what} must be finite, got {number}")
    return number


def _choice(value: object, what: str, choices: tuple[str, ...]) -> str:
    if value not in choices:
        raise RobotError(f"{what} must be one of {', '.join(map(repr, choices))}, got {value!r}")
    return str(value)


@dataclass(frozen=True)
class Actuation:
    """How a segment is driven: the ``[segment.actuation]`` table of a robot TOML.

    The actuators of segment i are its tendons (or chambers) ``j = 1..count`` at angles
    ``beta_j`` about the backbone in the segment's local frame, ``distance_mm`` from it, and,
    with ``extension = "motor"``, one extension actuator. See :mod:`contiplan.actuators` for the
    map from configurations to actuator positions.

    Attributes:
        distance_mm: Distance of every tendon (chamber centre) from the backbone, mm (> 0).
        kind: ``"tendons"`` (cables) or ``"chambers"`` (pneumatic or hydraulic, same geometry).
        count: Number of tendons (chambers), at least 3.
        offset_rad: Angle of the first one from the segment's local x axis, rad (evenly spaced
            tendons only).
        angles_rad: Explicit angles ``beta_j``, rad, shape (count,); None for evenly spaced.
        routing: ``"coupled"`` (each tendon runs from the base through every proximal segment)
            or ``"independent"`` (it spans its own segment only).
        extension: ``"motor"`` (one extension actuator sets L), ``"tendons"`` (the mean tendon
            length sets L, no extension actuator) or ``"none"`` (no length actuation: L stays
            at its initial value).
    """

    distance_mm: float
    kind: str = "tendons"
    count: int = 3
    offset_rad: float = 0.0
    angles_rad: tuple[float, ...] | None = None
    routing: str = "coupled"
    extension: str = "motor"

    def __post_init__(self) -> None:
        _choice(self.kind, "actuation kind", ACTUATION_KINDS)
        _choice(self.routing, "actuation routing", ROUTINGS)
        _choice(self.extension, "actuation extension", EXTENSIONS)
        distance = _finite_float(self.distance_mm, "actuation distance_mm")
        if distance <= 0:
            raise RobotError(f"actuation distance_mm must be positive, got {distance} mm")
        object.__setattr__(self, "distance_mm", distance)
        object.__setattr__(self, "offset_rad", _finite_float(self.offset_rad, "offset_rad"))
        if self.angles_rad is not None:
            if isinstance(self.angles_rad, str | bytes) or not hasattr(self.angles_rad, "__len__"):
                raise RobotError(
                    f"actuation angles_rad must be a list of numbers, got {self.angles_rad!r}"
                )
            angles = tuple(_finite_float(a, "actuation angles_rad entry") for a in self.angles_rad)
            object.__setattr__(self, "angles_rad", angles)
            object.__setattr__(self, "count", len(angles))
        if isinstance(self.count, bool) or not isinstance(self.count, int | np.integer):
            raise RobotError(f"actuation count must be an integer, got {self.count!r}")
        object.__setattr__(self, "count", int(self.count))
        if self.count < 3:
            raise RobotError(
                f"actuation needs at least 3 {self.kind} to bend in every direction, "
                f"got {self.count}"
            )
        beta = np.mod(self.angles, 2 * math.pi)
        gaps = np.diff(np.sort(np.append(beta, beta.min() + 2 * math.pi)))
        if gaps.min() < 1e-9:
            raise RobotError("actuation angles_rad must be distinct (modulo 2 pi)")

    @property
    def angles(self) -> np.ndarray:
        """``beta_j`` in rad, shape (count,): ``angles_rad``, or ``offset + 2 pi (j-1) / count``."""
        if self.angles_rad is not None:
            return np.array(self.angles_rad)
        return self.offset_rad + 2 * math.pi * np.arange(self.count) / self.count

    def to_dict(self) -> dict[str, Any]:
        """The TOML/JSON table this actuation was read from (``angles_rad`` or ``offset_rad``)."""
        data: dict[str, Any] = {"kind": self.kind, "count": self.count}
        data["distance_mm"] = self.distance_mm
        if self.angles_rad is None:
            data["offset_rad"] = self.offset_rad
        else:
            data["angles_rad"] = list(self.angles_rad)
        data["routing"] = self.routing
        data["extension"] = self.extension
        return data

    @classmethod
    def from_dict(cls, table: Mapping[str, Any]) -> Actuation:
        """Parse a ``[segment.actuation]`` table; raises RobotError for unknown or bad keys."""
        return cls(**_table(table, "actuation", _ACTUATION_KEYS, required={"distance_mm"}))


@dataclass(frozen=True)
class ActuatorLimits:
    """Limits shared by every actuator of a segment: the ``[segment.limits]`` table.

    The keys are those of MoveIt's ``joint_limits.yaml``; units mm and s. Positions count from
    the initial configuration ``C_init`` (where every actuator is at 0).

    Attributes:
        max_velocity: Largest speed, mm/s (> 0).
        max_acceleration: Largest acceleration, mm/s^2 (> 0).
        max_jerk: Largest jerk, mm/s^3 (> 0), or None for no jerk limit.
        min_position: Lowest position, mm (<= 0), or None for none.
        max_position: Highest position, mm (>= 0), or None for none.
    """

    max_velocity: float
    max_acceleration: float
    max_jerk: float | None = None
    min_position: float | None = None
    max_position: float | None = None

    def __post_init__(self) -> None:
        for name in ("max_velocity", "max_acceleration", "max_jerk"):
            value = getattr(self, name)
            if value is None and name == "max_jerk":
                continue
            number = _finite_float(value, f"limits {name}")
            if number <= 0:
                raise RobotError(f"limits {name} must be positive, got {number}")
            object.__setattr__(self, name, number)
        for name in ("min_position", "max_position"):
            if getattr(self, name) is not None:
                object.__setattr__(self, name, _finite_float(getattr(self, name), f"limits {name}"))
        if self.min_position is not None and self.min_position > 0:
            raise RobotError(
                f"limits min_position must be <= 0 mm (C_init is at 0), got {self.min_position}"
            )
        if self.max_position is not None and self.max_position < 0:
            raise RobotError(
                f"limits max_position must be >= 0 mm (C_init is at 0), got {self.max_position}"
            )

    def to_dict(self) -> dict[str, float]:
        """The TOML/JSON table, without the optional keys that are not set."""
        return {
            name: getattr(self, name) for name in _LIMIT_KEYS if getattr(self, name) is not None
        }

    @classmethod
    def from_dict(cls, table: Mapping[str, Any]) -> ActuatorLimits:
        """Parse a ``[segment.limits]`` table; raises RobotError for unknown or bad keys."""
        return cls(
            **_table(table, "limits", _LIMIT_KEYS, required={"max_velocity", "max_acceleration"})
        )


_ACTUATION_KEYS = tuple(Actuation.__dataclass_fields__)
_LIMIT_KEYS = tuple(ActuatorLimits.__dataclass_fields__)


def _table(
    table: object, what: str, allowed: tuple[str, ...], required: set[str]
) -> dict[str, Any]:
    if not isinstance(table, Mapping):
        raise RobotError(f"[segment.{what}] must be a table, got {table!r}")
    unknown = set(table) - set(allowed)
    if unknown:
        raise RobotError(
            f"[segment.{what}]: unknown key(s) {', '.join(sorted(unknown))} "
            f"(allowed: {', '.join(allowed)})"
        )
    missing = required - set(table)
    if missing:
        raise RobotError(f"[segment.{what}]: missing {', '.join(sorted(missing))}")
    if what == "actuation" and "angles_rad" in table and "offset_rad" in table:
        raise RobotError("[segment.actuation]: give angles_rad or offset_rad, not both")
    if what == "actuation" and "angles_rad" in table and "count" in table:
        angles = table["angles_rad"]
        if not isinstance(angles, list | tuple) or len(angles) != table["count"]:
            raise RobotError("[segment.actuation]: count differs from the number of angles_rad")
    return dict(table)


@dataclass(frozen=True)
class Segment:
    """One constant-curvature segment.

    Attributes:
        length_min: Shortest arc length in mm (> 0).
        length_max: Longest arc length in mm (>= length_min).
        theta_max: Largest bending angle in rad, in (0, 2 pi]; default pi.
        radius: Body radius in mm used for clearance (>= 0); default 5.
        actuation: How the segment is driven, or None (a table is parsed with
            :meth:`Actuation.from_dict`).
        limits: Limits of the segment's actuators, or None; needs an actuation.
    """

    length_min: float
    length_max: float
    theta_max: float = math.pi
    radius: float = 5.0
    actuation: Actuation | None = None
    limits: ActuatorLimits | None = None

    def __post_init__(self) -> None:
        for name in ("length_min", "length_max", "theta_max", "radius"):
            object.__setattr__(self, name, _finite_float(getattr(self, name), name))
        if self.actuation is not None and not isinstance(self.actuation, Actuation):
            object.__setattr__(self, "actuation", Actuation.from_dict(self.actuation))
        if self.limits is not None and not isinstance(self.limits, ActuatorLimits):
            object.__setattr__(self, "limits", ActuatorLimits.from_dict(self.limits))
        if self.limits is not None and self.actuation is None:
            raise RobotError("[segment.limits] needs a [segment.actuation] table: limits of what?")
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

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready limits, with ``actuation`` and ``limits`` tables when the segment has them."""
        data: dict[str, Any] = {
            "length_min": self.length_min,
            "length_max": self.length_max,
            "theta_max": self.theta_max,
            "radius": self.radius,
        }
        if self.actuation is not None:
            data["actuation"] = self.actuation.to_dict()
        if self.limits is not None:
            data["limits"] = self.limits.to_dict()
        return data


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
        """JSON-ready ``{"segments": [{length_min, length_max, theta_max, radius}, ...]}``.

        A segment with an actuation (limits) table also has ``"actuation"`` (``"limits"``).
        """
        return {"segments": [s.to_dict() for s in self.segments]}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], name: str | None = None) -> Robot:
        """The robot of a :meth:`to_dict` object (as result files store it).

        Raises:
            RobotError: Missing or malformed segments, or invalid limits or tables.
        """
        segments = data.get("segments") if isinstance(data, Mapping) else None
        if not isinstance(segments, list) or not all(isinstance(s, Mapping) for s in segments):
            raise RobotError("a robot description needs a list of segment tables")
        try:
            built = tuple(Segment(**segment) for segment in segments)
        except TypeError as exc:
            raise RobotError(f"malformed segment table: {exc}") from None
        return cls(built, name=str(name or data.get("name", "robot")))

    def to_toml(self) -> str:
        """The robot as a TOML file that :func:`robot_from_toml` reads back to an equal robot."""
        lines = [f"# robot {self.name}"]
        for segment in self.segments:
            data = segment.to_dict()
            tables = {key: data.pop(key) for key in ("actuation", "limits") if key in data}
            lines += ["", "[[segment]]", *(f"{k} = {_toml_value(v)}" for k, v in data.items())]
            for key, table in tables.items():
                lines += [f"[segment.{key}]"]
                lines += [f"{k} = {_toml_value(v)}" for k, v in table.items()]
        return "\n".join(lines) + "\n"


def _toml_value(value: object) -> str:
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return repr(value)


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
    # The paper's three-segment robot (Section 3), maxima: docs/conventions.md#reference-robots
    "sim3": Robot((Segment(50.0, 100.0), Segment(60.0, 120.0), Segment(60.0, 120.0)), name="sim3"),
    # The paper's two-segment prototype (Section 4.1).
    "proto2": Robot((Segment(105.0, 170.0), Segment(170.0, 245.0)), name="proto2"),
}


def robot_from_toml(path: str | Path) -> Robot:
    """Read a robot from a TOML file with one ``[[segment]]`` table per segment.

    Each table has ``length_min`` and ``length_max`` (mm) and optional ``theta_max`` (rad),
    ``radius`` (mm) and ``[segment.actuation]`` / ``[segment.limits]`` tables (see
    :class:`Actuation`, :class:`ActuatorLimits`, docs/actuators.md).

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
