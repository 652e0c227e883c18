"""Round trips of ``contiplan serve`` over loopback (goals: p99 <= 1 ms with pahf-refine, one
client at 1 kHz and ten at 100 Hz each).

A ``contiplan serve`` process is started for each planner (and ``--busy-poll-ms`` value).
Clients are processes (multiprocessing, spawn), so they share no interpreter lock with the
server. A client session has a REQ socket; it sends one ``step`` every 1/rate s for
``--duration`` s (Path3 of sim3 over and over, a ``reset`` after each pass, since no robot
follows a path for 60 s; resets are not timed) and times each round trip from just before the
send to just after the reply is read (requests are written before the clock starts, replies
decoded by msgspec after it stops, and no garbage is collected during the run). Every reply must
arrive (1 s timeout), be ``ok`` and carry its request's id and the next step number (none lost,
none out of order).

Rows: one client at ``--rate``; then ``--clients`` clients at ``--client-rate`` each, started at
once and, by default, staggered: client i's ticks are offset by i/(clients * rate) s, so the
server sees evenly spaced requests, as from controllers running on their own clocks (``--phase
together`` sends every client's request at the same instant instead: the worst case, where a
request waits for the others ahead of it). ``--control`` adds one client alone at
``--client-rate`` between them: on this machine a client that wakes every 10 ms finds its caches
and the idle CPUs cold, so its round trips are slower than at 1 kHz whatever the server does;
the ten clients compare with that row. The multi-client run is made with every client session a
process of its own, and again with all of them in one process (``--client-mode``: both by
default, ``processes`` or ``one-process``): that process sends each session's request at its
tick and takes the replies as they come (a ``select`` on the awaited sockets), so the server
sees the same requests at the same times from as many sockets, and what the ten client processes
themselves cost (ten interpreters waking every 10 ms on the server's cores) is told apart from
the server's share. There a request is timed from the later of its tick and the end of the
process's last wait, not from its send, so what the process did for other sessions meanwhile
never shortens a round trip (``from_tick`` counts those whose tick came while the process was
busy); the p99 of every send's lag after its tick says how punctual the clients were.
``--realtime-priority N`` runs the server (``serve --realtime-priority N``) and every client at
SCHED_FIFO priority N, as real-time controllers would run (root or CAP_SYS_NICE).
``--cpu-latency-us US`` runs the server with ``serve --cpu-latency-us US``, whose CPU latency
request holds every CPU of the machine, the clients' too, while it serves. ``--transport
ipc`` serves over a Unix socket instead of loopback TCP, as for a controller on the robot's own
computer. Multi-client rows pool every client's round trips; a second table gives each client's
own median and p99. The server's resident size is read from /proc after the first second and
at the end of the single-client run. CPU time a request (user and system, all threads, from
/proc and ``time.process_time``) is given for the server and for the clients together: unlike
round trips, it hardly depends on the load.

A first pair of rows per planner is the server's own work for a step request in this process,
without a socket, in CPU time (``time.thread_time``, which load on other cores does not
inflate): the whole request (decode, planner step, tip error, exact deviation, encode), and the
planner's step alone; ``--evict-mb MB`` adds the same pair with MB written before each request
(outside the timing), which evicts the caches as other work during an idle gap may. The load
average (``os.getloadavg``) is printed with every row: on a shared machine, figures measured
under load are upper bounds.

Run: ``make bench`` or ``.venv/bin/python benchmarks/bench_serve.py --duration 60``.
"""

from __future__ import annotations

import argparse
import gc
import json
import math
import multiprocessing
import os
import select
import subprocess
import sys
import tempfile
import time
from collections import deque

import msgspec
import numpy as np

GOAL_P99_S = 1e-3
GOAL_RSS_MB = 5.0
REPLY_TIMEOUT_MS = 1000


def _rss_mb(pid: int) -> float:
    with open(f"/proc/{pid}/status") as status:
        for line in status:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return float("nan")


def _cpu_s(pid: int) -> float:
    """User and system CPU time of process ``pid`` (all its threads) so far, s."""
    with open(f"/proc/{pid}/stat") as stat:
        fields = stat.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _load() -> str:
    return "/".join(f"{v:.2f}" for v in os.getloadavg())


