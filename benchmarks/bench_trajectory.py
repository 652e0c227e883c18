"""Time-optimal trajectories of pahf-refine plans on sim3 with tendons (examples/robots).

For Paths 1-3: plan with pahf-refine at its defaults, then time the plan with toppra
(velocity and acceleration limits) and with toppra + ruckig (and the example's jerk limit),
sampled at 100 Hz. Prints the median wall time of the parameterisation over ``REPEATS`` runs,
the trajectory's duration and its ratio to the lower bound ``max over actuators of (total
travel / max_velocity)``, and to the tighter ``step_bound_s`` (the sum over the steps of the
largest ``|change| / max_velocity``: no motion through the steps in order is faster).
Run: ``make bench`` or ``.venv/bin/python benchmarks/bench_trajectory.py``.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path as FilePath

import numpy as np

from contiplan.experiments.tables import markdown_table
from contiplan.kinematics.robot import load_robot
from contiplan.paths.path import Path
from contiplan.planners.registry import make_planner
from contiplan.scenarios import SIM3_PATHS
from contiplan.timing import time_optimal_trajectory

REPEATS = 7
RATE_HZ = 100.0
ROBOT_FILE = FilePath(__file__).resolve().parents[1] / "examples" / "robots" / "sim3_tendons.toml"


def without_jerk(robot):
    """The robot with its jerk limits removed (toppra alone times it)."""
    segments = tuple(
        dataclasses.replace(s, limits=dataclasses.replace(s.limits, max_jerk=None))
        for s in robot.segments
    )
    return dataclasses.replace(robot, segments=segments)


def main() -> None:
    robot = load_robot(str(ROBOT_FILE))
    rows = []
    for name in ("Path1", "Path2", "Path3"):
        path = Path.from_pcc(robot, SIM3_PATHS[name])
        plan = make_planner("pahf-refine", robot).track(path)
        for limits, timed_robot in (("v, a", without_jerk(robot)), ("v, a, jerk", robot)):
            time_optimal_trajectory(timed_robot, plan.configs, RATE_HZ)  # warm-up (imports)
            seconds = []
            for _ in range(REPEATS):
                start = time.perf_counter()
                t = time_optimal_trajectory(timed_robot, plan.configs, RATE_HZ)
                seconds.append(time.perf_counter() - start)
            rows.append(
                {
                    "path": name,
                    "limits": limits,
                    "steps": len(plan.configs) - 1,
                    "parameterise_ms": float(np.median(seconds) * 1e3),
                    "duration_s": t.duration_s,
                    "travel_bound_s": t.travel_bound_s,
                    "ratio": t.duration_s / t.travel_bound_s,
                    "step_bound_s": t.step_bound_s,
                    "ratio_step": t.duration_s / t.step_bound_s,
                    "samples": len(t.time_s),
                    "peak_v": float(t.peak_velocity_fraction.max()),
                    "peak_a": float(t.peak_acceleration_fraction.max()),
                }
            )
    print(
        f"Trajectories of pahf-refine plans on sim3_tendons ({RATE_HZ:g} Hz, median of "
        f"{REPEATS} parameterisations; peaks as fractions of the limits)\n"
    )
    print(markdown_table(rows, digits=3))


if __name__ == "__main__":
    main()
