"""Random scenes that plain PAHF runs into while the path itself stays clear (benchmarks).

An experiment, not part of the obstacle layer: it runs PAHF to place the obstacle.

One case: a random two-segment PCC path that plain PAHF follows to the end; at a random later
step, the body sample farthest from the track the head laid (``Gamma_k``) is taken, and one
obstacle (sphere, capsule across the direction, or axis-aligned cube) is put on the far side of
that sample, away from the track, so that the plain body's clearance there is ``gap``, drawn
in ``[-radius / 2, 0.8 safe_distance)``: the plain run comes within ``safe_distance`` (and in
about half the cases into contact). The case is kept only when every path point and the
initial body keep at least ``safe_distance`` from the obstacle, so a head-following motion
that hugs the track can stay clear.

Path ranges (``G = sum(length_max - length_min)``, 170 mm on sim3): ``L_p1`` uniform in
[0.2 G, 0.5 G], ``L_p2`` in [0, 0.5 G], ``theta_p1``, ``theta_p2`` in [0.1 pi, 0.5 pi], ``phi``
in [-pi, pi).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from contiplan.errors import InvalidInputError
from contiplan.kinematics.pcc import backbone_points
from contiplan.kinematics.robot import Robot
from contiplan.metrics import SAMPLES_PER_SEGMENT, reference_track
from contiplan.obstacles.clearance import body_clearance, point_distances
from contiplan.obstacles.scene import Box, Capsule, Obstacle, Scene, Sphere
from contiplan.paths.path import Path
from contiplan.paths.polyline import nearest_points
from contiplan.planners.base import TrackResult
from contiplan.planners.pahf import DEFAULT_IV, PAHF


@dataclass(frozen=True)
class BlockingCase:
    """A random scene and path where plain PAHF's body comes within ``safe_distance``.

    Attributes:
        path: The path.
        scene: The scene (one obstacle).
        plain: Plain PAHF's run along the path, clearance measured against the scene.
        step: The step (1-based) at which the obstacle was placed.
    """

    path: Path
    scene: Scene
    plain: TrackResult
    step: int


def random_path_params(robot: Robot, rng: np.random.Generator) -> np.ndarray:
    """A random two-segment path ``[L1, L2, phi1, phi2, theta1, theta2]`` (module ranges)."""
    growth = float((robot.length_max - robot.length_min).sum())
    lengths = [rng.uniform(0.2, 0.5) * growth, rng.uniform(0.0, 0.5) * growth]
    phis = rng.uniform(-math.pi, math.pi, 2)
    thetas = rng.uniform(0.1 * math.pi, 0.5 * math.pi, 2)
    return np.array([*lengths, *phis, *thetas])


def _obstacle(kind: int, point: np.ndarray, direction: np.ndarray, offset: float,
              size: float, rng: np.random.Generator) -> Obstacle:  # fmt: skip
    """An obstacle whose surface is ``offset`` from ``point`` along ``direction`` (or nearer)."""
    if kind == 0:
        return Sphere(point + direction * (offset + size), size)
    if kind == 1:
        across = np.cross(direction, rng.normal(size=3))
        across /= np.linalg.norm(across)
        center = point + direction * (offset + size)
        half = rng.uniform(5.0, 20.0)
        return Capsule(center - half * across, center + half * across, size)
    # An axis-aligned cube reaching towards the point; its nearest face may be nearer than
    # ``offset`` when the direction is oblique, which the caller measures.
    return Box(point + direction * (offset + size), np.full(3, 2.0 * size))


def random_blocking_case(
    robot: Robot,
    rng: np.random.Generator,
    safe_distance: float = 5.0,
    iv: object = DEFAULT_IV,
    step_mm: float = 2.0,
    max_tries: int = 200,
) -> BlockingCase:
    """Draw one case (see the module docstring).

    Args:
        robot: The robot.
        rng: The random generator (the only source of randomness).
        safe_distance: The scene's safe distance, mm.
        iv: Plain PAHF's IV.
        step_mm: Path step, mm.
        max_tries: Paths and placements tried before giving up.

    Raises:
        InvalidInputError: No case found in ``max_tries`` tries.
    """
    radius = float(robot.radius.max())
    for _ in range(max_tries):
        path = Path.from_pcc(robot, random_path_params(robot, rng), step_mm)
        plain = PAHF(robot, iv=iv).track(path)
        if not plain.completed or len(path) < 10:
            continue
        k = int(rng.integers(len(path) // 3, len(path))) + 1
        samples = backbone_points(plain.configs[k], SAMPLES_PER_SEGMENT)
        track, start = reference_track(plain.configs[0], path.points)
        away = nearest_points(samples, track[: start + k])[1]
        deviation = np.linalg.norm(away, axis=1)
        s = int(np.argmax(deviation))
        if deviation[s] < 1.0:
            continue
        direction = away[s] / deviation[s]
        size = float(rng.uniform(4.0, 12.0))
        gap = float(rng.uniform(-0.5 * radius, 0.8 * safe_distance))
        kind = int(rng.integers(0, 3))
        obstacle = _obstacle(kind, samples[s], direction, radius + gap, size, rng)
        scene = Scene((obstacle,), safe_distance, name=f"random {type(obstacle).__name__}")
        path_clearance = point_distances(scene, path.points)[0] - robot.radius[-1]
        if path_clearance.min() < safe_distance:
            continue
        if body_clearance(robot, plain.configs[0], scene) < safe_distance:
            continue
        measured = PAHF(robot, iv=iv).track(path, scene=scene)
        if measured.extra["min_clearance_mm"] >= safe_distance:
            continue
        return BlockingCase(path, scene, measured, k)
    raise InvalidInputError(f"no blocking case found in {max_tries} tries")
