"""The paper's reference scenarios (docs/conventions.md#scenarios): paths and fixed IVs."""

from __future__ import annotations

import math

# PCC path parameters [L_p1, L_p2, phi_p1, phi_p2, theta_p1, theta_p2] (mm, rad) on sim3.
SIM3_PATHS: dict[str, tuple[float, ...]] = {
    "Path1": (60.0, 0.0, 0.0, 0.0, 2 * math.pi / 5, 0.0),
    "Path2": (50.0, 50.0, 0.0, math.pi, math.pi / 4, math.pi / 3),
    "Path3": (50.0, 50.0, 0.0, math.pi / 2, math.pi / 4, math.pi / 3),
    "Path4": (80.0, 80.0, 0.0, math.pi, 2 * math.pi / 5, 2 * math.pi / 5),
}

# PCC paths on proto2 (paper 4.2-4.3); P5P6 is a straight line given by its end points.
PROTO2_PATHS: dict[str, tuple[float, ...]] = {
    "P1P2": (100.0, 0.0, 0.0, 0.0, 5 * math.pi / 9, 0.0),
    "P3P4": (120.0, 0.0, 0.0, 0.0, 7 * math.pi / 18, 0.0),
    "P7P8": (150.0, 0.0, 0.0, 0.0, math.pi / 4, 0.0),
}
PROTO2_P5P6 = ((0.0, 0.0, 265.0), (0.0, 150.0, 265.0))

# Table 2's fixed IV = [k_L, theta_rot, theta_y].
TABLE2_IVS: dict[str, tuple[float, float, float]] = {
    "IV1": (0.0, 0.0, 0.0),
    "IV2": (5.0, math.pi / 3, 0.0),
    "IV3": (7.0, math.pi / 2, math.pi / 4),
}

# The paper's own figures (mm for errors, s for times), for side-by-side tables only.
PAPER_TABLE2 = {
    "Path1": {"IV1": 12.2522, "IV2": 8.7057, "IV3": 13.8371, "IVpre": 3.9552},
    "Path2": {"IV1": 16.7528, "IV2": 12.6707, "IV3": 15.4372, "IVpre": 8.9694},
    "Path3": {"IV1": 16.1166, "IV2": 12.9734, "IV3": 17.3307, "IVpre": 10.7538},
}
PAPER_TABLE3 = {
    "Path1": {"pahf": 3.9552, "pso": 2.9988, "fabrik": 12.2642, "crrik": 23.4048},
    "Path2": {"pahf": 8.9694, "pso": 12.6707, "fabrik": 15.4372, "crrik": 30.9937},
    "Path3": {"pahf": 10.7538, "pso": 12.9734, "fabrik": 17.3307, "crrik": 35.0392},
}
PAPER_TABLE4 = {
    "Path1": {"pahf": 5.61e-5, "pso": 3.1892, "fabrik": 0.94e-5, "crrik": 0.91e-5},
    "Path2": {"pahf": 3.85e-5, "pso": 3.3453, "fabrik": 0.96e-5, "crrik": 0.95e-5},
    "Path3": {"pahf": 3.76e-5, "pso": 3.4223, "fabrik": 0.95e-5, "crrik": 0.94e-5},
}