class _Reply(msgspec.Struct):
    """What a client checks in a reply (msgspec skips the other members)."""

    ok: bool
    id: int | None = None
    step: int | None = None


_decode_reply = msgspec.json.Decoder(_Reply).decode
# A reset request without its id and closing brace (the id is the only part that changes).
_RESET = b'{"op": "reset", "id": '


def _step_requests(points: np.ndarray) -> list[bytes]:
    """A step request for each path point (m, 3), mm, as ``json.dumps`` writes the target,
    without its id and closing brace."""
    return [b'{"op": "step", "target": ' + json.dumps(p).encode() + b', "id": '
            for p in points.tolist()]  # fmt: skip


class _Session:
    """A client's session: a REQ socket, the request awaiting its reply, the checks of the
    replies and the round trips of its steps."""

    def __init__(self, zmq, context, endpoint: str, requests: list[bytes], period: float,
                 phase_s: float) -> None:  # fmt: skip
        self.zmq, self.context, self.endpoint = zmq, context, endpoint
        self.requests, self.period, self.phase_s = requests, period, phase_s
        self._connect()
        self.ident = self.expected_step = self.k = 0
        self.sent: float | None = None  # the clock at the send of the request awaiting a reply
        self.start: float | None = None  # when its round trip is timed from (None: a reset)
        self.owed: deque[float] = deque()  # ticks that came while a reply was awaited
        self.times: list[float] = []
        self.lags: list[float] = []  # each step's send after its tick, s
        self.counts = {"lost": 0, "disorder": 0, "errors": 0, "late": 0, "from_tick": 0}

    def _connect(self) -> None:
        zmq = self.zmq
        self.socket = self.context.socket(zmq.REQ)
        self.socket.setsockopt(zmq.LINGER, 0)
        self.socket.setsockopt(zmq.RCVTIMEO, REPLY_TIMEOUT_MS)
        self.socket.connect(self.endpoint)
        self.fd = self.socket.getsockopt(zmq.FD)

    def _send(self, request: bytes) -> float:
        self.ident += 1
        request += b"%d}" % self.ident
        self.sent = time.perf_counter()
        self.socket.send(request)
        return self.sent

    def reset(self) -> None:
        """Send a reset (its round trip is not timed: no robot follows a path for 60 s)."""
        self._send(_RESET)
        self.start = None

    def step(self, tick: float, since: float | None = None) -> None:
        """Send the next step request, for ``tick``; timed from ``since`` if given, else from
        the send."""
        sent = self._send(self.requests[self.k])
        lag = sent - tick
        self.lags.append(lag)
        self.counts["late"] += lag > self.period
        self.start = sent if since is None else since

    def receive(self, block: bool) -> bool:
        """Take the awaited reply (waiting for it up to REPLY_TIMEOUT_MS with ``block``);
        False when it has not come. After the last step of the path, a reset is sent; else
        the step a tick is owed, if any."""
        zmq = self.zmq
        if not block and not self.socket.get(zmq.EVENTS) & zmq.POLLIN:
            if time.perf_counter() - self.sent > REPLY_TIMEOUT_MS / 1000:
                self._lost()
                return True
            return False
        try:
            payload = self.socket.recv()
        except zmq.Again:
            self._lost()
            return True
        got = time.perf_counter()
        try:
            reply = _decode_reply(payload)
        except msgspec.DecodeError:
            reply = _Reply(ok=False, id=self.ident)
        self._took(reply, got)
        self._next()
        return True

    def _lost(self) -> None:
        self.counts["lost"] += 1
        self.socket.close(linger=0)
        self._connect()
        self._took(None, time.perf_counter())
        self._next()

    def _took(self, reply: _Reply | None, got: float) -> None:
        if reply is not None:
            self.counts["disorder"] += reply.id != self.ident
            self.counts["errors"] += not reply.ok
        self.sent = None
        if self.start is None:  # a reset's reply
            self.k = self.expected_step = 0
            return
        self.times.append(got - self.start)
        self.expected_step += 1
        self.k += 1
        if reply is not None and reply.ok and reply.step != self.expected_step:
            self.counts["disorder"] += 1

    def _next(self) -> None:
        if self.k == len(self.requests):
            self.reset()
        elif self.owed:  # it waited for its own reply, as any REQ client does: timed from now
            self.step(self.owed.popleft())


