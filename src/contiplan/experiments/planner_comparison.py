"""Every planner on the same paths, measured in one run: accuracy and single-step time.

The shared computation of Tables 3 and 4 and of ``benchmarks/bench_planners.py``. Each planner
runs with its default options; a planner that declares ``iv_model`` (PAHF) gets the IV the
shipped network predicts for the path (:func:`contiplan.learning.planner_iv`; the default IV
where no model applies), through
:func:`contiplan.planners.base.track`, which times every step after a warm-up and measures the
deviations independently of the planner.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from contiplan.kinematics.robot import BUILTIN_ROBOTS, Robot
from contiplan.learning import planner_iv
from contiplan.paths.path import DEFAULT_STEP_MM, Path
from contiplan.planners.registry import make_planner, planner_class, planner_names
from contiplan.scenarios import PROTO2_PATHS, SIM3_PATHS

TABLE_PATHS = ("Path1", "Path2", "Path3")
REFERENCE_PLANNER = "optimal"
TIMING_REFERENCE = "pahf"


def sim3_paths(
    names: Sequence[str] = TABLE_PATHS, step_mm: float = DEFAULT_STEP_MM
) -> dict[str, Path]:
    """The paper's sim3 paths by name (docs/conventions.md#scenarios), resampled at ``step_mm``."""
    robot = BUILTIN_ROBOTS["sim3"]
    return {name: Path.from_pcc(robot, SIM3_PATHS[name], step_mm) for name in names}


def proto2_paths(step_mm: float = DEFAULT_STEP_MM) -> dict[str, Path]:
    """The prototype's PCC paths P1P2, P3P4, P7P8 (docs/conventions.md#scenarios).

    P5P6 is left out: it is the line from (0, 0, 265) but proto2's initial tip is at
    (0, 0, 275), so it does not start at the tip as a path must (docs/conventions.md#paths).
    """
    robot = BUILTIN_ROBOTS["proto2"]
    return {name: Path.from_pcc(robot, params, step_mm) for name, params in PROTO2_PATHS.items()}


def compare_planners(
    robot: Robot,
    paths: Mapping[str, Path],
    planners: Sequence[str] | Mapping[str, Mapping[str, Any]] | None = None,
    progress: bool = False,
) -> list[dict[str, Any]]:
    """Run every planner on every path and summarise each run.

    Args:
        robot: The robot.
        paths: Paths by name.
        planners: Planner names (default options), or names mapped to their options; default
            every available planner (:func:`contiplan.planners.registry.planner_names`).
        progress: Show progress bars (runs, and steps within a run).

    Returns:
        One row per (path, planner), paths outer, with ``robot``, ``path``, ``planner``,
        ``steps`` (completed), ``error_mm`` (``Error_path``), ``mean_deviation_mm``,
        ``ratio_to_optimal`` (error over optimal's on that path; NaN without optimal or when
        either run stopped early),
        ``median_step_s``, ``p99_step_s``, ``time_ratio_to_pahf`` (median step time over
        pahf's on that path; NaN without pahf) and ``status``.
    """
    if planners is None:
        planners = planner_names()
    options: dict[str, Mapping[str, Any]] = (
        dict(planners) if isinstance(planners, Mapping) else {name: {} for name in planners}
    )
    runs = [(path_name, name) for path_name in paths for name in options]
    iterator: Any = runs
    if progress:
        from tqdm import tqdm

        iterator = tqdm(runs, desc="planners", unit="run")
    rows: list[dict[str, Any]] = []
    for path_name, name in iterator:
        chosen = dict(options[name])
        if "iv" not in chosen:
            # as the planner declares: PAHF as the paper runs it, with the network's IV for the
            # path (else the default)
            choice = planner_iv(planner_class(name), robot, paths[path_name])
            if choice is not None:
                chosen.update(choice.pahf_options)
        planner = make_planner(name, robot, **chosen)
        result = planner.track(paths[path_name], progress=progress)
        timing = result.step_time_summary
        rows.append(
            {
                "robot": robot.name,
                "path": path_name,
                "planner": name,
                "steps": len(result.deviation_mm),
                "error_mm": result.error_mm,
                "mean_deviation_mm": result.mean_deviation_mm,
                "ratio_to_optimal": math.nan,
                "median_step_s": timing["median"],
                "p99_step_s": timing["p99"],
                "time_ratio_to_pahf": math.nan,
                "status": result.status,
            }
        )
    _add_ratios(rows)
    return rows


def _add_ratios(rows: list[dict[str, Any]]) -> None:
    by_path: dict[str, dict[str, dict[str, Any]]] = {}
    for row in rows:
        by_path.setdefault(row["path"], {})[row["planner"]] = row
    for runs in by_path.values():
        reference = runs.get(REFERENCE_PLANNER)
        timing = runs.get(TIMING_REFERENCE)
        for row in runs.values():
            # Errors over different numbers of steps do not compare: both runs must complete.
            complete = row["status"] == "ok" and reference is not None
            if complete and reference["status"] == "ok" and reference["error_mm"] > 0:
                row["ratio_to_optimal"] = row["error_mm"] / reference["error_mm"]
            if timing is not None and timing["median_step_s"] > 0:
                row["time_ratio_to_pahf"] = row["median_step_s"] / timing["median_step_s"]
