"""Calibration of the shared three-segment, nine-tendon robot: fit time and tip errors.

Fits the quasi-static model to ``train.csv`` (default groups), evaluates it on ``val.csv``
(never fitted), and refits with each parameter group toggled (the ablation). Prints the fit
time (median of ``REPEATS`` fits), the machine's load, train and validation tip RMSE (plain and
with the mean offset removed), per-pattern validation errors and the ablation. The recordings
ship in ``examples/data/tdcr-recordings`` (MIT, from the Continuum Robotics Lab); the script
skips with a message when they are absent.
Run: ``make bench`` or ``.venv/bin/python benchmarks/bench_calibration.py``.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numpy as np

from contiplan.actuators import ActuatorMap
from contiplan.calibration import calibrate, fit_model, read_recording, tip_errors
from contiplan.calibration.model import TendonModel
from contiplan.experiments.tables import markdown_table
from contiplan.kinematics.robot import robot_from_toml

REPEATS = 3
DATA = Path(__file__).resolve().parents[1] / "examples" / "data" / "tdcr-recordings"


def main() -> None:
    if not (DATA / "train.csv").exists():
        print(f"bench_calibration: skipped, no recordings in {DATA}")
        return
    robot = robot_from_toml(DATA / "robot-nominal.toml")
    names = ActuatorMap.from_robot(robot).names
    train = read_recording(DATA / "train.csv", names)
    val = read_recording(DATA / "val.csv", names)
    start = TendonModel.from_robot(robot)
    fit_model(start, train)  # warm-up: numba compilation
    seconds = []
    for _ in range(REPEATS):
        began = time.perf_counter()
        fit = fit_model(start, train)
        seconds.append(time.perf_counter() - began)
    load = os.getloadavg()
    began = time.perf_counter()
    result = calibrate(robot, train, validation=val)
    with_ablation = time.perf_counter() - began
    on_train = tip_errors(fit.model.predict(train.positions).tips, train)
    on_val = tip_errors(fit.model.predict(val.positions).tips, val)
    print(f"calibration of {robot.name}: {len(fit.values)} parameters, {on_train.rows} rows")
    print(
        f"fit {np.median(seconds):.1f} s (median of {REPEATS}; {fit.evaluations} evaluations), "
        f"with the ablation's {len(result.ablation) - 1} refits {with_ablation:.0f} s; "
        f"{os.cpu_count()} CPUs, load average {load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f}\n"
    )
    print(
        markdown_table(
            [
                {
                    "recording": name,
                    "rows": e.rows,
                    "rmse_mm": e.rmse_mm,
                    "rmse_without_mean_offset_mm": e.centered_rmse_mm,
                    "max_mm": e.max_mm,
                }
                for name, e in (("train", on_train), ("val", on_val))
            ]
        )
    )
    print()
    print(
        markdown_table(
            [
                {"val pattern": label, "rows": rows, "rmse_mm": rmse, "without_offset_mm": c}
                for label, (rows, rmse, c) in on_val.per_label.items()
            ]
        )
    )
    print()
    chosen = result.ablation[0].validation_centered_mm
    print(
        markdown_table(
            [
                {
                    "model": row.change,
                    "train_without_offset_mm": row.train_centered_mm,
                    "val_without_offset_mm": row.validation_centered_mm,
                    "val_change_mm": row.validation_centered_mm - chosen,
                    "fit_s": row.seconds,
                }
                for row in result.ablation
            ]
        )
    )
    sys.stdout.flush()


if __name__ == "__main__":
    main()
