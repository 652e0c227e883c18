"""The client of ``benchmarks/bench_serve.py``: its sessions' steps, resets and reply checks,
several sessions in one process, against the server and against servers that misbehave."""

from __future__ import annotations

import importlib.util
import json
import math
import queue
import threading
import time
import types
from pathlib import Path as FilePath

import pytest

zmq = pytest.importorskip("zmq", reason="pyzmq is not installed")
pytest.importorskip("msgspec", reason="msgspec is not installed")

from contiplan.kinematics.robot import BUILTIN_ROBOTS  # noqa: E402
from contiplan.paths.path import Path  # noqa: E402
from contiplan.scenarios import SIM3_PATHS  # noqa: E402
from contiplan.serving import Server  # noqa: E402
from contiplan.serving.server import serve_in_thread  # noqa: E402

BENCH = FilePath(__file__).parents[2] / "benchmarks" / "bench_serve.py"
POINTS = Path.from_pcc(BUILTIN_ROBOTS["sim3"], SIM3_PATHS["Path3"], 2.0).points[:25]


@pytest.fixture(scope="module")
def bench():
    spec = importlib.util.spec_from_file_location("bench_serve", BENCH)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _drive(bench, endpoint: str, phases: list[float], rate: float, duration: float) -> list:
    """The bench client's sessions' results, run in this process."""
    results = queue.Queue()
    start_at = types.SimpleNamespace(value=time.time() + 0.05)
    requests = bench._step_requests(POINTS)
    bench._client(endpoint, requests, rate, duration, phases, None, threading.Semaphore(0),
                  start_at, results)  # fmt: skip
    return results.get(timeout=1)


@pytest.mark.parametrize("transport", ["tcp", "ipc"])
def test_sessions_in_one_process_take_every_step(bench, transport):
    bind = bench._bind(transport)
    assert bind.startswith(f"{transport}://")
    server = Server("sim3", "pahf", bind=bind)
    thread = serve_in_thread(server)
    try:
        rate, duration = 100.0, 0.6
        runs = _drive(bench, server.endpoint, [0.0, 0.003, 0.006], rate, duration)
        sessions = [client.session for client in server.clients.values()]
    finally:
        server.stop()
        thread.join(10)
    steps = math.ceil(rate * duration)  # 60: two passes of the 25 points, then 10
    assert [run["phase_s"] for run in runs] == [0.0, 0.003, 0.006]
    for run in runs:
        assert (run["lost"], run["disorder"], run["errors"]) == (0, 0, 0)
        assert run["times"].size == run["lags"].size == steps
        assert run["times"].min() > 0
    # the server's own count: each session was reset after each pass, then took the rest
    assert sorted(session.steps for session in sessions) == [steps % len(POINTS)] * 3


def _fake_server(answer) -> tuple[str, threading.Event, threading.Thread]:
    """A ROUTER that answers each request ``answer(request, count)`` (None: no answer)."""
    context = zmq.Context.instance()
    socket = context.socket(zmq.ROUTER)
    socket.setsockopt(zmq.LINGER, 0)
    socket.bind("tcp://127.0.0.1:*")
    endpoint = socket.getsockopt_string(zmq.LAST_ENDPOINT)
    stop = threading.Event()

    def run() -> None:
        count = 0
        while not stop.is_set():
            if not socket.poll(50):
                continue
            identity, empty, payload = socket.recv_multipart()
            count += 1
            reply = answer(json.loads(payload), count)
            if reply is not None:
                socket.send_multipart([identity, empty, json.dumps(reply).encode()])
        socket.close(linger=0)

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    return endpoint, stop, thread


@pytest.mark.parametrize("phases", [[0.0], [0.0, 0.005]])
def test_wrong_replies_are_counted(bench, phases):
    # every third step answered with another request's id, every third refused, the rest right
    sent = {"wrong_id": 0, "refused": 0}

    def answer(request, count):
        if request["op"] == "reset":
            return {"ok": True, "id": request["id"], "step": 0}
        # the id is the session's request count: one reset, then its steps (a reset in 25)
        fault = ("right", "wrong_id", "refused")[count % 3]
        if fault != "right":
            sent[fault] += 1
        ident = request["id"] + (fault == "wrong_id")
        return {"ok": fault != "refused", "id": ident, "step": (request["id"] - 1) % 26}

    endpoint, stop, thread = _fake_server(answer)
    try:
        runs = _drive(bench, endpoint, phases, 100.0, 0.3)
    finally:
        stop.set()
        thread.join(10)
    assert [run["times"].size for run in runs] == [30] * len(phases)
    assert sum(run["disorder"] for run in runs) == sent["wrong_id"] > 0
    assert sum(run["errors"] for run in runs) == sent["refused"] > 0
    assert sum(run["lost"] for run in runs) == 0


def test_a_lost_reply_is_counted_and_the_session_goes_on(bench):
    # the fifth request (a step) gets no reply: lost after the 1 s timeout, the others served
    def answer(request, count):
        return None if count == 5 else {"ok": True, "id": request["id"], "step": 1}

    endpoint, stop, thread = _fake_server(answer)
    try:
        runs = _drive(bench, endpoint, [0.0, 0.005], 100.0, 0.2)
    finally:
        stop.set()
        thread.join(10)
    assert [run["lost"] for run in runs] == [1, 0] or [run["lost"] for run in runs] == [0, 1]
    lost = next(run for run in runs if run["lost"])
    assert lost["times"].max() >= bench.REPLY_TIMEOUT_MS / 1000
    assert all(run["errors"] == 0 and run["times"].size == 20 for run in runs)
