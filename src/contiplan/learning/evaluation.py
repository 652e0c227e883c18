"""Evaluating a model on fresh paths: predicted IV vs the grid's best (oracle) and IV1-IV3.

The paths come from the sampler's evaluation stream (:data:`~contiplan.learning.sampling.
EVALUATION_STREAM`), which never yields a training path whatever the seeds. For each path the
whole grid is run (the oracle is its best IV), then the predicted IV and the paper's fixed IV1,
IV2, IV3 (docs/conventions.md#scenarios) and PAHF's ``DEFAULT_IV`` (fallback). Ratios are per path,
``Error_path(IV) / Error_path(oracle)``, averaged over the paths where that IV completed; a run
that stops at a limit counts as a failure, reported separately (its error is infinite).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

import numpy as np

from contiplan.errors import InvalidInputError
from contiplan.learning.dataset import MAX_DATASET_PATHS, robot_from_dict
from contiplan.learning.network import IVModel, load_model
from contiplan.learning.sampling import EVALUATION_STREAM, sample_paths
from contiplan.learning.tracking import grid_errors
from contiplan.learning.training import ratio_stats
from contiplan.paths.path import Path
from contiplan.planners.pahf import DEFAULT_IV
from contiplan.scenarios import TABLE2_IVS


@dataclass(frozen=True)
class EvaluationReport:
    """Errors of each IV choice on the evaluation paths.

    Attributes:
        robot: Robot name.
        seed: Evaluation seed.
        c_path: Paths (k, 6) with an oracle (some grid IV completed them).
        errors: ``Error_path`` (k,) in mm by choice: ``"oracle"``, ``"predicted"``, ``"IV1"``,
            ``"IV2"``, ``"IV3"``, ``"default"``.
        skipped: Paths where no grid IV completed (left out).
    """

    robot: str
    seed: int
    c_path: np.ndarray
    errors: dict[str, np.ndarray]
    skipped: int

    def rows(self) -> list[dict[str, Any]]:
        """One row per IV choice: mean and worst ratio to the oracle, mean error, failures."""
        oracle = self.errors["oracle"]
        rows = []
        for name, values in self.errors.items():
            stats = ratio_stats(values, oracle)
            rows.append({
                "iv": name,
                "mean_ratio": stats["mean_ratio"],
                "worst_ratio": stats["worst_ratio"],
                "mean_error_mm": stats["mean_error_mm"],
                "failures": stats["failures"],
            })  # fmt: skip
        return rows

    def goal_met(self) -> bool:
        """Predicted within 10 % of the oracle on average and better than every fixed IV."""
        by_name = {row["iv"]: row for row in self.rows()}
        predicted = by_name["predicted"]
        fixed = [by_name[name] for name in TABLE2_IVS]
        return predicted["mean_ratio"] <= 1.10 and all(
            predicted["mean_ratio"] < row["mean_ratio"] and predicted["failures"] <= row["failures"]
            for row in fixed
        )

    def markdown(self) -> str:
        """The report as a Markdown table with a verdict line."""
        from contiplan.experiments.tables import markdown_table

        verdict = "met" if self.goal_met() else "NOT met"
        head = (
            f"{self.robot}: {len(self.c_path)} fresh paths (seed {self.seed}, "
            f"{self.skipped} without any completing IV left out); ratios to the grid oracle\n\n"
        )
        goal = "predicted within 10% of the oracle on average, better than IV1-IV3"
        return head + markdown_table(self.rows()) + f"\ngoal ({goal}): {verdict}\n"


def evaluate_model(
    model: str | os.PathLike | IVModel, n_paths: int, seed: int, progress: bool = False
) -> EvaluationReport:
    """Evaluate a model on ``n_paths`` fresh paths (see the module docstring)."""
    if isinstance(n_paths, bool) or int(n_paths) != n_paths or n_paths <= 0:
        raise InvalidInputError(f"the number of paths must be a positive integer, got {n_paths}")
    if n_paths > MAX_DATASET_PATHS:
        raise InvalidInputError(f"the number of paths must be at most {MAX_DATASET_PATHS}")
    if int(seed) != seed or seed < 0:
        raise InvalidInputError(f"the seed must be a non-negative integer, got {seed}")
    model = model if isinstance(model, IVModel) else load_model(model)
    robot = robot_from_dict(model.robot_signature)
    ivs = model.grid.ivs()
    params = sample_paths(robot, int(seed), np.arange(int(n_paths)), EVALUATION_STREAM)
    names = ["oracle", "predicted", *TABLE2_IVS, "default"]
    columns: dict[str, list[float]] = {name: [] for name in names}
    kept = []
    iterator = params
    if progress:
        from tqdm import tqdm

        iterator = tqdm(params, desc="evaluate", unit="path")
    for c_path in iterator:
        path = Path.from_pcc(robot, c_path, model.step_mm)
        grid = grid_errors(robot, path, ivs, int(model.metadata["samples_per_segment"]))
        if not np.isfinite(grid).any():
            continue
        kept.append(c_path)
        others = np.array([model.predict(c_path)[0], *TABLE2_IVS.values(), DEFAULT_IV])
        errors = grid_errors(robot, path, others)
        for name, value in zip(names, [grid.min(), *errors], strict=True):
            columns[name].append(float(value))
    return EvaluationReport(
        robot=str(model.robot_signature.get("name")),
        seed=int(seed),
        c_path=np.array(kept).reshape(-1, 6),
        errors={name: np.array(values) for name, values in columns.items()},
        skipped=int(n_paths) - len(kept),
    )
