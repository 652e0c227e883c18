"""Paper Fig. 9 and section 4.3: head-following with and without local posture adjustment.

Three scenarios, each with a shipped scene file (``contiplan/data/scenes``):

- ``Path4`` on ``sim3`` in a confined space (paper 3.3, Fig. 9), scene ``fig9_path4``;
- ``P5P6`` on ``proto2`` (paper 4.3, Fig. 12), the sideways line moved up to start at the
  initial tip, ``(0, 0, 275) -> (0, 150, 275)`` (the paper's line is at z = 265, 10 mm below
  proto2's initial tip, where paths start: docs/conventions.md#paths), scene ``fig9_p5p6``;
- ``P7P8`` on ``proto2`` (paper 4.3, Fig. 13), scene ``fig9_p7p8``.

Each runs PAHF twice over the same scene: plain (clearance only measured) and with the
adjustment. The IV is PAHF's default, except on P5P6, where the default IV leaves the line
after a few points (segment 2 shortens to its minimum) and ``(32, pi, 5pi/8)``, the best IV of
a grid search over that path, is used for both runs. Plotting lives in :mod:`contiplan.viz`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path as FilePath

from contiplan.experiments.tables import csv_table, markdown_table
from contiplan.kinematics.robot import load_robot
from contiplan.obstacles.loading import load_scene
from contiplan.paths.path import Path
from contiplan.planners.base import TrackResult
from contiplan.planners.pahf import DEFAULT_IV, PAHF
from contiplan.scenarios import PROTO2_PATHS, SIM3_PATHS

# P5P6 (paper Eq. 28) moved up by 10 mm to start at proto2's initial tip (0, 0, 275).
P5P6_SHIFTED = ((0.0, 0.0, 275.0), (0.0, 150.0, 275.0))
P5P6_IV = (32.0, math.pi, 5 * math.pi / 8)


@dataclass(frozen=True)
class Scenario:
    """One posture-adjustment scenario.

    Attributes:
        name: Path name as in the paper.
        robot: Built-in robot name.
        scene: Shipped scene name.
        iv: PAHF's ``[k_L, theta_rot, theta_y]``.
        paper: Where the paper shows it.
    """

    name: str
    robot: str
    scene: str
    iv: tuple[float, float, float]
    paper: str

    def path(self, step_mm: float = 2.0) -> Path:
        """The scenario's path at ``step_mm``."""
        robot = load_robot(self.robot)
        if self.name == "P5P6":
            return Path.from_polyline(robot, P5P6_SHIFTED, step_mm, "P5P6 (shifted to z = 275)")
        params = SIM3_PATHS.get(self.name) or PROTO2_PATHS[self.name]
        return Path.from_pcc(robot, params, step_mm)


SCENARIOS: tuple[Scenario, ...] = (
    Scenario("Path4", "sim3", "fig9_path4", DEFAULT_IV, "Fig. 9 (3.3)"),
    Scenario("P5P6", "proto2", "fig9_p5p6", P5P6_IV, "Fig. 12 (4.3)"),
    Scenario("P7P8", "proto2", "fig9_p7p8", DEFAULT_IV, "Fig. 13 (4.3)"),
)


def run_scenario(scenario: Scenario, step_mm: float = 2.0) -> dict[str, TrackResult]:
    """Plain and adjusted PAHF runs of one scenario: ``{"plain": .., "adjusted": ..}``."""
    robot = load_robot(scenario.robot)
    scene = load_scene(scenario.scene)
    path = scenario.path(step_mm)
    plain = PAHF(robot, iv=scenario.iv).track(path, scene=scene)
    adjusted = PAHF(robot, iv=scenario.iv, scene=scene).track(path)
    return {"plain": plain, "adjusted": adjusted}


def summary_rows(results: dict[str, dict[str, TrackResult]]) -> list[dict[str, object]]:
    """One table row per scenario and run."""
    rows = []
    for name, runs in results.items():
        for kind, result in runs.items():
            steps = len(result.deviation_mm)
            rows.append(
                {
                    "path": name,
                    "run": kind,
                    "steps": f"{steps}/{len(result.path_points)}",
                    "min_clearance_mm": result.extra["min_clearance_mm"],
                    "contact": "yes" if result.extra["min_clearance_mm"] < 0 else "no",
                    "error_mm": result.error_mm,
                    "mean_deviation_mm": result.mean_deviation_mm,
                    "max_tip_error_mm": float(result.tip_error_mm.max()) if steps else math.nan,
                    "adjusted_steps": result.extra["adjusted_steps"],
                    "median_step_us": result.step_time_summary["median"] * 1e6,
                    "status": result.status,
                }
            )
    return rows


def reproduce(out_dir: FilePath, progress: bool = False) -> str:
    """Run every scenario with and without adjustment; write results, table and figures.

    Files: ``<path>_plain.json``, ``<path>_adjusted.json``, ``fig9_<path>.png`` per scenario,
    ``fig9.md`` and ``fig9.csv``. Returns the Markdown table.
    """
    from contiplan.io import atomic_write_text, write_result
    from contiplan.viz._deps import require_matplotlib
    from contiplan.viz.figures import grid_figure, save_figure
    from contiplan.viz.run import run_from_result

    require_matplotlib()  # fail before any work when the viz extra is missing
    out_dir = FilePath(out_dir)
    scenarios = SCENARIOS
    if progress:
        from tqdm import tqdm

        scenarios = tqdm(SCENARIOS, desc="fig9", unit="scenario", leave=False)
    results = {}
    for scenario in scenarios:
        runs = run_scenario(scenario)
        results[scenario.name] = runs
        for kind, result in runs.items():
            write_result(out_dir / f"{scenario.name}_{kind}.json", result)
        figure = grid_figure(
            [[run_from_result(runs["plain"], "plain PAHF"),
              run_from_result(runs["adjusted"], "PAHF + posture adjustment")]],
            [f"{scenario.name} ({scenario.robot})"],
            f"{scenario.paper}: {scenario.name} on {scenario.robot}, scene {scenario.scene}",
        )  # fmt: skip
        save_figure(figure, out_dir / f"fig9_{scenario.name}.png")
    rows = summary_rows(results)
    table = markdown_table(rows)
    atomic_write_text(out_dir / "fig9.md", table)
    atomic_write_text(out_dir / "fig9.csv", csv_table(rows))
    return f"Posture adjustment (paper Fig. 9, 12, 13):\n\n{table}\nwrote {out_dir}/"
