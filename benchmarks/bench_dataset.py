"""Dataset throughput: head-following steps per second with 1 and 2 workers (and Dask).

Generates the same small sim3 dataset (default grid, 1119 IVs) serially (what
``contiplan dataset --workers 1`` runs), with two local processes and on a two-worker local Dask
cluster, and prints steps/s for each (a step: one path point of one IV's PAHF run, metric
included, counted as the dataset does: points x IVs), the ratio to the serial run, and the
median of a few repeats of the serial kernel on one path. Goal: at least 1,000,000 steps/s on
one process.

``--compare SRC`` also runs the serial measurement with another source tree first on the path
(e.g. a ``git worktree`` of an older commit: ``--compare /tmp/old/src``), alternating with this
one ``--repeats`` times, and prints both medians and their ratio: on a loaded machine only such
side-by-side ratios mean much (``--cpu-time`` times them by the process's CPU time, which
other processes' load disturbs less than the wall clock).

Run: ``.venv/bin/python benchmarks/bench_dataset.py [N_PATHS] [--compare SRC] [--repeats R]
[--cpu-time]`` (default 48 paths).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from contiplan.kinematics.robot import BUILTIN_ROBOTS
from contiplan.learning.dataset import generate_dataset, load_dataset
from contiplan.learning.grid import IVGrid
from contiplan.learning.tracking import grid_errors
from contiplan.paths.path import Path as TipPath
from contiplan.scenarios import SIM3_PATHS

GOAL_STEPS_PER_S = 1_000_000


def _timed(
    folder: Path, name: str, n_paths: int, clock=time.perf_counter, **options
) -> tuple[float, int]:
    robot = BUILTIN_ROBOTS["sim3"]
    start = clock()
    out = generate_dataset(robot, n_paths, 0, folder / f"{name}.npz", chunk_paths=4, **options)
    elapsed = clock() - start
    data = load_dataset(out)
    return elapsed, int(data.steps.sum()) * len(data.ivs)


def _serial_rate(n_paths: int, cpu_time: bool) -> float:
    """Steps/s of one serial dataset run (the JIT cache warmed by a first small run)."""
    clock = time.process_time if cpu_time else time.perf_counter
    with tempfile.TemporaryDirectory() as tmp:
        _timed(Path(tmp), "warm", 1)
        elapsed, steps = _timed(Path(tmp), "serial", n_paths, clock)
    return steps / elapsed


def _compare(n_paths: int, other_src: str, repeats: int, cpu_time: bool) -> None:
    """Serial steps/s of this tree and of ``other_src``, alternated, as medians and a ratio."""
    here = str(Path(__file__).resolve().parents[1] / "src")
    rates: dict[str, list[float]] = {here: [], other_src: []}
    for _ in range(repeats):
        for src in rates:
            env = {**os.environ, "PYTHONPATH": src}
            command = [sys.executable, __file__, str(n_paths), "--serial-only"]
            command += ["--cpu-time"] if cpu_time else []
            output = subprocess.run(command, env=env, capture_output=True, text=True, check=True)
            rates[src].append(float(output.stdout.split()[-1]))
    medians = {src: float(np.median(values)) for src, values in rates.items()}
    clock = "CPU time" if cpu_time else "wall time"
    print(f"\nserial, {n_paths} paths, {repeats} alternated runs each, median steps/s of {clock}:")
    for src, values in rates.items():
        runs = ", ".join(f"{v:,.0f}" for v in values)
        print(f"  {src}: {medians[src]:,.0f}  ({runs})")
    print(f"  ratio this / other: {medians[here] / medians[other_src]:.2f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("n_paths", nargs="?", type=int, default=48)
    parser.add_argument("--compare", metavar="SRC", help="another source tree to compare with")
    parser.add_argument("--repeats", type=int, default=3, help="alternated runs for --compare")
    parser.add_argument(
        "--cpu-time", action="store_true", help="--compare by process CPU time (a loaded machine)"
    )
    parser.add_argument("--serial-only", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.serial_only:
        print(f"{_serial_rate(args.n_paths, args.cpu_time):.1f}")
        return
    n_paths = args.n_paths
    robot = BUILTIN_ROBOTS["sim3"]
    ivs = IVGrid.for_robot(robot).ivs()
    path = TipPath.from_pcc(robot, SIM3_PATHS["Path3"])
    grid_errors(robot, path, ivs[:2])  # JIT warm-up
    repeats = []
    for _ in range(5):
        start = time.perf_counter()
        grid_errors(robot, path, ivs)
        repeats.append(time.perf_counter() - start)
    kernel = len(path) * len(ivs) / float(np.median(repeats))
    print(
        f"kernel: Path3 x {len(ivs)} IVs, median {np.median(repeats):.3f} s, "
        f"{kernel:,.0f} steps/s (metric included)"
    )
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        rows.append(("1 process", *_timed(folder, "serial", n_paths)))
        rows.append(("2 processes", *_timed(folder, "processes", n_paths, workers=2)))
        try:
            from distributed import LocalCluster

            with LocalCluster(
                host="127.0.0.1",
                n_workers=2,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
            ) as cluster:
                address = cluster.scheduler_address
                rows.append(
                    ("dask, 2 workers", *_timed(folder, "dask", n_paths, scheduler=address))
                )
        except ImportError:
            print("dask/distributed not installed: skipping the cluster run")
    serial = rows[0][2] / rows[0][1]
    print(f"\n{n_paths} sim3 paths x {len(ivs)} IVs (start-up of workers included):")
    print("| run | wall s | steps/s | vs 1 process |\n|---|---|---|---|")
    for name, elapsed, steps in rows:
        rate = steps / elapsed
        print(f"| {name} | {elapsed:.1f} | {rate:,.0f} | {rate / serial:.2f} |")
    verdict = "met" if serial >= GOAL_STEPS_PER_S else "NOT met"
    print(f"\ngoal: one process >= {GOAL_STEPS_PER_S:,} steps/s: {verdict} ({serial:,.0f})")
    if args.compare:
        _compare(n_paths, args.compare, args.repeats, args.cpu_time)


if __name__ == "__main__":
    main()
