"""The quasi-static tendon model: actuator positions -> bending -> tip in the measurement frame.

Tendon ``j`` of segment ``i`` runs at the angle ``beta_j`` about the backbone (in each segment's
local frame, which PCC carries along without twist) through every segment ``h`` of its routing
(``h <= i`` coupled, ``h = i`` independent), at that segment's distance ``d_h``. With the bending
vectors ``u_h = theta_h (cos phi_h, sin phi_h)`` its path length changes by
``G_j . u = -sum_h d_h (cos beta_j, sin beta_j) . u_h`` (the map of issue 13). A tendon is an
elastic cable that only pulls: with actuator position ``q_j`` (mm) and slack ``s_j`` its free
length changes by ``b_j = q_j + s_j`` and it stretches by ``max(0, G_j u - b_j)``. The robot
settles where backbone and tendons balance (tendon stiffness 1, bending stiffness ``K_h``):

    u = argmin 1/2 sum_h K_h |u_h|^2 + 1/2 sum_j max(0, G_j u - b_j)^2,

so pulling a distal tendon bends every segment it passes, each in proportion to ``1 / K_h``.
Optional hysteresis: a friction element beside each segment's spring (see
:func:`~contiplan.calibration._kernels.equilibrium_kernel`), so rows are solved in order.

The measured point is the marker ``m`` of the tip frame, in the measurement frame:
``p = R_c (P_n + R_n m) + t_c``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from scipy.spatial.transform import Rotation

from contiplan.calibration._kernels import chain_tips_kernel, equilibrium_kernel
from contiplan.errors import RobotError
from contiplan.kinematics.robot import Calibration, Robot, SegmentCalibration, wrap_angle

if TYPE_CHECKING:
    from contiplan.actuators import ActuatorMap


class Prediction(NamedTuple):
    """Model output for m recording rows of an n-segment robot.

    Attributes:
        configs: (m, 3n) configurations ``[L.., phi.., theta..]`` (mm, rad), base frame.
        joints: (m, n+1, 3) joint points ``P_0..P_n`` in the measurement frame, mm.
        tips: (m, 3) the marker (measured tip point) in the measurement frame, mm.
    """

    configs: np.ndarray
    joints: np.ndarray
    tips: np.ndarray


def observe(configs: np.ndarray, calibration: Calibration | None) -> Prediction:
    """Joint points and marker of configurations (m, 3n), seen in the measurement frame.

    Without a calibration the measurement frame is the base frame and the marker is the tip.
    """
    configs = np.atleast_2d(np.asarray(configs, dtype=float))
    m, n = configs.shape[0], configs.shape[1] // 3
    calibration = calibration or Calibration()
    joints = np.empty((m, n + 1, 3))
    tips = np.empty((m, 3))
    chain_tips_kernel(
        np.ascontiguousarray(configs[:, :n]),
        np.ascontiguousarray(configs[:, n : 2 * n]),
        np.ascontiguousarray(configs[:, 2 * n :]),
        np.array(calibration.marker_mm),
        joints,
        tips,
    )
    rotation = Rotation.from_rotvec(calibration.frame_rotation_rad).as_matrix()
    shift = np.array(calibration.frame_translation_mm)
    return Prediction(configs, joints @ rotation.T + shift, tips @ rotation.T + shift)


def predict(robot: Robot, positions: np.ndarray) -> Prediction:
    """What a robot description predicts for actuator positions (m, a), row by row in order.

    The configurations are its actuator map's (``ActuatorMap.from_robot(robot).configs``: the
    calibrated quasi-static model, or the rigid map of an uncalibrated robot), the points those
    of forward kinematics, in the robot's measurement frame.
    """
    from contiplan.actuators import ActuatorMap

    configs = ActuatorMap.from_robot(robot).configs(np.atleast_2d(positions))
    return observe(configs, robot.calibration)


@dataclass(frozen=True, eq=False)
class TendonModel:
    """Parameters of the quasi-static model of a tendon-driven robot (see the module docstring).

    Attributes:
        lengths: (n,) segment lengths in mm (fixed-length segments).
        tendon_segment: (a,) 0-based segment whose end each tendon is fixed to.
        routing: (a, n) 1 where tendon j runs through segment h, else 0.
        angles: (a,) tendon angles ``beta_j`` in rad, local frame.
        distance: (n,) distance of the tendons from the backbone inside each segment, mm.
        stiffness: (n,) bending stiffness of each segment over the tendon stiffness, mm^2.
        slack: (a,) free length of each tendon at actuator position 0, mm (> 0: slack).
        hysteresis: (n,) bending gap of each segment's friction element, rad (0: none).
        calibration: Measurement frame and marker.
    """

    lengths: np.ndarray
    tendon_segment: np.ndarray
    routing: np.ndarray
    angles: np.ndarray
    distance: np.ndarray
    stiffness: np.ndarray
    slack: np.ndarray
    hysteresis: np.ndarray
    calibration: Calibration

    @classmethod
    def from_robot(cls, robot: Robot, amap: ActuatorMap | None = None) -> TendonModel:
        """The model of a robot: its calibrated values, or the fit's start values if it has none.

        Start values: tendon distances of the actuation tables, ``K_h = d_h^2`` (tendon and
        backbone equally stiff), no slack, no hysteresis, measurement frame = base frame.

        Raises:
            RobotError: A segment has no actuation table, or is not a fixed-length tendon
                segment (``kind = "tendons"``, ``extension = "none"``).
        """
        from contiplan.actuators import ActuatorMap

        amap = amap or ActuatorMap.from_robot(robot)
        for i, segment in enumerate(robot.segments, start=1):
            act = segment.actuation
            if act is None or act.kind != "tendons" or act.extension != "none":
                raise RobotError(
                    f"segment {i}: the quasi-static model needs tendons on fixed-length segments "
                    '(kind = "tendons", extension = "none")'
                )
        tables = [s.calibration for s in robot.segments]
        distance = np.array([s.actuation.distance_mm for s in robot.segments])  # type: ignore[union-attr]
        stiffness, slack, hysteresis = distance**2, np.zeros(amap.count), np.zeros(robot.n)
        if tables[0] is not None:
            distance = np.array([t.distance_mm for t in tables])  # type: ignore[union-attr]
            stiffness = np.array([t.stiffness_mm2 for t in tables])  # type: ignore[union-attr]
            slack = np.concatenate([t.slack_mm for t in tables])  # type: ignore[union-attr]
            hysteresis = np.array([t.hysteresis_rad for t in tables])  # type: ignore[union-attr]
        return cls(
            lengths=robot.length_min,
            tendon_segment=amap.segment - 1,
            routing=(amap.routing > 0).astype(float),
            angles=np.array(amap.angle_rad),
            distance=distance,
            stiffness=stiffness,
            slack=slack,
            hysteresis=hysteresis,
            calibration=robot.calibration or Calibration(),
        )

    def to_robot(self, robot: Robot) -> Robot:
        """``robot`` with this model's values in its actuation and calibration tables."""
        segments = []
        for i, segment in enumerate(robot.segments):
            own = self.tendon_segment == i
            actuation = dataclasses.replace(
                segment.actuation,  # type: ignore[arg-type]
                angles_rad=tuple(float(a) for a in wrap_angle(self.angles[own])),
                offset_rad=0.0,
            )
            table = SegmentCalibration(
                distance_mm=float(self.distance[i]),
                stiffness_mm2=float(self.stiffness[i]),
                slack_mm=tuple(float(s) for s in self.slack[own]),
                hysteresis_rad=float(self.hysteresis[i]),
            )
            segments.append(dataclasses.replace(segment, actuation=actuation, calibration=table))
        return Robot(tuple(segments), name=robot.name, calibration=self.calibration)

    @property
    def n(self) -> int:
        """Number of segments."""
        return int(self.lengths.shape[0])

    @property
    def count(self) -> int:
        """Number of tendons (actuators) ``a``."""
        return int(self.angles.shape[0])

    def replace(self, **changes: object) -> TendonModel:
        """A copy with some fields replaced."""
        return dataclasses.replace(self, **changes)  # type: ignore[arg-type]

    def coupling(self) -> np.ndarray:
        """(a, 2n) path-length change of each tendon per unit bending vector, mm/rad.

        Columns ``2h, 2h+1`` hold the x and y components of segment h's bending vector.
        """
        direction = np.stack([np.cos(self.angles), np.sin(self.angles)], axis=1)  # (a, 2)
        weights = -self.routing * self.distance  # (a, n)
        return (weights[:, :, None] * direction[:, None, :]).reshape(self.count, 2 * self.n)

    def bending(self, positions: np.ndarray) -> np.ndarray:
        """Equilibrium bending vectors (m, 2n) of actuator positions (m, a), rows in order."""
        free = np.ascontiguousarray(np.asarray(positions, dtype=float) + self.slack)
        u = np.zeros((free.shape[0], 2 * self.n))
        if free.shape[0]:
            equilibrium_kernel(
                np.ascontiguousarray(self.coupling()),
                np.repeat(self.stiffness, 2).astype(float),
                free,
                np.ascontiguousarray(self.hysteresis, dtype=float),
                u,
            )
        return u

    def configs(self, positions: np.ndarray) -> np.ndarray:
        """Equilibrium configurations (m, 3n) of actuator positions (m, a), rows in order."""
        u = self.bending(np.atleast_2d(positions)).reshape(-1, self.n, 2)
        thetas = np.hypot(u[..., 0], u[..., 1])
        phis = np.where(thetas > 0, np.arctan2(u[..., 1], u[..., 0]), 0.0)
        lengths = np.broadcast_to(self.lengths, thetas.shape)
        return np.concatenate([lengths, phis, thetas], axis=1)

    def predict(self, positions: np.ndarray) -> Prediction:
        """Configurations, joint points and marker of actuator positions (m, a), rows in order."""
        return observe(self.configs(positions), self.calibration)

    def positions(self, configs: np.ndarray) -> np.ndarray:
        """Actuator positions (m, a) whose equilibrium is each configuration (m, 3n).

        Of the positions that hold a configuration this is the one with the least tension:
        segment by segment from the tip, the bending moment still missing is made by the two
        tendons of that segment whose directions enclose it, and the others are just taut.
        Hysteresis is left out (it depends on the history). Lengths are taken as given.
        """
        configs = np.atleast_2d(np.asarray(configs, dtype=float))
        n = self.n
        phis, thetas = configs[:, n : 2 * n], configs[:, 2 * n :]
        u = np.stack([thetas * np.cos(phis), thetas * np.sin(phis)], axis=-1)  # (m, n, 2)
        G = self.coupling()
        tension = np.zeros((configs.shape[0], self.count))
        for h in reversed(range(n)):
            # moment balance of segment h: K_h u_h = sum over tendons through h of -T_j G_j[h]
            arms = -G[:, 2 * h : 2 * h + 2]  # (a, 2)
            own = np.flatnonzero(self.tendon_segment == h)
            distal = np.flatnonzero((self.routing[:, h] > 0) & (self.tendon_segment != h))
            missing = self.stiffness[h] * u[:, h] - tension[:, distal] @ arms[distal]
            tension[:, own] = _nonnegative_decomposition(missing, arms[own])
        return u.reshape(-1, 2 * n) @ G.T - tension - self.slack


def _nonnegative_decomposition(vectors: np.ndarray, arms: np.ndarray) -> np.ndarray:
    """Weights (m, k) >= 0 with ``weights @ arms = vectors`` (m, 2), at most two nonzero.

    ``arms`` (k, 2), k >= 3, must span the plane positively (tendons all around the backbone);
    a vector outside every cone of two neighbouring arms (none, if they do) gets zeros.
    """
    m, k = vectors.shape[0], arms.shape[0]
    order = np.argsort(np.arctan2(arms[:, 1], arms[:, 0]))
    weights = np.zeros((m, k))
    solved = np.zeros(m, dtype=bool)
    for index in range(k):
        first, second = order[index], order[(index + 1) % k]
        pair = np.stack([arms[first], arms[second]], axis=1)  # columns are the two arms
        if abs(np.linalg.det(pair)) < 1e-12:
            continue
        w = np.linalg.solve(pair, vectors.T).T  # (m, 2)
        fits = ~solved & np.all(w >= -1e-12, axis=1)
        weights[fits, first] = np.maximum(w[fits, 0], 0.0)
        weights[fits, second] = np.maximum(w[fits, 1], 0.0)
        solved |= fits
    return weights