def _client(endpoint: str, requests: list[bytes], rate: float, duration: float,
            phases: list[float], realtime: int | None, ready, start_at,
            results) -> None:  # fmt: skip
    """A client process with one session (REQ socket) a phase: waits for the common start,
    then sends each session's step at every tick of its clock (1/rate s, offset by its phase)
    and takes each reply as it comes; puts its sessions' round trips and counts, and its CPU
    time, on ``results``. With ``realtime``, it runs at that SCHED_FIFO priority, its ZeroMQ I/O
    thread too, as a real-time controller would.

    A round trip is timed from just before the send to just after the reply is read. A
    session whose own reply is awaited at its tick sends when it comes (a REQ socket can do no
    other), timed from that send. In a process of several sessions, a step is timed from the
    later of its tick and the end of the process's last wait (sleep, receive or select), so
    what the process did for other sessions meanwhile (a reply taken, requests sent) never
    shortens its round trip (``from_tick`` counts the steps whose tick came while the process
    was busy); a sleep that ran past the tick is not counted, as in a process of its own. A
    process waits in one blocking receive when it awaits one reply and its next tick is that
    session's (always, with one session), else in ``select`` on the awaited sockets until the
    next tick."""
    if realtime is not None:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(realtime))
    import zmq

    context = zmq.Context()
    period = 1.0 / rate
    sessions = [_Session(zmq, context, endpoint, requests, period, p) for p in sorted(phases)]
    for session in sessions:  # makes the sessions before the clock starts
        session.reset()
        session.receive(block=True)
    ready.release()
    while start_at.value == 0.0:
        time.sleep(0.001)
    clock = time.perf_counter
    # start_at is wall-clock time (shared by the processes); ticks follow perf_counter.
    first = clock() + max(0.0, start_at.value - time.time())
    count, several = len(sessions), len(sessions) > 1
    ticks = count * math.ceil(duration * rate - 1e-9)
    # The loop's objects die young (no cycles): no collection pauses a round trip.
    gc.collect()
    gc.disable()
    cpu_start = time.process_time()
    j, woke = 0, first  # the next tick's index; when the last wait ended
    while True:
        now = clock()
        while j < ticks:  # the steps due
            rounds, i = divmod(j, count)
            tick = first + rounds * period + sessions[i].phase_s
            if tick > now:
                break
            session, j = sessions[i], j + 1
            if session.sent is not None:
                session.owed.append(tick)
            elif several:
                session.counts["from_tick"] += tick > woke  # it came while the process was busy
                session.step(tick, max(tick, woke))
                now = clock()
            else:
                session.step(tick)
                now = clock()
        awaited = [session for session in sessions if session.sent is not None]
        if not awaited and j == ticks:
            break
        if not awaited:
            time.sleep(max(0.0, tick - clock()))
        elif len(awaited) == 1 and (j == ticks or sessions[j % count] is awaited[0]):
            awaited[0].receive(block=True)
        elif not any([session.receive(block=False) for session in awaited]):
            until = tick if j < ticks else math.inf
            until = min(until, min(s.sent for s in awaited) + REPLY_TIMEOUT_MS / 1000)
            select.select([session.fd for session in awaited], [], [], max(0.0, until - clock()))
        woke = clock()
    cpu_s = time.process_time() - cpu_start
    gc.enable()
    for session in sessions:
        session.socket.close(linger=0)
    context.term()
    results.put([
        {"phase_s": s.phase_s, "times": np.array(s.times), "lags": np.array(s.lags),
         "cpu_s": cpu_s / count, **s.counts}
        for s in sessions
    ])  # fmt: skip


