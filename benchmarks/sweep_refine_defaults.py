"""Sweep of ``pahf-refine``'s iteration counts: error ratios to ``optimal`` and step times.

Whether cheaper defaults keep the accuracy goals (docs/pahf_refine.md): every setting of a grid
of main, explore and fine iterations and inner samples runs on sim3's Paths 1-3 and on the
random set of ``benchmarks/bench_refine.py`` (the same paths, ``optimal`` run once per path as
the yardstick), with its mean and worst ``Error_path`` ratio and its step times, in this one
run. A setting is a candidate if it meets the goals (mean / worst ratio at most
``GOAL_MEAN`` / ``GOAL_RATIO``) on both; each candidate is then run on the held-out set (paths
50..99), which took no part in the choice, to confirm.

Step times are thread CPU time (``time.thread_time``), each step the least of ``REPEATS`` runs
(the settings alternate path by path, so a busy moment of a shared machine hits them alike);
pooled median and p99 over a set's steps. That is lower than one run's wall time (bench_refine
prints that), so compare settings with each other, not with the goal.

    .venv/bin/python benchmarks/sweep_refine_defaults.py  # about 9 min (800 s loaded)
"""

from __future__ import annotations

import itertools
import sys
import time

import numpy as np
from bench_refine import GOAL_RATIO, HELD_OUT, STEP_MM, path_sets, run

from contiplan.experiments.tables import markdown_table
from contiplan.kinematics.robot import BUILTIN_ROBOTS
from contiplan.paths.path import Path
from contiplan.planners.outcome import Outcome
from contiplan.planners.registry import make_planner

REPEATS = 3
GRID = {
    "iterations": (1, 2),
    "inner_samples": (8, 10),
    "explore_iterations": (2, 4, 5, 6),
    "fine_iterations": (0, 1),
}
GOAL_MEAN = 1.10


def step_times(robot, path: Path, options: dict) -> np.ndarray:
    """Thread CPU time of each step (k,) s of one ``pahf-refine`` run along ``path``."""
    planner = make_planner("pahf-refine", robot, **options)
    # As contiplan.planners.base.track: one warm-up step, then the run from the start.
    planner.reset()
    planner.step(path.points[0])
    planner.reset()
    times = []
    clock = time.thread_time
    for point in path.points:
        start = clock()
        result = planner.step(point)
        times.append(clock() - start)
        if result.outcome != Outcome.OK:
            break
    return np.array(times)


def sweep(robot, paths: list[Path], optimum: np.ndarray, settings: list[dict]) -> list[dict]:
    """One row per setting: mean and worst ratio to ``optimal``, median and p99 step (us)."""
    errors = [[run("pahf-refine", robot, path, **options)[0] for path in paths]
              for options in settings]  # fmt: skip
    times: list[list[np.ndarray]] = [[] for _ in settings]
    for path in paths:
        fastest: list[np.ndarray | None] = [None] * len(settings)
        for _ in range(REPEATS):
            for i, options in enumerate(settings):
                steps = step_times(robot, path, options)
                fastest[i] = steps if fastest[i] is None else np.minimum(fastest[i], steps)
        for i in range(len(settings)):
            times[i].append(fastest[i])
    rows = []
    for options, errs, steps in zip(settings, errors, times, strict=True):
        ratios = np.asarray(errs) / optimum
        pooled = np.concatenate(steps) * 1e6
        rows.append({
            **options,
            "mean_ratio": float(ratios.mean()),
            "worst_ratio": float(ratios.max()),
            "median_us": float(np.median(pooled)),
            "p99_us": float(np.percentile(pooled, 99)),
        })  # fmt: skip
    return rows


def main() -> int:
    start = time.perf_counter()
    robot = BUILTIN_ROBOTS["sim3"]
    sets = path_sets(robot)
    optimum = {key: np.array([run("optimal", robot, path)[0] for path in paths])
               for key, paths in sets.items()}  # fmt: skip

    names = list(GRID)
    settings = [dict(zip(names, values, strict=True))
                for values in itertools.product(*GRID.values())]  # fmt: skip
    columns = {}
    for key in ("paths13", "random"):
        columns[key] = sweep(robot, sets[key], optimum[key], settings)
    rows = []
    for i, options in enumerate(settings):
        row = {**options}
        for key, label in (("paths13", "P1-3"), ("random", "random")):
            stats = columns[key][i]
            row[f"{label} mean / worst"] = f"{stats['mean_ratio']:.3f} / {stats['worst_ratio']:.3f}"
            row[f"{label} median / p99 us"] = f"{stats['median_us']:.1f} / {stats['p99_us']:.0f}"
        rows.append(row)
    print(f"# pahf-refine sweep on sim3 (step {STEP_MM:g} mm; CPU time, least of {REPEATS})\n")
    print(markdown_table(rows))

    candidates = [
        options
        for i, options in enumerate(settings)
        if all(
            columns[key][i]["mean_ratio"] <= GOAL_MEAN
            and columns[key][i]["worst_ratio"] <= GOAL_RATIO
            for key in columns
        )
    ]
    confirm = sweep(robot, sets["held_out"], optimum["held_out"], candidates)
    print(f"Candidates on the held-out set, paths {HELD_OUT[0]}..{HELD_OUT[1] - 1}:\n")
    print(markdown_table(confirm))
    print(f"total {time.perf_counter() - start:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
