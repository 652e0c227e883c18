"""Streaming PAHF step from Python against FABRIK's, side by side in one run, on sim3 Paths 1-3.

Goals (issue 12): the median of ``planner.step(q)`` (a robot controller's call, validation and
result included) at most 2 us, and no slower than FABRIK's in the same run; before them, the
real-time goal of the paper's PAHF, median <= 10 us. Each planner streams each path
``REPEATS`` times (``reset`` then ``step`` point by point, each call timed with
``perf_counter``), interleaved path by path so that machine load affects both alike; a warm-up
pass keeps compilation out. Run: ``make bench`` or ``.venv/bin/python benchmarks/bench_pahf.py``.
"""

from __future__ import annotations

import os
import time

import numpy as np

from contiplan.experiments.tables import markdown_table
from contiplan.kinematics.robot import BUILTIN_ROBOTS
from contiplan.paths.path import Path
from contiplan.planners.registry import make_planner
from contiplan.scenarios import SIM3_PATHS

REPEATS = 200
PLANNERS = ("pahf", "fabrik")
PATHS = ("Path1", "Path2", "Path3")
GOAL_US = 2.0


def stream(planner, points: np.ndarray) -> list[float]:
    """Wall time of each ``planner.step`` along ``points`` from the initial configuration, s."""
    clock = time.perf_counter
    planner.reset()
    times = []
    for point in points:
        start = clock()
        planner.step(point)
        times.append(clock() - start)
    return times


def main() -> None:
    robot = BUILTIN_ROBOTS["sim3"]
    planners = {name: make_planner(name, robot) for name in PLANNERS}  # PAHF: the default IV
    paths = {name: Path.from_pcc(robot, SIM3_PATHS[name]).points for name in PATHS}
    times: dict[tuple[str, str], list[float]] = {(p, n): [] for p in PLANNERS for n in PATHS}
    for planner in planners.values():
        stream(planner, paths["Path1"])  # warm-up: compile
    for _ in range(REPEATS):
        for path_name, points in paths.items():
            for name, planner in planners.items():
                times[name, path_name] += stream(planner, points)
    for name in PLANNERS:
        for path_name in PATHS:
            times[name, "all"] = times.get((name, "all"), []) + times[name, path_name]
    medians = {key: float(np.median(value)) * 1e6 for key, value in times.items()}
    rows = [
        {
            "path": path_name,
            "planner": name,
            "steps": len(times[name, path_name]),
            "median_us": medians[name, path_name],
            "p99_us": float(np.percentile(times[name, path_name], 99)) * 1e6,
            "median_ratio_to_fabrik": medians[name, path_name] / medians["fabrik", path_name],
        }
        for path_name in (*PATHS, "all")
        for name in PLANNERS
    ]
    pahf, fabrik = medians["pahf", "all"], medians["fabrik", "all"]
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(
        f"Streaming step (planner.step) on sim3, PAHF with the default IV against FABRIK, "
        f"{REPEATS} runs a path, one run (load average {load:.1f})\n"
    )
    print(markdown_table(rows, digits=3))
    verdict = "met" if pahf <= GOAL_US and pahf <= fabrik else "MISSED"
    print(
        f"goal: PAHF median <= {GOAL_US:g} us and <= FABRIK's: {verdict} "
        f"(PAHF {pahf:.2f} us, FABRIK {fabrik:.2f} us, ratio {pahf / fabrik:.2f})"
    )


if __name__ == "__main__":
    main()