def _run_clients(
    endpoint: str, points: np.ndarray, rate: float, duration: float, clients: int,
    together: bool, server_pid: int, measure_rss: bool = False, realtime: int | None = None,
    one_process: bool = False,
) -> list[dict]:  # fmt: skip
    """``clients`` client sessions at ``rate`` each, a process each (or all in one process,
    with ``one_process``); their results by phase, the server's CPU time over the run (in the
    first result), and with ``measure_rss`` its resident size after the first second and at
    the end."""
    spawn = multiprocessing.get_context("spawn")
    ready, start_at, results = spawn.Semaphore(0), spawn.Value("d", 0.0), spawn.Queue()
    requests = _step_requests(points)
    offsets = [0.0 if together else i / (clients * rate) for i in range(clients)]
    groups = [offsets] if one_process else [[offset] for offset in offsets]
    shared = (realtime, ready, start_at, results)
    processes = [
        spawn.Process(target=_client, args=(endpoint, requests, rate, duration, group, *shared))
        for group in groups
    ]
    for process in processes:
        process.start()
    for _ in processes:
        if not ready.acquire(timeout=120):
            raise RuntimeError("a client process did not start")
    server_cpu_s = _cpu_s(server_pid)
    start_at.value = time.time() + 0.2
    rss = {}
    if measure_rss:
        time.sleep(1.2)
        rss["rss_start_mb"] = _rss_mb(server_pid)
    runs = [run for _ in processes for run in results.get(timeout=duration + 120)]
    rss["server_cpu_s"] = _cpu_s(server_pid) - server_cpu_s
    if measure_rss:
        rss["rss_end_mb"] = _rss_mb(server_pid)
    for process in processes:
        process.join(30)
    runs.sort(key=lambda run: run["phase_s"])
    runs[0].update(rss)
    return runs


def _stats(times: np.ndarray) -> dict:
    return {
        "steps": times.size,
        "median_us": float(np.median(times) * 1e6),
        "p99_us": float(np.percentile(times, 99) * 1e6),
        "max_us": float(times.max() * 1e6),
    }


def _row(planner: str, mode: str, runs: list[dict], load: str) -> dict:
    times = np.concatenate([r["times"] for r in runs])
    row = {"planner": planner, "clients x rate": mode, **_stats(times)}
    row.update(
        lost=sum(r["lost"] for r in runs),
        out_of_order=sum(r["disorder"] for r in runs),
        errors=sum(r["errors"] for r in runs),
        late_ticks=sum(r["late"] for r in runs),
        from_tick=sum(r.get("from_tick", 0) for r in runs),
        send_lag_p99_us="-",
        rss_growth_mb="-",
        server_cpu_us="-",
        client_cpu_us="-",
        p99_goal="met" if np.percentile(times, 99) <= GOAL_P99_S else "missed",
        load_1_5_15=load,
    )
    if "rss_start_mb" in runs[0]:
        row["rss_growth_mb"] = f"{runs[0]['rss_end_mb'] - runs[0]['rss_start_mb']:.2f}"
    if "lags" in runs[0]:  # how punctual the clients were: each step's send after its tick
        lags = np.concatenate([r["lags"] for r in runs])
        row["send_lag_p99_us"] = float(np.percentile(lags, 99) * 1e6)
    if "server_cpu_s" in runs[0]:  # per request; resets (one in 50 requests) included
        row["server_cpu_us"] = 1e6 * runs[0]["server_cpu_s"] / times.size
        row["client_cpu_us"] = 1e6 * sum(r["cpu_s"] for r in runs) / times.size
    return row


