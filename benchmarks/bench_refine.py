"""``pahf-refine`` against ``optimal``, PAHF and the baselines on sim3, all in this one run.

Goals (docs/pahf_refine.md), at the defaults: mean and worst ``Error_path`` ratios to
``optimal`` of at most 1.10 and 1.25 on Paths 1-3 and on the random and held-out sets, median
single-step time <= 50 us, p99 <= 150 us. Prints Markdown tables and writes the trade-off
figure (iterations or time budget per step against the error ratio) to
``docs/img/pahf_refine_tradeoff.png``.

The random set: :func:`contiplan.learning.sampling.sample_paths` on sim3, seed 0, the
evaluation stream, paths 0..49 (ranges in that module), step 2 mm. A second set, paths
50..99 of the same stream, was held out while the explore start and the damping were chosen:
it shows how far the figures of the first carry over. ``optimal`` runs once per path (default
options: 4 starts, seed 0) and its errors are the yardstick. PSO (20 ms a step) runs on Paths
1-3 only, to keep this script near two minutes.

    .venv/bin/python benchmarks/bench_refine.py
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path as FilePath

import numpy as np

from contiplan.experiments.tables import markdown_table
from contiplan.kinematics.robot import BUILTIN_ROBOTS
from contiplan.learning.sampling import EVALUATION_STREAM, sample_paths
from contiplan.paths.path import Path
from contiplan.planners.registry import make_planner
from contiplan.scenarios import SIM3_PATHS

SEED = 0
RANDOM_PATHS = 50
STEP_MM = 2.0
GOAL_RATIO = 1.25
BASELINES = ("pahf", "fabrik", "crrik", "jacobian")
SLOW_BASELINES = ("pso",)  # Paths 1-3 only
HELD_OUT = (50, 100)  # paths of the second random set
NAMED_PATHS = ("Path1", "Path2", "Path3")
ITERATIONS = (0, 1, 2, 3, 4, 6)
BUDGETS_US = (50.0, 75.0, 100.0, 150.0, 200.0)
FIGURE_TOP = 1.6  # the figure's highest ratio
FIGURE = FilePath(__file__).resolve().parents[1] / "docs" / "img" / "pahf_refine_tradeoff.png"


def path_sets(robot) -> dict[str, list[Path]]:
    """Paths 1-3 (``"paths13"``), the random set and the held-out set (``"random"``,
    ``"held_out"``; module docstring) of ``robot``, step :data:`STEP_MM`."""
    sets = {"paths13": [Path.from_pcc(robot, SIM3_PATHS[name], STEP_MM) for name in NAMED_PATHS]}
    for key, indices in (("random", np.arange(RANDOM_PATHS)), ("held_out", np.arange(*HELD_OUT))):
        params = sample_paths(robot, SEED, indices, EVALUATION_STREAM)
        sets[key] = [Path.from_pcc(robot, p, STEP_MM) for p in params]
    return sets


def run(name: str, robot, path: Path, **options) -> tuple[float, np.ndarray, bool]:
    """``(Error_path, step times (k,) s, completed)`` of one planner along one path."""
    result = make_planner(name, robot, **options).track(path)
    return result.error_mm, result.step_time_s, result.completed


def summary(errors, optimum, times, completed) -> dict[str, float]:
    """Mean and worst error ratio to ``optimal``, pooled step times (us), completed runs."""
    ratios = np.asarray(errors) / np.asarray(optimum)
    pooled = np.concatenate(times) * 1e6
    return {
        "mean_ratio": float(ratios.mean()),
        "worst_ratio": float(ratios.max()),
        "within_1.25": int((ratios <= GOAL_RATIO).sum()),
        "completed": int(np.sum(completed)),
        "median_step_us": float(np.median(pooled)),
        "p99_step_us": float(np.percentile(pooled, 99)),
    }


def evaluate(name, robot, paths, optimum, **options) -> tuple[dict[str, float], list[float]]:
    """:func:`summary` of one planner over a set of paths, and its per-path errors."""
    errors, times, completed = [], [], []
    for path in paths:
        error, step_times, done = run(name, robot, path, **options)
        errors.append(error)
        times.append(step_times)
        completed.append(done)
    return summary(errors, optimum, times, completed), errors


def tradeoff_figure(curves: dict[str, list[dict]], out: FilePath) -> None:
    """Error ratio (mean and worst) against median step time, one marker per setting.

    PAHF (0 iterations, about 5 us) is left out of the axes and named in the title; ratios above
    :data:`FIGURE_TOP` are drawn at the top edge with their value.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from contiplan.io import atomic_write_bytes

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
    for ax, key, title in zip(axes, ("paths13", "random"), ("Paths 1-3", "random set (50)"),
                              strict=True):  # fmt: skip
        pahf = next(row for row in curves[key] if row["setting"] == "0")
        for label, style, color in (("iterations", "o-", "C0"), ("budget", "s--", "C2"),
                                    ("no explore", "x", "C3")):  # fmt: skip
            rows = [row for row in curves[key] if row["kind"] == label and row is not pahf]
            x = [row["median_step_us"] for row in rows]
            for stat, alpha in (("mean_ratio", 1.0), ("worst_ratio", 0.45)):
                y = [min(row[stat], FIGURE_TOP) for row in rows]
                ax.plot(x, y, style, color=color, alpha=alpha,
                        label=f"{stat.split('_')[0]}, {label}")  # fmt: skip
                for row, xi, yi in zip(rows, x, y, strict=True):
                    text = row["setting"] or label
                    if row[stat] > FIGURE_TOP:
                        text += f" ({row[stat]:.2g})"
                    ax.annotate(text, (xi, yi), fontsize=7, alpha=alpha,
                                textcoords="offset points", xytext=(3, 3))  # fmt: skip
        ax.axhline(GOAL_RATIO, color="k", lw=0.8, ls=":", label="goal 1.25x")
        ax.axvline(100.0, color="r", lw=0.8, ls=":", label="100 us")
        ax.set_ylim(0.98, FIGURE_TOP + 0.02)
        ax.set_xlabel("median single-step time (us)")
        ax.set_ylabel("Error_path / optimal")
        ax.set_title(f"pahf-refine on sim3, {title}\n(PAHF: {pahf['mean_ratio']:.2f} mean, "
                     f"{pahf['worst_ratio']:.3g} worst at {pahf['median_step_us']:.0f} us)",
                     fontsize=9)  # fmt: skip
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    import io

    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=120)
    plt.close(fig)
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(out, buffer.getvalue())


