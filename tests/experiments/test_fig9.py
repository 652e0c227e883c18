"""Tests of contiplan.experiments.fig9: the shipped posture-adjustment scenarios."""

from __future__ import annotations

import pytest

from contiplan.experiments.fig9 import SCENARIOS, reproduce, run_scenario
from contiplan.planners.outcome import Outcome


@pytest.fixture(scope="module")
def results():
    return {s.name: run_scenario(s) for s in SCENARIOS}


@pytest.mark.parametrize("name", [s.name for s in SCENARIOS])
def test_plain_touches_adjusted_does_not(results, name):
    """In every scenario plain PAHF touches an obstacle and the adjusted run keeps clear."""
    runs = results[name]
    assert runs["plain"].extra["min_clearance_mm"] < 0
    assert runs["adjusted"].extra["min_clearance_mm"] > 0
    assert runs["adjusted"].extra["adjusted_steps"] > 0
    assert runs["plain"].extra["adjusted_steps"] == 0


@pytest.mark.parametrize("name", ["Path4", "P5P6"])
def test_tip_on_every_point(results, name):
    """Path4 and P5P6 are followed to the end, the tip on every path point, adjusted or not."""
    for run in results[name].values():
        assert run.completed, run.status
        assert run.tip_error_mm.max() <= 1e-6


def test_p7p8_reaches_the_edge_of_reach(results):
    """P7P8 ends at proto2's reach: both runs stop before its end and say so."""
    for run in results["P7P8"].values():
        assert not run.completed and run.outcome == Outcome.LIMIT
        assert "length_max" in {limit.limit for limit in run.stop.limits}
        assert len(run.deviation_mm) > 0.8 * len(run.path_points)


def test_reproduce_writes_table_and_figures(tmp_path):
    """``reproduce fig9`` writes a result per run, a figure per scenario and the table."""
    pytest.importorskip("matplotlib")
    text = reproduce(tmp_path)
    for s in SCENARIOS:
        assert (tmp_path / f"{s.name}_plain.json").exists()
        assert (tmp_path / f"{s.name}_adjusted.json").exists()
        assert (tmp_path / f"fig9_{s.name}.png").stat().st_size > 10_000
    table = (tmp_path / "fig9.md").read_text()
    assert table.count("\n") == 2 + 2 * len(SCENARIOS)
    assert "min_clearance_mm" in table and table in text
