"""Benchmark: posture adjustment on random scenes that plain PAHF runs into (SPEC 6).

Each scene comes from :func:`contiplan.experiments.random_scenes.random_blocking_case` on sim3:
plain PAHF's body comes within ``safe_distance`` (5 mm) of one obstacle while every path point stays
at least ``safe_distance`` clear. Over the scenes it reports, for plain PAHF, PAHF with the
posture adjustment and ``optimal`` with the clearance constraint (clearance >= 0 at its 20
backbone samples a segment), the share
of runs with no contact (min clearance >= 0) and with min clearance >= safe_distance, the
share that put the tip on every path point, tracking errors, and median step times.

Goal: with adjustment, no contact in at least 95% of the scenes where the constrained optimum
finds a collision-free motion, the tip on every path point, the error next to plain's.

    .venv/bin/python benchmarks/bench_obstacles.py [--scenes 50] [--seed 0] [--starts 2]
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np
from tqdm import tqdm

from contiplan.experiments.random_scenes import random_blocking_case
from contiplan.experiments.tables import markdown_table
from contiplan.kinematics.robot import load_robot
from contiplan.planners.optimal import Optimal
from contiplan.planners.pahf import PAHF

GOAL_SHARE = 0.95
TIP_TOLERANCE_MM = 1e-6


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", type=int, default=50)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--starts", type=int, default=2, help="optimal's starts per step")
    args = parser.parse_args(argv)
    robot = load_robot("sim3")
    rng = np.random.default_rng(args.seed)
    runs: dict[str, list] = {"plain PAHF": [], "PAHF + adjustment": [], "optimal + clearance": []}
    started = time.perf_counter()
    for _ in tqdm(range(args.scenes), desc="scenes", unit="scene", disable=not sys.stderr.isatty()):
        case = random_blocking_case(robot, rng)
        runs["plain PAHF"].append(case.plain)
        runs["PAHF + adjustment"].append(PAHF(robot, scene=case.scene).track(case.path))
        # Constrained at its 20 samples a segment; 50 (where clearance is reported) gave the
        # same shares at 7x the time (docs/obstacles.md).
        optimal = Optimal(robot, starts=args.starts, scene=case.scene)
        runs["optimal + clearance"].append(optimal.track(case.path))
    elapsed = time.perf_counter() - started
    safe = 5.0

    def summary(results: list) -> dict[str, object]:
        clearance = np.array([r.extra["min_clearance_mm"] for r in results])
        tip_ok = np.array(
            [r.completed and r.tip_error_mm.max() <= TIP_TOLERANCE_MM for r in results]
        )
        errors = np.array([r.error_mm for r in results])
        steps = np.concatenate([r.step_time_s for r in results])
        return {
            "no contact": f"{100 * np.mean(clearance >= 0):.0f}%",
            ">= safe_distance": f"{100 * np.mean(clearance >= safe - 1e-3):.0f}%",
            "tip on every point": f"{100 * np.mean(tip_ok):.0f}%",
            "median min clearance mm": float(np.median(clearance)),
            "median error mm": float(np.median(errors)),
            "mean error mm": float(np.mean(errors)),
            "median step us": float(np.median(steps) * 1e6),
        }

    rows = [{"planner": name, **summary(results)} for name, results in runs.items()]
    print(
        f"Posture adjustment on {args.scenes} random blocking scenes (sim3, seed {args.seed}, "
        f"safe distance {safe:g} mm, optimal with {args.starts} starts), {elapsed:.0f} s:\n"
    )
    print(markdown_table(rows))

    optimum_clear = np.array(
        [r.extra["min_clearance_mm"] >= 0 for r in runs["optimal + clearance"]]
    )
    adjusted = runs["PAHF + adjustment"]
    adjusted_clear = np.array([r.extra["min_clearance_mm"] >= 0 for r in adjusted])
    tip_ok = np.array([r.completed and r.tip_error_mm.max() <= TIP_TOLERANCE_MM for r in adjusted])
    share = adjusted_clear[optimum_clear].mean() if optimum_clear.any() else float("nan")
    plain_errors = np.array([r.error_mm for r in runs["plain PAHF"]])
    adjusted_errors = np.array([r.error_mm for r in adjusted])
    print(
        f"constrained optimum collision-free in {optimum_clear.sum()}/{args.scenes} scenes; "
        f"PAHF + adjustment without contact in {100 * share:.1f}% of those "
        f"(goal >= {100 * GOAL_SHARE:.0f}%), tip on every point in {tip_ok.sum()}/{args.scenes}; "
        f"error adjusted/plain: median ratio {np.median(adjusted_errors / plain_errors):.2f}"
    )
    met = share >= GOAL_SHARE and bool(tip_ok.all())
    print("goal met" if met else "goal NOT met")
    return 0


if __name__ == "__main__":
    sys.exit(main())
