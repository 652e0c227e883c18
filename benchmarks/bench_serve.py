"""Round trips of ``contiplan serve`` over loopback (goal: p99 <= 1 ms with pahf-refine at 1 kHz).

A ``contiplan serve`` process is started for each planner; a REQ client then sends one ``step``
every 1/rate s for ``--duration`` s (Path3 of sim3 over and over, a ``reset`` after each pass,
since no robot follows a path for 60 s; resets are not timed) and times each reply. Every reply
must arrive (1 s timeout), be ``ok`` and carry its request's id (none lost, none out of
order). The server's resident size is read from /proc after the first second and at the end.
Then ten clients (threads, each its own socket) step at 100 Hz each at once. A first row per
planner times the server's own work for a step request, in this process without a socket
(at most 10 s of back-to-back requests). Run: ``make bench``
or ``.venv/bin/python benchmarks/bench_serve.py --duration 60``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import threading
import time

import numpy as np

from contiplan.experiments.tables import markdown_table
from contiplan.kinematics.robot import BUILTIN_ROBOTS
from contiplan.paths.path import Path
from contiplan.scenarios import SIM3_PATHS

GOAL_P99_S = 1e-3
GOAL_RSS_MB = 5.0


def _rss_mb(pid: int) -> float:
    with open(f"/proc/{pid}/status") as status:
        for line in status:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return float("nan")


def _drive(zmq, endpoint: str, points: np.ndarray, rate: float, duration: float, out: dict,
           rss_probe=None) -> None:  # fmt: skip
    """One client: a step every 1/rate s for duration s; fills ``out``."""
    socket = zmq.Context.instance().socket(zmq.REQ)
    socket.setsockopt(zmq.LINGER, 0)
    socket.connect(endpoint)
    times, lost, disorder, errors, late = [], 0, 0, 0, 0
    ident = 0

    def ask(request: dict) -> dict | None:
        nonlocal ident, lost, disorder, errors, socket
        ident += 1
        socket.send(json.dumps({**request, "id": ident}).encode())
        if not socket.poll(1000):
            lost += 1
            socket.close(linger=0)
            socket = zmq.Context.instance().socket(zmq.REQ)
            socket.setsockopt(zmq.LINGER, 0)
            socket.connect(endpoint)
            return None
        reply = json.loads(socket.recv())
        disorder += reply.get("id") != ident
        errors += not reply.get("ok")
        return reply

    ask({"op": "reset"})
    period = 1.0 / rate
    clock = time.perf_counter
    start = clock()
    deadline, tick, k = start + duration, start, 0
    probed = rss_probe is None
    while True:
        now = clock()
        if now >= deadline:
            break
        if not probed and now - start > 1.0:
            out["rss_start_mb"] = rss_probe()
            probed = True
        if k == len(points):
            ask({"op": "reset"})
            k = 0
        if tick > now:
            time.sleep(tick - now)
        elif now - tick > period:
            late += 1
        sent = clock()
        ask({"op": "step", "target": points[k].tolist()})
        times.append(clock() - sent)
        k += 1
        tick += period
    if rss_probe is not None:
        out["rss_end_mb"] = rss_probe()
    socket.close(linger=0)
    out.update(times=np.array(times), lost=lost, disorder=disorder, errors=errors, late=late)


def _row(planner: str, mode: str, runs: list[dict], duration: float) -> dict:
    times = np.concatenate([r["times"] for r in runs])
    row = {
        "planner": planner,
        "clients x rate": mode,
        "steps": times.size,
        "median_us": float(np.median(times) * 1e6),
        "p99_us": float(np.percentile(times, 99) * 1e6),
        "max_us": float(times.max() * 1e6),
        "lost": sum(r["lost"] for r in runs),
        "out_of_order": sum(r["disorder"] for r in runs),
        "errors": sum(r["errors"] for r in runs),
        "late_ticks": sum(r["late"] for r in runs),
        "rss_growth_mb": "-",
        "p99_goal": "met" if np.percentile(times, 99) <= GOAL_P99_S else "missed",
    }
    if "rss_start_mb" in runs[0]:
        row["rss_growth_mb"] = f"{runs[0]['rss_end_mb'] - runs[0]['rss_start_mb']:.2f}"
    return row


def _in_process(planner: str, points: np.ndarray, duration: float) -> dict:
    """The server's own time for a step request (decode, session step, encode), no socket."""
    from contiplan.serving.protocol import encode_reply
    from contiplan.serving.server import Server

    server = Server("sim3", planner, bind="tcp://127.0.0.1:*")
    requests = [json.dumps({"op": "step", "target": p.tolist()}).encode() for p in points]
    times, errors = [], 0
    clock = time.perf_counter
    deadline = clock() + duration
    while clock() < deadline:
        server.handle(b"bench", b'{"op": "reset"}')
        for request in requests:
            start = clock()
            reply = server.handle(b"bench", request)
            encode_reply(reply)
            times.append(clock() - start)
            errors += not reply["ok"]
    return {"times": np.array(times), "lost": 0, "disorder": 0, "errors": errors, "late": 0}


def _served_rows(zmq: object, planner: str, busy_ms: str, points: np.ndarray, args) -> list:
    """One client at ``args.rate``, then ``args.clients`` at once, against a served process."""
    process = subprocess.Popen(
        [sys.executable, "-m", "contiplan.cli", "serve", "--robot", "sim3", "--planner",
         planner, "--bind", "tcp://127.0.0.1:*", "--busy-poll-ms", busy_ms],
        stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    label = "" if float(busy_ms) == 0 else f", busy poll {busy_ms} ms"
    try:
        endpoint = process.stdout.readline().split()[3]
        single: dict = {}
        _drive(zmq, endpoint, points, args.rate, args.duration, single,
               rss_probe=lambda pid=process.pid: _rss_mb(pid))  # fmt: skip
        rows = [_row(planner, f"1 x {args.rate:g} Hz{label}", [single], args.duration)]
        runs = [{} for _ in range(args.clients)]
        threads = [
            threading.Thread(
                target=_drive, args=(zmq, endpoint, points, args.client_rate, args.duration, run)
            )
            for run in runs
        ]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join()
        mode = f"{args.clients} x {args.client_rate:g} Hz{label}"
        rows.append(_row(planner, mode, runs, args.duration))
        return rows
    finally:
        process.terminate()
        process.wait(30)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=60.0, help="seconds a run (60)")
    parser.add_argument("--rate", type=float, default=1000.0, help="single client, Hz (1000)")
    parser.add_argument("--clients", type=int, default=10, help="clients at once (10)")
    parser.add_argument("--client-rate", type=float, default=100.0, help="each, Hz (100)")
    parser.add_argument("--planners", default="pahf,pahf-refine", help="comma-separated")
    parser.add_argument(
        "--busy-poll-ms", default="0", help="server --busy-poll-ms values, comma-separated (0)"
    )
    args = parser.parse_args(argv)
    import zmq

    robot = BUILTIN_ROBOTS["sim3"]
    points = Path.from_pcc(robot, SIM3_PATHS["Path3"], 2.0).points
    rows = []
    for planner in args.planners.split(","):
        rows.append(_row(planner, "in process, no socket",
                         [_in_process(planner, points, min(args.duration, 10.0))],
                         args.duration))  # fmt: skip
        for busy_ms in args.busy_poll_ms.split(","):
            rows += _served_rows(zmq, planner, busy_ms, points, args)
    print(
        f"contiplan serve on loopback, sim3 Path3 repeated, {args.duration:g} s a run, "
        f"{os.cpu_count()} CPUs (client and server on one machine)\n"
    )
    print(markdown_table(rows, digits=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
