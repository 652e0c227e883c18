"""Planner comparison rows, and Tables 3 and 4 built from them."""

from __future__ import annotations

import csv
import math

import pytest

from contiplan.experiments import table3, table4
from contiplan.experiments.planner_comparison import compare_planners, proto2_paths, sim3_paths
from contiplan.paths.path import Path
from contiplan.scenarios import PAPER_TABLE3, PAPER_TABLE4


def _short(path: Path, steps: int = 4) -> Path:
    return Path(path.points[:steps], path.start, path.step_mm, path.description)


@pytest.fixture(scope="module")
def rows():
    """pahf, pso and optimal on a prefix of Paths 1 and 2 (few iterations for speed)."""
    from contiplan.kinematics.robot import BUILTIN_ROBOTS

    paths = {name: _short(path) for name, path in sim3_paths(("Path1", "Path2")).items()}
    planners = {"pahf": {}, "pso": {"particles": 8, "iterations": 10}, "optimal": {"starts": 2}}
    return compare_planners(BUILTIN_ROBOTS["sim3"], paths, planners)


def test_one_row_per_path_and_planner(rows):
    """Rows come paths outer, planners inner, each with a completed run's summary."""
    assert [(r["path"], r["planner"]) for r in rows] == [
        (p, n) for p in ("Path1", "Path2") for n in ("pahf", "pso", "optimal")
    ]
    assert all(r["steps"] == 4 and r["status"] == "ok" for r in rows)
    assert all(r["median_step_s"] > 0 and r["p99_step_s"] >= r["median_step_s"] for r in rows)


def test_ratios_are_against_the_same_path(rows):
    """ratio_to_optimal and time_ratio_to_pahf divide by that path's optimal and pahf runs."""
    for path in ("Path1", "Path2"):
        by_name = {r["planner"]: r for r in rows if r["path"] == path}
        for row in by_name.values():
            expected = row["error_mm"] / by_name["optimal"]["error_mm"]
            assert row["ratio_to_optimal"] == pytest.approx(expected)
            timing = row["median_step_s"] / by_name["pahf"]["median_step_s"]
            assert row["time_ratio_to_pahf"] == pytest.approx(timing)
        assert by_name["optimal"]["ratio_to_optimal"] == 1.0
        assert by_name["pahf"]["error_mm"] >= by_name["optimal"]["error_mm"]


def test_ratios_are_missing_without_the_reference():
    """Without optimal or pahf in the run the ratios are NaN, not made up."""
    from contiplan.kinematics.robot import BUILTIN_ROBOTS

    paths = {"Path1": _short(sim3_paths(("Path1",))["Path1"], 2)}
    (row,) = compare_planners(BUILTIN_ROBOTS["sim3"], paths, ["fabrik"])
    assert math.isnan(row["ratio_to_optimal"]) and math.isnan(row["time_ratio_to_pahf"])


def test_tables_carry_the_paper_figures(rows):
    """Table 3 and 4 rows put the paper's figure for the same path and planner next to ours."""
    for row in table3.table3_rows(rows):
        paper = PAPER_TABLE3[row["path"]].get(row["planner"], math.nan)
        if math.isnan(paper):
            assert math.isnan(row["paper_error_mm"])
        else:
            assert row["paper_error_mm"] == paper
    for row in table4.table4_rows(rows):
        paper = PAPER_TABLE4[row["path"]]
        if row["planner"] in paper:
            assert row["paper_time_s"] == paper[row["planner"]]
            assert row["paper_ratio_to_pahf"] == pytest.approx(
                paper[row["planner"]] / paper["pahf"]
            )
        else:
            assert math.isnan(row["paper_time_s"])


@pytest.mark.parametrize("module", [table3, table4])
def test_reproduce_writes_markdown_and_csv(tmp_path, monkeypatch, rows, module):
    """reproduce() writes the table as Markdown and as CSV with one line per row."""
    monkeypatch.setattr(module, "compare_planners", lambda *args, **kwargs: rows)
    name = module.__name__.rsplit(".", 1)[-1]
    summary = module.reproduce(tmp_path / "out")
    markdown = (tmp_path / "out" / f"{name}.md").read_text()
    assert "| Path1 | optimal |" in markdown and markdown.split("\n\n", 1)[1] in summary
    with open(tmp_path / "out" / f"{name}.csv", newline="") as stream:
        table = list(csv.DictReader(stream))
    assert len(table) == len(rows)
    assert "n/a" not in (tmp_path / "out" / f"{name}.csv").read_text()


def test_proto2_paths_start_at_its_tip():
    """The prototype paths of docs/conventions.md#scenarios (P5P6 excluded) are built on proto2."""
    paths = proto2_paths()
    assert list(paths) == ["P1P2", "P3P4", "P7P8"]
    assert all(abs(p.start[2] - 275.0) < 1e-9 for p in paths.values())
