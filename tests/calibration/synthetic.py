"""A known tendon robot and synthetic recordings of it, for the calibration tests."""

from __future__ import annotations

import math

import numpy as np

from contiplan.calibration import Recording, TendonModel
from contiplan.kinematics.robot import Calibration, Robot, Segment

NAMES = tuple(f"seg{i}_tendon{j}" for i in (1, 2, 3) for j in (1, 2, 3))


def nominal_robot(extension: str = "none") -> Robot:
    """Three fixed-length segments (100, 100, 22 mm), three coupled tendons each at 4.5 mm."""
    table = {"distance_mm": 4.5, "routing": "coupled", "extension": extension}
    lengths = (100.0, 100.0, 22.0)
    return Robot(tuple(Segment(L, L, radius=5.5, actuation=table) for L in lengths), name="nominal")


def true_model(rng: np.random.Generator) -> TendonModel:
    """A random 'real' robot: frame pose, marker, tendon angles, distances, slack, stiffness.

    The first tendon of segment 1 stays at angle 0: it fixes the base frame's x axis (a turn of
    every tendon is a turn of the measurement frame, see the fit's ``offset`` group).
    """
    start = TendonModel.from_robot(nominal_robot())
    offsets = np.concatenate([[0.0], rng.uniform(0, 2 * math.pi, 2)])
    deviation = rng.uniform(-0.1, 0.1, 9)
    deviation[::3] = 0.0
    tilt = rng.normal(0, 0.04, 2)
    return start.replace(
        angles=start.angles + np.repeat(offsets, 3) + deviation,
        distance=rng.uniform(3.8, 4.6, 3),
        stiffness=rng.uniform(7.0, 12.0, 3),
        slack=rng.uniform(-1.0, 1.0, 9),
        calibration=Calibration(
            frame_rotation_rad=(*tilt, rng.uniform(-math.pi, math.pi)),
            frame_translation_mm=tuple(rng.uniform(-10, 10, 3)),
            marker_mm=tuple(rng.uniform(-4, 4, 3)),
        ),
    )


def pulls(rng: np.random.Generator, rows: int) -> np.ndarray:
    """(rows, 9) tendon positions: 1-3 segments pulled towards random directions, mm."""
    nominal = 2 * math.pi * np.arange(3) / 3
    positions = np.full((rows, 9), 4.0)
    for row in range(rows):
        for segment in rng.choice(3, size=rng.integers(1, 4), replace=False):
            direction, depth = rng.uniform(0, 2 * math.pi), rng.uniform(0.5, 5.0)
            share = np.cos(direction - nominal)
            positions[row, 3 * segment : 3 * segment + 3] = np.where(
                share > 0, -depth * share + 0.5, 4.0
            )
    return positions


def recording(model: TendonModel, positions: np.ndarray, noise_mm: float, rng) -> Recording:
    """The model's tips of ``positions`` plus Gaussian noise of ``noise_mm`` per coordinate."""
    tips = model.predict(positions).tips + rng.normal(0, noise_mm, (len(positions), 3))
    labels = tuple(f"pattern{k // 50}" for k in range(len(positions)))
    return Recording(np.arange(len(positions)) * 0.5, labels, positions, tips, NAMES)
