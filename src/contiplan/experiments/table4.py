"""Table 4: median single-step time of every planner on Paths 1-3 of sim3, next to the paper's.

All planners run in one go (:func:`contiplan.experiments.planner_comparison.compare_planners`).
Steps are timed as in docs/conventions.md#tracking-metric (after a warm-up). The paper
reports means over 100 steps on other hardware, so compare ratios (``time_ratio_to_pahf``, both
measured here and in the paper), not absolute times.
"""

from __future__ import annotations

import math
from pathlib import Path as FilePath
from typing import Any

from contiplan.experiments.planner_comparison import TABLE_PATHS, compare_planners, sim3_paths
from contiplan.experiments.table3 import display
from contiplan.experiments.tables import csv_table, markdown_table
from contiplan.io import atomic_write_text
from contiplan.kinematics.robot import BUILTIN_ROBOTS
from contiplan.scenarios import PAPER_TABLE4


def table4_rows(comparison: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Table 4 rows (path, planner, step times, ratio to pahf, the paper's) from comparison rows."""
    rows = []
    for row in comparison:
        paper = PAPER_TABLE4.get(row["path"], {})
        paper_time = paper.get(row["planner"], math.nan)
        paper_pahf = paper.get("pahf", math.nan)
        rows.append(
            {
                "path": row["path"],
                "planner": row["planner"],
                "median_step_s": row["median_step_s"],
                "p99_step_s": row["p99_step_s"],
                "time_ratio_to_pahf": row["time_ratio_to_pahf"],
                "paper_time_s": paper_time,
                "paper_ratio_to_pahf": paper_time / paper_pahf,
                "status": row["status"],
            }
        )
    return rows


def reproduce(out_dir: FilePath, progress: bool = False) -> str:
    """Measure Table 4, write ``table4.md`` and ``table4.csv`` into ``out_dir``; returns it."""
    out_dir = FilePath(out_dir)
    robot = BUILTIN_ROBOTS["sim3"]
    comparison = compare_planners(robot, sim3_paths(TABLE_PATHS), progress=progress)
    rows = table4_rows(comparison)
    table = markdown_table(display(rows), digits=3)
    title = "Table 4: single-step time (s) on sim3, step 2 mm (median and p99 of every step)\n\n"
    atomic_write_text(out_dir / "table4.md", title + table)
    atomic_write_text(out_dir / "table4.csv", csv_table(rows))
    return f"{title}{table}\nwrote table4.md and table4.csv to {out_dir}/"
