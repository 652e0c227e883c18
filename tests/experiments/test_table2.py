"""Table 2's reproduction: our IV1-IV3 and predicted errors next to the paper's figures."""

from __future__ import annotations

import csv

import pytest

from contiplan.experiments.registry import reproduce
from contiplan.scenarios import PAPER_TABLE2


def test_table2_reproduces_with_paper_columns(tmp_path):
    """table2.md/csv: Paths 1-3, the IV1 reference figures, the oracle below IV1, paper numbers."""
    text = reproduce("table2", tmp_path)
    assert "Table 2" in text and (tmp_path / "table2.md").read_text().startswith("Table 2")
    rows = list(csv.DictReader((tmp_path / "table2.csv").open()))
    assert [r["path"] for r in rows] == ["Path1", "Path2", "Path3"]
    for row, iv1 in zip(rows, (11.79, 11.48, 15.16), strict=True):
        assert float(row["IV1"]) == pytest.approx(iv1, abs=0.01)  # conventions.md#reference-figures
        assert float(row["oracle"]) <= float(row["IV1"])  # IV1 = [0, 0, 0] is a grid IV
        assert row["IVpre_source"] == "model:sim3.ivmodel.npz"
        for label, value in PAPER_TABLE2[row["path"]].items():
            assert float(row[f"paper_{label}"]) == value