def main() -> int:
    start = time.perf_counter()
    robot = BUILTIN_ROBOTS["sim3"]
    sets = path_sets(robot)

    # The yardstick, once per path.
    optimum = {}
    for key, paths in sets.items():
        errors, times, completed = [], [], []
        for path in paths:
            error, step_times, done = run("optimal", robot, path)
            errors.append(error)
            times.append(step_times)
            completed.append(done)
        optimum[key] = (np.array(errors), times, completed)

    # Table 1: Paths 1-3, every planner.
    rows = []
    per_path = {"optimal": optimum["paths13"][0]}
    for name in ("pahf-refine", *BASELINES, *SLOW_BASELINES):
        stats, errors = evaluate(name, robot, sets["paths13"], optimum["paths13"][0])
        per_path[name] = errors
        rows.append({"planner": name, **stats})
    errors, times, completed = optimum["paths13"]
    rows.insert(0, {"planner": "optimal", **summary(errors, errors, times, completed)})
    path_rows = [
        {"planner": name, **{p: float(e) for p, e in zip(NAMED_PATHS, errors, strict=True)}}
        for name, errors in per_path.items()
    ]

    # Table 2: the random set.
    errors, times, completed = optimum["random"]
    random_rows = [{"planner": "optimal", **summary(errors, errors, times, completed)}]
    for name in ("pahf-refine", *BASELINES):
        stats, _ = evaluate(name, robot, sets["random"], optimum["random"][0])
        random_rows.append({"planner": name, **stats})

    # Table 3: the second random set, pahf-refine with and without the explore start.
    held_rows = []
    for label, options in (("pahf-refine", {}), ("without explore", {"explore_fraction": 0.0})):
        stats, _ = evaluate("pahf-refine", robot, sets["held_out"], optimum["held_out"][0],
                            **options)  # fmt: skip
        held_rows.append({"planner": label, **stats})

    # Table 4: the trade-off, by iteration count and by time budget (other options default).
    curves: dict[str, list[dict]] = {"paths13": [], "random": []}
    settings = [("iterations", str(k), {"iterations": k}) for k in ITERATIONS]
    settings += [("budget", f"{b:g} us", {"budget_us": b}) for b in BUDGETS_US]
    settings.append(("no explore", "", {"explore_fraction": 0.0}))
    trade_rows = []
    for kind, label, options in settings:
        row = {"setting": f"{kind} {label}".strip()}
        for key in curves:
            paths = sets[key]
            stats, _ = evaluate("pahf-refine", robot, paths, optimum[key][0], **options)
            curves[key].append({"kind": kind, "setting": label, **stats})
            row[f"{key}_mean"] = stats["mean_ratio"]
            row[f"{key}_worst"] = stats["worst_ratio"]
            row[f"{key}_median_us"] = stats["median_step_us"]
            row[f"{key}_p99_us"] = stats["p99_step_us"]
        trade_rows.append(row)

    try:
        tradeoff_figure(curves, FIGURE)
        figure_note = f"figure written to {FIGURE}"
    except ImportError:
        figure_note = "figure skipped (matplotlib missing: pip install 'contiplan[viz]')"

    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"# pahf-refine on sim3 (step {STEP_MM:g} mm; load average {load:.1f} at the end)\n")
    print("Error_path per path (mm):\n")
    print(markdown_table(path_rows))
    print("Paths 1-3 (ratios to optimal; step times pooled over the three paths):\n")
    print(markdown_table(rows))
    print(f"Random set: {RANDOM_PATHS} two-segment paths (seed {SEED}, evaluation stream):\n")
    print(markdown_table(random_rows))
    print(f"Second random set, paths {HELD_OUT[0]}..{HELD_OUT[1] - 1} (held out):\n")
    print(markdown_table(held_rows))
    print("Trade-off of pahf-refine (ratios to optimal; other options at their defaults):\n")
    print(markdown_table(trade_rows))
    print(figure_note)
    print(f"total {time.perf_counter() - start:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
