"""Paper Fig. 8: every registered planner on Paths 1-3 of sim3 (Table 3's runs), side by side.

:func:`fig8_runs` computes the runs (pure data); :func:`reproduce` draws them with
:mod:`contiplan.viz` (per path a row of 3D views and a row of top views, one column per planner,
and a column comparing their deviation per step) and writes the figure, a summary table and
every run's result file. Every planner runs with its default options, except those that declare
``iv_model`` (PAHF), which take the IV the shipped network predicts
(:func:`contiplan.experiments.fig7.predicted_iv`: the default IV where no model is shipped, and
the label says so).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path as FilePath
from typing import Any

from contiplan.experiments.fig7 import DEFAULT_LABEL, predicted_iv
from contiplan.experiments.tables import markdown_table
from contiplan.io import atomic_write_text, write_result
from contiplan.kinematics.robot import BUILTIN_ROBOTS
from contiplan.paths.path import DEFAULT_STEP_MM, Path
from contiplan.planners.base import TrackResult
from contiplan.planners.registry import make_planner, planner_inputs, planner_names
from contiplan.scenarios import PAPER_TABLE3, SIM3_PATHS

FIG8_PATHS = ("Path1", "Path2", "Path3")


def fig8_runs(
    planners: Sequence[str] | None = None,
    paths: Sequence[str] = FIG8_PATHS,
    step_mm: float = DEFAULT_STEP_MM,
    progress: bool = False,
) -> dict[str, dict[str, TrackResult]]:
    """Each planner on each path.

    Args:
        planners: Planner names; default every registered one (:func:`planner_names`).
        paths: Names from :data:`contiplan.scenarios.SIM3_PATHS`.
        step_mm: Path step, mm.
        progress: Show progress bars (runs, and steps within a slow run).

    Returns:
        ``runs[path][planner]``; PAHF's result has ``extra["iv_source"]`` and
        ``extra["iv_label"]`` (``IVpre`` or ``IVdefault``).
    """
    robot = BUILTIN_ROBOTS["sim3"]
    names = list(planner_names() if planners is None else planners)
    jobs = [(p, name) for p in paths for name in names]
    iterator: Any = jobs
    if progress:
        from tqdm import tqdm

        iterator = tqdm(jobs, desc="fig8 runs", unit="run")
    runs: dict[str, dict[str, TrackResult]] = {}
    resampled = {p: Path.from_pcc(robot, SIM3_PATHS[p], step_mm) for p in paths}
    for path_name, name in iterator:
        path = resampled[path_name]
        extra = {}
        if planner_inputs(name).iv_model:
            label, iv, source = predicted_iv(robot, path)
            planner = make_planner(name, robot, iv=iv, iv_source=source)
            extra = {"iv_source": source, "iv_label": label}
        else:
            planner = make_planner(name, robot)
        result = planner.track(path, progress=progress and name in ("pso", "optimal"))
        result.extra.update(extra)
        runs.setdefault(path_name, {})[name] = result
    return runs


def run_label(name: str, result: TrackResult) -> str:
    """Column label: the planner name, with which IV a planner that takes the network's used."""
    label = result.extra.get("iv_label")
    if label:
        return f"{name} ({'default IV' if label == DEFAULT_LABEL else 'predicted IV'})"
    return name


def summary_rows(runs: Mapping[str, Mapping[str, TrackResult]]) -> list[dict[str, object]]:
    """One row per run: path, planner, Error_path, mean deviation, the paper's figure, status."""
    rows = []
    for path_name, by_planner in runs.items():
        for name, result in by_planner.items():
            rows.append(
                {
                    "path": path_name,
                    "planner": run_label(name, result),
                    "steps": len(result.deviation_mm),
                    "error_mm": result.error_mm,
                    "mean_deviation_mm": result.mean_deviation_mm,
                    "paper_mm": PAPER_TABLE3.get(path_name, {}).get(name, float("nan")),
                    "status": result.status,
                }
            )
    return rows


def reproduce(
    out_dir: FilePath,
    progress: bool = False,
    planners: Sequence[str] | None = None,
    paths: Sequence[str] = FIG8_PATHS,
    step_mm: float = DEFAULT_STEP_MM,
) -> str:
    """Compute Fig. 8's runs and write ``fig8.png``, ``fig8.md`` and ``fig8-runs/*.json``.

    ``planners`` defaults to every registered one, ``paths`` and ``step_mm`` to the paper's;
    fewer make a quick check.
    """
    from contiplan.viz.figures import grid_figure, save_figure
    from contiplan.viz.run import run_from_result

    out_dir = FilePath(out_dir)
    runs = fig8_runs(planners, paths, step_mm, progress=progress)
    rows = [
        [run_from_result(result, label=run_label(name, result)) for name, result in by.items()]
        for by in runs.values()
    ]
    figure = grid_figure(rows, list(runs), "Fig. 8: path tracking by every planner (sim3)")
    save_figure(figure, out_dir / "fig8.png")
    for path_name, by_planner in runs.items():
        for name, result in by_planner.items():
            write_result(out_dir / "fig8-runs" / f"{path_name}_{name}.json", result)
    table = markdown_table(summary_rows(runs))
    atomic_write_text(out_dir / "fig8.md", "# Fig. 8 runs (Table 3): Error_path in mm\n\n" + table)
    return f"{table}\nwrote fig8.png, fig8.md and fig8-runs/ to {out_dir}/"
