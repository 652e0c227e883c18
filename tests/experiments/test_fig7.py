"""Fig. 7's runs (Table 2: PAHF with IV1-IV3 and the predicted IV) and its reproduce command."""

from __future__ import annotations

import numpy as np
import pytest

from contiplan.experiments import fig7
from contiplan.planners.pahf import DEFAULT_IV
from contiplan.scenarios import TABLE2_IVS
from contiplan.viz.run import load_run


def test_iv1_on_path1_matches_the_spec_sanity_figure():
    """fig7's IV1 run on Path1 (2 mm): docs/conventions.md#reference-figures, about 11.8 mm."""
    runs = fig7.fig7_runs(paths=("Path1",))
    assert runs["Path1"]["IV1"].error_mm == pytest.approx(11.79, abs=0.05)


def test_each_column_uses_its_iv(monkeypatch):
    """Columns IV1-IV3 run Table 2's IVs; without a model the fourth is the labelled default."""
    from contiplan.learning import predict

    monkeypatch.setattr(
        predict, "choose_iv", lambda robot, path: predict.IVChoice(DEFAULT_IV, "default", "")
    )
    runs = fig7.fig7_runs(paths=("Path2",), step_mm=6.0)["Path2"]
    assert list(runs) == ["IV1", "IV2", "IV3", "IVdefault"]
    for label, iv in TABLE2_IVS.items():
        np.testing.assert_allclose(runs[label].params["iv"], iv)
    np.testing.assert_allclose(runs["IVdefault"].params["iv"], DEFAULT_IV)
    assert runs["IVdefault"].extra["iv_source"] == "default"


def test_a_shipped_model_gives_the_predicted_column(monkeypatch):
    """When a model predicts an IV, the fourth column is IVpre and runs with that IV."""
    from contiplan.learning import predict

    chosen = (3.0, 0.5, 0.25)
    monkeypatch.setattr(
        predict, "choose_iv", lambda robot, path: predict.IVChoice(chosen, "model:m.npz")
    )
    runs = fig7.fig7_runs(paths=("Path1",), step_mm=6.0)["Path1"]
    assert "IVpre" in runs and "IVdefault" not in runs
    np.testing.assert_allclose(runs["IVpre"].params["iv"], chosen)
    assert fig7.summary_rows({"Path1": runs})[3]["paper_mm"] == pytest.approx(3.9552)


def test_reproduce_writes_figure_table_and_runs(tmp_path):
    """reproduce writes a non-trivial PNG, a table row per run and loadable result files."""
    text = fig7.reproduce(tmp_path, paths=("Path1",), step_mm=6.0)
    png = (tmp_path / "fig7.png").read_bytes()
    assert png[:4] == b"\x89PNG" and len(png) > 20_000
    table = (tmp_path / "fig7.md").read_text()
    assert table.count("| Path1 |") == 4 and "Path1 | IV1" in text
    files = sorted((tmp_path / "fig7-runs").iterdir())
    assert len(files) == 4
    assert load_run(files[0]).planner == "pahf"
