"""The demo run: PAHF on Paths 1-3 of sim3 with the shipped defaults."""

from __future__ import annotations

from contiplan.kinematics.robot import BUILTIN_ROBOTS
from contiplan.learning import planner_iv
from contiplan.paths.path import DEFAULT_STEP_MM, Path
from contiplan.planners.base import TrackResult
from contiplan.planners.registry import make_planner, planner_class
from contiplan.scenarios import SIM3_PATHS

DEMO_PATHS = ("Path1", "Path2", "Path3")


def run_demo(planner: str = "pahf", step_mm: float = DEFAULT_STEP_MM) -> dict[str, TrackResult]:
    """Track Paths 1-3 on ``sim3`` with ``planner`` (default options); results by path name."""
    robot = BUILTIN_ROBOTS["sim3"]
    results = {}
    for name in DEMO_PATHS:
        path = Path.from_pcc(robot, SIM3_PATHS[name], step_mm)
        # the shipped network's IV where the planner takes it, else its default
        choice = planner_iv(planner_class(planner), robot, path)
        options = {} if choice is None else choice.pahf_options
        results[name] = make_planner(planner, robot, **options).track(path)
    return results


def summary_rows(results: dict[str, TrackResult]) -> list[dict[str, object]]:
    """One row per run: path, error, mean deviation, median and p99 step time (us), status."""
    rows = []
    for name, result in results.items():
        timing = result.step_time_summary
        rows.append(
            {
                "path": name,
                "steps": len(result.deviation_mm),
                "error_mm": result.error_mm,
                "mean_deviation_mm": result.mean_deviation_mm,
                "max_tip_error_mm": float(result.tip_error_mm.max()),
                "median_step_us": timing["median"] * 1e6,
                "p99_step_us": timing["p99"] * 1e6,
                "status": result.status,
            }
        )
    return rows