def _in_process(planner: str, points: np.ndarray, duration: float, evict_mb: float = 0.0
                ) -> list[dict]:  # fmt: skip
    """The server's CPU time for a step request (decode, session step, encode), no socket, and
    the planner's step alone; with ``evict_mb``, also after writing that many MB before each
    request (outside the timing; more than the last-level cache evicts it), as other work
    during an idle gap may."""
    from contiplan.serving.server import Server

    server = Server("sim3", planner, bind="tcp://127.0.0.1:*")
    server.respond(b"bench", b'{"op": "reset"}')
    planner_step = server.clients[b"bench"].session.planner.step
    clock = time.thread_time
    planner_times = []

    def timed_step(target):
        start = clock()
        result = planner_step(target)
        planner_times.append(clock() - start)
        return result

    server.clients[b"bench"].session.planner.step = timed_step
    requests = [json.dumps({"op": "step", "target": p.tolist(), "id": k}).encode()
                for k, p in enumerate(points)]  # fmt: skip
    rows, buffers = [], [None] + ([np.zeros(int(evict_mb * 2**20) // 8)] if evict_mb > 0 else [])
    for evict in buffers:
        times, errors = [], 0
        planner_times.clear()
        load = _load()
        deadline = time.perf_counter() + duration
        while time.perf_counter() < deadline:
            server.respond(b"bench", b'{"op": "reset"}')
            for request in requests:
                if evict is not None:
                    np.add(evict, 1.0, out=evict)
                start = clock()
                reply = server.respond(b"bench", request)
                times.append(clock() - start)
                errors += not reply.startswith(b'{"ok": true')
        load = f"{load} .. {_load()}"
        counts = {"lost": 0, "disorder": 0, "late": 0}
        whole = {**counts, "errors": errors, "times": np.array(times)}
        alone = {**counts, "errors": 0, "times": np.array(planner_times)}
        mode = "in process" + ("" if evict is None else f", {evict_mb:g} MB written before each")
        rows += [
            _row(planner, f"{mode}, CPU time: whole request", [whole], load),
            _row(planner, f"{mode}, CPU time: planner step", [alone], load),
        ]
    return rows


def _bind(transport: str) -> str:
    """The server's endpoint: loopback TCP on a free port, or a Unix socket of this process."""
    if transport == "tcp":
        return "tcp://127.0.0.1:*"
    return f"ipc://{tempfile.gettempdir()}/contiplan-bench-{os.getpid()}-{time.monotonic_ns()}"


# --client-mode: the multi-client runs, by whether their sessions share one process.
_CLIENT_MODES = {"processes": (False,), "one-process": (True,), "both": (False, True)}


def _served_rows(planner: str, busy_ms: str, points: np.ndarray, args) -> tuple[list, list]:
    """One client at ``args.rate``, then ``args.clients`` at once, against a served process;
    the rows, and the multi-client run's per-client rows."""
    realtime, latency = args.realtime_priority, args.cpu_latency_us
    process = subprocess.Popen(
        [sys.executable, "-m", "contiplan.cli", "serve", "--robot", "sim3", "--planner",
         planner, "--bind", _bind(args.transport), "--busy-poll-ms", busy_ms,
         *([] if realtime is None else ["--realtime-priority", str(realtime)]),
         *([] if latency is None else ["--cpu-latency-us", str(latency)])],
        stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    label = "" if float(busy_ms) == 0 else f", busy poll {busy_ms} ms"
    label += "" if args.transport == "tcp" else f", {args.transport}"
    label += "" if realtime is None else f", real-time {realtime}"
    label += "" if latency is None else f", CPU latency {latency} us"
    try:
        announced = process.stdout.readline().split()
        if len(announced) < 4:  # it refused to start, and said why on stderr
            raise SystemExit(f"bench_serve: the server did not start (exit {process.wait()})")
        endpoint = announced[3]
        load = _load()
        single = _run_clients(endpoint, points, args.rate, args.duration, 1, False, process.pid,
                              measure_rss=True, realtime=realtime)  # fmt: skip
        rows = [_row(planner, f"1 x {args.rate:g} Hz{label}", single, f"{load} .. {_load()}")]
        if args.control:
            # One client alone at the multi-client rate: what that rate costs by itself (a
            # process that wakes every 10 ms finds its caches and the idle CPUs cold).
            load = _load()
            alone = _run_clients(endpoint, points, args.client_rate, args.duration, 1, False,
                                 process.pid, realtime=realtime)  # fmt: skip
            mode = f"1 x {args.client_rate:g} Hz alone{label}"
            rows.append(_row(planner, mode, alone, f"{load} .. {_load()}"))
        per_client = []
        for one_process in _CLIENT_MODES[args.client_mode]:
            load = _load()
            runs = _run_clients(endpoint, points, args.client_rate, args.duration, args.clients,
                                args.phase == "together", process.pid, realtime=realtime,
                                one_process=one_process)  # fmt: skip
            mode = f"{args.clients} x {args.client_rate:g} Hz, {args.phase}"
            mode += (", one process" if one_process else "") + label
            rows.append(_row(planner, mode, runs, f"{load} .. {_load()}"))
            per_client += [
                {"planner": planner, "run": mode, "client": i, "phase_us": run["phase_s"] * 1e6,
                 **_stats(run["times"]), "lost": run["lost"], "out_of_order": run["disorder"],
                 "errors": run["errors"], "from_tick": run["from_tick"]}
                for i, run in enumerate(runs)
            ]  # fmt: skip
        return rows, per_client
    finally:
        process.terminate()
        process.wait(30)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=60.0, help="seconds a run (60)")
    parser.add_argument("--rate", type=float, default=1000.0, help="single client, Hz (1000)")
    parser.add_argument("--clients", type=int, default=10, help="clients at once (10)")
    parser.add_argument("--client-rate", type=float, default=100.0, help="each, Hz (100)")
    parser.add_argument(
        "--phase", choices=("staggered", "together"), default="staggered",
        help="clients' ticks evenly offset (default), or all at the same instant",
    )  # fmt: skip
    parser.add_argument(
        "--control", action="store_true",
        help="also one client alone at --client-rate (the rate's own cost, without the others)",
    )  # fmt: skip
    parser.add_argument(
        "--client-mode", choices=tuple(_CLIENT_MODES), default="both",
        help="the multi-client run's sessions each in a process of its own, all in one "
        "process, or both runs (default)",
    )  # fmt: skip
    parser.add_argument(
        "--evict-mb", type=float, default=0.0, metavar="MB",
        help="also the in-process rows with MB written before each request (e.g. 64, twice the "
        "last-level cache here): what a request costs with its caches cold (default: off)",
    )  # fmt: skip
    parser.add_argument(
        "--transport", choices=("tcp", "ipc"), default="tcp",
        help="loopback TCP (default) or a Unix socket (ipc://), for a controller on this machine",
    )  # fmt: skip
    parser.add_argument("--planners", default="pahf,pahf-refine", help="comma-separated")
    parser.add_argument(
        "--busy-poll-ms", default="0", help="server --busy-poll-ms values, comma-separated (0)"
    )
    parser.add_argument(
        "--realtime-priority", type=int, metavar="N",
        help="run the server (serve --realtime-priority N) and the clients at SCHED_FIFO "
        "priority N (root or CAP_SYS_NICE)",
    )  # fmt: skip
    parser.add_argument(
        "--cpu-latency-us", type=int, metavar="US",
        help="run the server with serve --cpu-latency-us US (Linux CPU latency QoS, held "
        "machine-wide while it serves, so for the clients too; root)",
    )  # fmt: skip
    args = parser.parse_args(argv)

    from contiplan.experiments.tables import markdown_table
    from contiplan.kinematics.robot import BUILTIN_ROBOTS
    from contiplan.paths.path import Path
    from contiplan.scenarios import SIM3_PATHS

    points = Path.from_pcc(BUILTIN_ROBOTS["sim3"], SIM3_PATHS["Path3"], 2.0).points
    load_before = _load()
    rows, per_client = [], []
    for planner in args.planners.split(","):
        rows += _in_process(planner, points, min(args.duration, 10.0), args.evict_mb)
        for busy_ms in args.busy_poll_ms.split(","):
            served, clients = _served_rows(planner, busy_ms, points, args)
            rows += served
            per_client += clients
    print(
        f"contiplan serve on loopback, sim3 Path3 repeated, {args.duration:g} s a run, "
        f"{os.cpu_count()} CPUs (clients and server on one machine); "
        f"load average (1/5/15 min) {load_before} before, {_load()} after\n"
    )
    print(markdown_table(rows, digits=1))
    print("Each client of the multi-client runs:\n")
    print(markdown_table(per_client, digits=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
