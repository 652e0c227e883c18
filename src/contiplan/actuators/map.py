"""The map between configurations and actuator positions (Webster and Jones 2010, PCC).

Tendon (or chamber) ``j`` of segment ``i`` sits at angle ``beta_j`` about the backbone, in the
segment's local frame, at distance ``d_i``. PCC's ``Rz(phi) Ry(theta) Rz(-phi)`` carries a
segment's base frame to its end without twist, so that angle is the same in every segment the
tendon runs through. Over a segment ``h`` of length ``L_h`` bent by ``theta_h`` towards
``phi_h`` its line is ``L_h - d_i theta_h cos(phi_h - beta_j)`` long, and its length is the sum
over the segments it runs through: ``h = 1..i`` for coupled routing, ``h = i`` for independent.
An extension actuator measures ``L_i`` itself. A position is the change of that length from the
initial configuration ``C_init``, in mm.

In the coordinates ``w = [L - L(C_init), theta cos(phi), theta sin(phi)]`` (shape (3n,)) the map
is affine, ``positions = M w + offset``, which gives the inverse: exact when ``M`` is square
(three tendons a segment, no extension motor), least squares when there are more actuators.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from contiplan.errors import ConfigurationError, RobotError
from contiplan.kinematics.robot import Robot, split_config, wrap_angle


class LimitArrays(NamedTuple):
    """Per-actuator limits, each shape (a,); ``inf`` (``-inf``) where a limit is not given.

    Attributes:
        max_velocity: mm/s.
        max_acceleration: mm/s^2.
        max_jerk: mm/s^3.
        min_position: mm from ``C_init``.
        max_position: mm from ``C_init``.
    """

    max_velocity: np.ndarray
    max_acceleration: np.ndarray
    max_jerk: np.ndarray
    min_position: np.ndarray
    max_position: np.ndarray


def _frozen(values: object, dtype: type = float) -> np.ndarray:
    array = np.array(values, dtype=dtype)
    array.setflags(write=False)
    return array


@dataclass(frozen=True, eq=False)
class ActuatorMap:
    """Configuration <-> actuator positions of one robot, from documented parameters.

    Build it with :meth:`from_robot`. Every parameter is a plain array, so a calibration can
    replace some (``dataclasses.replace(amap, angle_rad=..., gain=...)``) and get a map whose
    forward map and inverse follow: position ``a`` is

    ``gain_a * sum_h routing[a, h] * ((L_h - L0_h) - distance_a theta_h cos(phi_h - angle_a))
    + offset_a``.

    Attributes:
        names: Actuator names ``seg{i}_tendon{j}`` / ``seg{i}_chamber{j}`` / ``seg{i}_extension``
            in the order of the position vectors, shape (a,).
        segment: The (1-based) segment each actuator belongs to, shape (a,).
        angle_rad: ``beta`` of each tendon in its segments' local frames, rad, shape (a,);
            0 for extension actuators.
        distance_mm: Distance of each tendon from the backbone, mm, shape (a,); 0 for extension
            actuators (which measure the backbone itself).
        routing: Weight of segment h in actuator a's line, shape (a, n): 1 where the line runs
            through the segment, 0 where not (a coupling model may use fractions).
        gain: Actuator mm per mm of line length, shape (a,) (e.g. a spool's transmission);
            default 1.
        offset_mm: Position at ``C_init``, mm, shape (a,) (e.g. a slack or zero offset);
            default 0.
        initial_lengths: ``L(C_init)`` of each segment, mm, shape (n,).
        fixed_length: Segments whose length no actuator sets (``extension = "none"``), (n,).
        limits: Per-actuator limits from the segments' ``[segment.limits]`` tables.
        matrix: ``M`` of the affine form ``positions = M w + offset``, shape (a, 3n) (derived).
    """

    names: tuple[str, ...]
    segment: np.ndarray
    angle_rad: np.ndarray
    distance_mm: np.ndarray
    routing: np.ndarray
    gain: np.ndarray
    offset_mm: np.ndarray
    initial_lengths: np.ndarray
    fixed_length: np.ndarray
    limits: LimitArrays
    matrix: np.ndarray = field(init=False, repr=False)
    _inverse: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        a, n = len(self.names), len(self.initial_lengths)
        for name, shape in (
            ("segment", (a,)),
            ("angle_rad", (a,)),
            ("distance_mm", (a,)),
            ("routing", (a, n)),
            ("gain", (a,)),
            ("offset_mm", (a,)),
            ("fixed_length", (n,)),
        ):
            value = _frozen(getattr(self, name), bool if name == "fixed_length" else float)
            if value.shape != shape or not np.all(np.isfinite(value)):
                raise RobotError(f"actuator map {name} must be finite of shape {shape}")
            object.__setattr__(self, name, value)
        object.__setattr__(self, "segment", _frozen(self.segment, np.int64))
        object.__setattr__(self, "initial_lengths", _frozen(self.initial_lengths))
        weights = self.gain[:, None] * self.routing
        bend = -(weights * self.distance_mm[:, None])
        cos_beta, sin_beta = np.cos(self.angle_rad)[:, None], np.sin(self.angle_rad)[:, None]
        matrix = np.hstack([weights, bend * cos_beta, bend * sin_beta])
        if np.linalg.matrix_rank(matrix) < 3 * n:
            raise RobotError(
                "the actuators do not determine the configuration (each segment needs at least "
                "3 tendons or chambers at distinct angles)"
            )
        object.__setattr__(self, "matrix", _frozen(matrix))
        object.__setattr__(self, "_inverse", _frozen(np.linalg.pinv(matrix)))

    @classmethod
    def from_robot(cls, robot: Robot) -> ActuatorMap:
        """The map of ``robot``'s ``[segment.actuation]`` and ``[segment.limits]`` tables.

        Raises:
            RobotError: A segment has no actuation table.
        """
        n = robot.n
        names: list[str] = []
        segment, angle, distance, routing, limit_rows = [], [], [], [], []
        for i, seg in enumerate(robot.segments, start=1):
            act = seg.actuation
            if act is None:
                raise RobotError(
                    f"segment {i} of robot {robot.name!r} has no [segment.actuation] table: "
                    f"actuator positions need one for every segment"
                )
            route = np.zeros(n)
            route[: i if act.routing == "coupled" else 0] = 1.0
            route[i - 1] = 1.0
            unit = "tendon" if act.kind == "tendons" else "chamber"
            for j, beta in enumerate(act.angles, start=1):
                names.append(f"seg{i}_{unit}{j}")
                segment.append(i)
                angle.append(beta)
                distance.append(act.distance_mm)
                routing.append(route)
            if act.extension == "motor":
                own = np.zeros(n)
                own[i - 1] = 1.0
                names.append(f"seg{i}_extension")
                segment.append(i)
                angle.append(0.0)
                distance.append(0.0)
                routing.append(own)
            lim = seg.limits
            row = (
                (np.inf, np.inf, np.inf, -np.inf, np.inf)
                if lim is None
                else (
                    lim.max_velocity,
                    lim.max_acceleration,
                    np.inf if lim.max_jerk is None else lim.max_jerk,
                    -np.inf if lim.min_position is None else lim.min_position,
                    np.inf if lim.max_position is None else lim.max_position,
                )
            )
            limit_rows += [row] * (len(names) - len(limit_rows))
        a = len(names)
        limits = LimitArrays(*(_frozen(column) for column in np.array(limit_rows).T))
        return cls(
            names=tuple(names),
            segment=np.array(segment),
            angle_rad=np.array(angle),
            distance_mm=np.array(distance),
            routing=np.array(routing),
            gain=np.ones(a),
            offset_mm=np.zeros(a),
            initial_lengths=robot.length_min,
            fixed_length=np.array([s.actuation.extension == "none" for s in robot.segments]),
            limits=limits,
        )

    @property
    def n(self) -> int:
        """Number of segments."""
        return len(self.initial_lengths)

    @property
    def count(self) -> int:
        """Number of actuators ``a``."""
        return len(self.names)

    def _coordinates(self, configs: np.ndarray) -> np.ndarray:
        lengths, phi, theta = split_config(configs)
        return np.concatenate(
            [lengths - self.initial_lengths, theta * np.cos(phi), theta * np.sin(phi)], axis=-1
        )

    def positions(self, configs: np.ndarray) -> np.ndarray:
        """Actuator positions of configurations.

        Args:
            configs: ``[L.., phi.., theta..]`` (mm, rad), shape (3n,) or (m, 3n).

        Returns:
            Positions in mm from ``C_init``, shape (a,) or (m, a), in the order of ``names``.
        """
        c = np.asarray(configs, dtype=float)
        if c.shape[-1:] != (3 * self.n,) or c.ndim > 2:
            raise ConfigurationError(
                f"configurations of a {self.n}-segment robot have shape (3n,) = ({3 * self.n},) "
                f"or (m, {3 * self.n}), got {c.shape}"
            )
        return self._coordinates(c) @ self.matrix.T + self.offset_mm

    def configs(self, positions: np.ndarray) -> np.ndarray:
        """Configurations of actuator positions (the inverse of :meth:`positions`).

        Exact when there are as many actuators as configuration entries, least squares over the
        actuators when there are more. ``phi`` is in (-pi, pi], 0 where ``theta`` is 0; nothing
        is clamped to the robot's limits.

        Args:
            positions: mm from ``C_init``, shape (a,) or (m, a).

        Returns:
            ``[L.., phi.., theta..]``, shape (3n,) or (m, 3n).
        """
        p = np.asarray(positions, dtype=float)
        if p.shape[-1:] != (self.count,) or p.ndim > 2:
            raise ConfigurationError(
                f"actuator positions have shape ({self.count},) or (m, {self.count}), got {p.shape}"
            )
        w = (p - self.offset_mm) @ self._inverse.T
        n = self.n
        u, v = w[..., n : 2 * n], w[..., 2 * n :]
        theta = np.hypot(u, v)
        phi = np.where(theta > 0, wrap_angle(np.arctan2(v, u)), 0.0)
        return np.concatenate([w[..., :n] + self.initial_lengths, phi, theta], axis=-1)
