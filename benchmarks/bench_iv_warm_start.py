"""Which IV should ``pahf-refine`` warm-start from: the network's prediction or ``DEFAULT_IV``?

``pahf-refine`` refines PAHF's update, so PAHF's IV sets its warm start. This runs it (default
options otherwise) with both IVs on the sets of ``benchmarks/bench_refine.py`` (Paths 1-3 of
sim3; the random set, paths 0..49 of the evaluation stream, seed 0; the held-out set, paths
50..99), PAHF alone with both for reference, and ``optimal`` as the yardstick. The network's IV
is the shipped sim3 model's prediction for each path (:func:`contiplan.learning.choose_iv`).
Errors are deterministic (no time budget), so the machine's load does not change them. Prints
a Markdown table: runs completed (PAHF alone stops where a limit keeps its tip off a point),
mean and worst ``Error_path`` ratio to ``optimal`` and mean ``Error_path`` over the completed
runs, and on how many paths each IV gave the lower error (a stopped run counts as infinite).

    .venv/bin/python benchmarks/bench_iv_warm_start.py
"""

from __future__ import annotations

import sys
import time

import numpy as np

from contiplan.experiments.tables import markdown_table
from contiplan.kinematics.robot import BUILTIN_ROBOTS
from contiplan.learning import choose_iv
from contiplan.learning.sampling import EVALUATION_STREAM, sample_paths
from contiplan.paths.path import Path
from contiplan.planners.pahf import DEFAULT_IV
from contiplan.planners.registry import make_planner
from contiplan.scenarios import SIM3_PATHS

SEED = 0
STEP_MM = 2.0
SETS = {"Paths 1-3": None, "random (0..49)": (0, 50), "held-out (50..99)": (50, 100)}


def error(name: str, robot, path: Path, **options) -> float:
    """``Error_path`` of one run (inf when the run stopped early), mm."""
    result = make_planner(name, robot, **options).track(path)
    return result.error_mm if result.completed else float("inf")


def main() -> int:
    start = time.perf_counter()
    robot = BUILTIN_ROBOTS["sim3"]
    rows = []
    for label, span in SETS.items():
        if span is None:
            paths = [
                Path.from_pcc(robot, SIM3_PATHS[p], STEP_MM) for p in ("Path1", "Path2", "Path3")
            ]
        else:
            params = sample_paths(robot, SEED, np.arange(*span), EVALUATION_STREAM)
            paths = [Path.from_pcc(robot, p, STEP_MM) for p in params]
        optimum = np.array([error("optimal", robot, path) for path in paths])
        predicted = []
        for path in paths:
            choice = choose_iv(robot, path)
            if not choice.source.startswith("model"):
                raise SystemExit(f"no network IV for {path.description}: {choice.notice}")
            predicted.append(choice.iv)
        for planner in ("pahf-refine", "pahf"):
            by_iv = {
                "network": np.array(
                    [
                        error(planner, robot, p, iv=iv)
                        for p, iv in zip(paths, predicted, strict=True)
                    ]
                ),
                "DEFAULT_IV": np.array([error(planner, robot, p, iv=DEFAULT_IV) for p in paths]),
            }
            for iv_label, errors in by_iv.items():
                other = by_iv["DEFAULT_IV" if iv_label == "network" else "network"]
                done = np.isfinite(errors)
                ratios = errors[done] / optimum[done]
                rows.append(
                    {
                        "set": label,
                        "planner": planner,
                        "iv": iv_label,
                        "completed": f"{int(done.sum())}/{len(paths)}",
                        "mean_ratio": float(ratios.mean()) if done.any() else float("nan"),
                        "worst_ratio": float(ratios.max()) if done.any() else float("nan"),
                        "mean_error_mm": float(errors[done].mean()) if done.any() else float("nan"),
                        "lower_error_paths": f"{int((errors < other).sum())}/{len(paths)}",
                    }
                )
    print(f"# pahf-refine's warm start on sim3: network IV vs DEFAULT_IV (step {STEP_MM:g} mm)\n")
    print(markdown_table(rows))
    print(f"total {time.perf_counter() - start:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
