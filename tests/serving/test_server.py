"""``contiplan serve`` over its socket: the protocol, bad input, timeouts, signals, CURVE."""

from __future__ import annotations

import json
import os
import signal
import socket
import stat
import struct
import subprocess
import sys
import time

import numpy as np
import pytest

zmq = pytest.importorskip("zmq", reason="pyzmq is not installed")

from contiplan.errors import InvalidInputError, ServingError  # noqa: E402
from contiplan.io import read_result  # noqa: E402
from contiplan.kinematics.robot import BUILTIN_ROBOTS  # noqa: E402
from contiplan.paths.path import Path  # noqa: E402
from contiplan.planners.registry import make_planner  # noqa: E402
from contiplan.scenarios import SIM3_PATHS  # noqa: E402
from contiplan.serving import (  # noqa: E402
    Client,
    CurveKeys,
    Server,
    Session,
    latency,
)
from contiplan.serving.latency import realtime  # noqa: E402
from contiplan.serving.protocol import MAX_TARGETS_PER_REQUEST  # noqa: E402
from contiplan.serving.server import (  # noqa: E402
    check_bind,
    is_loopback_endpoint,
    serve_in_thread,
)

LOCAL = "tcp://127.0.0.1:*"


def _start(**options):
    server = Server("sim3", options.pop("planner", "pahf"), bind=options.pop("bind", LOCAL),
                    **options)  # fmt: skip
    thread = serve_in_thread(server)
    return server, thread


@pytest.fixture
def server():
    server, thread = _start()
    yield server
    server.stop()
    thread.join(10)


def _req(endpoint: str):
    socket = zmq.Context.instance().socket(zmq.REQ)
    socket.setsockopt(zmq.LINGER, 0)
    socket.connect(endpoint)
    return socket


def _respond(server, payload: bytes) -> dict:
    """``server``'s reply to one request of client ``a``, without a socket."""
    return json.loads(server.respond(b"a", payload))


def _ask(socket, payload: bytes, timeout_ms: int = 5000) -> dict:
    socket.send(payload)
    assert socket.poll(timeout_ms), f"no reply to {payload[:60]!r}"
    return json.loads(socket.recv())


@pytest.mark.parametrize("planner, busy_poll_s", [("pahf", 0.0), ("pahf-refine", 0.0),
                                                  ("pahf", 0.002)])  # fmt: skip
def test_a_socket_session_gives_the_offline_track(planner, busy_poll_s):
    """Path3 through the socket (step by step, then step_many after a reset) gives exactly the
    configurations of an offline ``track`` of the same points (JSON floats round-trip), with
    the server sleeping in its poll or busy-polling after each request."""
    server, thread = _start(planner=planner, busy_poll_s=busy_poll_s)
    try:
        robot = server._session_options["robot"]
        path = Path.from_pcc(robot, SIM3_PATHS["Path3"], 2.0)
        offline = make_planner(planner, robot).track(path)
        with Client(server.endpoint) as client:
            start = client.reset()["config"]
            replies = [client.step(point) for point in path.points]
            assert np.array_equal(np.array([start] + [r["config"] for r in replies]),
                                  offline.configs)  # fmt: skip
            assert [r["step"] for r in replies] == list(range(1, len(path) + 1))
            assert {r["outcome"] for r in replies} == {"ok"}
            np.testing.assert_allclose([r["deviation_mm"] for r in replies],
                                       offline.deviation_mm, atol=1e-12)  # fmt: skip
            client.reset()
            many = client.step_many(path.points)
            assert np.array_equal(np.array([start] + [r["config"] for r in many]),
                                  offline.configs)  # fmt: skip
            assert client.state()["step"] == len(path)
    finally:
        server.stop()
        thread.join(10)


def test_reset_with_a_config_and_resampled_step_many_over_the_socket():
    """``reset`` with a configuration starts there (the track laid from its body), as an
    offline ``track`` from it; ``step_many`` with ``resample`` is a session's ``follow``."""
    server, thread = _start(planner="pahf-refine")
    try:
        robot = server._session_options["robot"]
        path = Path.from_pcc(robot, SIM3_PATHS["Path3"], 2.0)
        start = make_planner("pahf-refine", robot).track(path).configs[10]
        rest = Path(path.points[10:], path.points[9], path.step_mm, "Path3 from step 10")
        offline = make_planner("pahf-refine", robot).track(rest, config=start)
        polyline = [[0.0, 0.0, 170.0], [0.0, 7.0, 180.0], [3.0, 9.0, 185.5]]
        followed = Session(robot, "pahf-refine").follow(polyline)
        with Client(server.endpoint) as client:
            assert client.reset(start)["config"] == start.tolist()
            configs = [start.tolist()] + [s["config"] for s in client.step_many(rest.points)]
            assert np.array_equal(configs, offline.configs)
            client.reset()
            steps = client.step_many(polyline, resample=True)
            assert len(steps) == len(followed) > len(polyline)
            assert np.array_equal([s["config"] for s in steps], [s.config for s in followed])
    finally:
        server.stop()
        thread.join(10)


def test_bad_requests_get_one_line_errors_and_the_session_survives(server):
    """Malformed JSON, unknown ops and fields, NaN/inf, booleans, wrong lengths: each is
    answered by {"ok": false, "error": one line}; nothing is stepped; then a step works."""
    socket = _req(server.endpoint)
    bad = [
        b"{", b"", b"[1, 2]", b'"step"', b"\xff\xfe\x00", b'{"op": 3}', b'{"target": [0, 0, 1]}',
        b'{"op": "fly"}', b'{"op": "step"}', b'{"op": "step", "taget": [0, 0, 171]}',
        b'{"op": "step", "target": [NaN, 0, 171]}', b'{"op": "step", "target": [0, Infinity, 171]}',
        b'{"op": "step", "target": [0, 0, 1e999]}', b'{"op": "step", "target": [0, 0]}',
        b'{"op": "step", "target": [0, 0, 1' + b"0" * 400 + b"]}",
        b'{"op": "reset", "config": [1' + b"0" * 400 + b', 60, 60, 0, 0, 0, 0, 0, 0]}',
        b'{"op": "reset", "config": ["a", 60, 60, 0, 0, 0, 0, 0, 0]}',
        b'{"op": "reset", "config": [[50], 60, 60, 0, 0, 0, 0, 0, 0]}',
        b'{"op": "reset", "config": {"L": 1}}', b'{"op": "reset", "config": 5}',
        b'{"op": "step", "target": [0, 0, 171, 1]}', b'{"op": "step", "target": [true, 0, 171]}',
        b'{"op": "step", "target": "0,0,171"}', b'{"op": "step_many", "targets": []}',
        b'{"op": "step_many", "targets": [[0, 0, 171], [0, 0]]}',
        b'{"op": "step_many", "targets": [[0, 0, 171]], "resample": 1}',
        b'{"op": "reset", "config": [1, 2, 3]}',
        b'{"op": "reset", "config": [50, 60, 60, 0, 0, 0, 0, 0, -1]}',
        b'{"op": "record"}', b'{"op": "record", "out": 7}', b'{"op": "state", "id": [1]}',
        b'{"op": "step", "target": [0, 0, 171]' + b"]" * 100_000, b"[" * 100_000,
    ]  # fmt: skip
    for payload in bad:
        reply = _ask(socket, payload)
        assert reply["ok"] is False and isinstance(reply["error"], str), payload
        assert "\n" not in reply["error"] and reply["error"], payload
        assert not reply["error"].startswith("internal error"), (payload, reply)
    assert _ask(socket, b'{"op": "state"}')["step"] == 0
    reply = _ask(socket, b'{"op": "step", "target": [0, 0, 172], "id": "a"}')
    assert reply["ok"] and reply["step"] == 1 and reply["id"] == "a"


def test_ten_thousand_random_byte_strings(server):
    """10,000 random byte strings from one client each get an error reply, while another
    client is served between them."""
    rng = np.random.default_rng(0)
    noisy, steady = _req(server.endpoint), _req(server.endpoint)
    top = 170.0
    for index in range(10_000):
        payload = rng.integers(0, 256, size=int(rng.integers(0, 200)), dtype=np.uint8).tobytes()
        reply = _ask(noisy, payload)
        assert reply["ok"] is False and not reply["error"].startswith("internal"), payload
        if index % 1000 == 0:
            top += 2.0
            assert _ask(steady, json.dumps({"op": "step", "target": [0, 0, top]}).encode())["ok"]
    assert _ask(steady, b'{"op": "state"}')["step"] == 10


def test_oversized_messages_are_dropped_and_others_served(server):
    """A 2 MB request is dropped (no reply; libzmq disconnects its sender); a request of under
    1 MB that is too long a list gets an error; another client is served throughout."""
    big, other = _req(server.endpoint), _req(server.endpoint)
    big.send(b'{"op": "state", "pad": "' + b"x" * (2 << 20) + b'"}')
    assert not big.poll(1500)
    assert _ask(other, b'{"op": "state"}')["ok"]
    many = json.dumps({"op": "step_many", "targets": [[0, 0, 172]] * 20_000}).encode()
    assert len(many) < 1 << 20
    reply = _ask(_req(server.endpoint), many)
    assert not reply["ok"] and "at most 10000" in reply["error"]
    assert _ask(other, b'{"op": "step", "target": [0, 0, 172]}')["step"] == 1


def test_a_long_step_many_does_not_hold_other_clients():
    """While a step_many of 10,000 path points (the cap) is served (in slices), another
    client's requests are answered: its five round trips all end before the long reply comes;
    the long reply then has every step, as a session given the points offline gives them; a
    request the same (DEALER) client sent meanwhile is answered after it, in order."""
    # `contiplan serve` in a process of its own: a server thread of this process would make
    # every round trip wait for the interpreter lock behind the long request's slices.
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    process = subprocess.Popen(
        [sys.executable, "-m", "contiplan.cli", "serve", "--robot", "sim3", "--planner",
         "pahf-refine", "--bind", LOCAL],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
    )  # fmt: skip
    try:
        endpoint = process.stdout.readline().split()[3]
        other = _req(endpoint)
        assert _ask(other, b'{"op": "reset"}', timeout_ms=60_000)["ok"]  # compiled, connected
        angle = np.linspace(0.0, 1200.0 * np.pi, MAX_TARGETS_PER_REQUEST)
        targets = np.column_stack([5 * np.sin(angle), 5 * np.cos(angle) - 5, 168 + 0 * angle])
        targets = np.round(targets, 3)
        dealer = zmq.Context.instance().socket(zmq.DEALER)
        dealer.setsockopt(zmq.LINGER, 0)
        dealer.connect(endpoint)
        dealer.send(json.dumps({"op": "step_many", "targets": targets.tolist(), "id": 1}).encode())
        dealer.send(b'{"op": "state", "id": 2}')
        for k in range(1, 6):
            reply = _ask(other, json.dumps({"op": "step", "target": [0, 0, 170 + k]}).encode())
            assert reply["step"] == k
        assert not dealer.poll(0)  # the long request is still being served
        assert dealer.poll(120_000)
        reply = json.loads(dealer.recv())
        assert reply["ok"] and reply["id"] == 1 and len(reply["steps"]) == len(targets)
        offline = Session(BUILTIN_ROBOTS["sim3"], "pahf-refine").step_many(targets)
        assert np.array_equal([s["config"] for s in reply["steps"]], [s.config for s in offline])
        assert [s["step"] for s in reply["steps"]] == list(range(1, len(targets) + 1))
        assert dealer.poll(10_000)
        state = json.loads(dealer.recv())
        assert state["ok"] and state["id"] == 2 and state["step"] == len(targets)
    finally:
        process.kill()
        process.wait(30)


def test_a_dealer_client_and_multipart_messages():
    """A DEALER client without the REQ delimiter is answered; a two-frame request is an error."""
    server, thread = _start()
    try:
        dealer = zmq.Context.instance().socket(zmq.DEALER)
        dealer.setsockopt(zmq.LINGER, 0)
        dealer.connect(server.endpoint)
        dealer.send(b'{"op": "state", "id": 9}')
        assert dealer.poll(5000)
        assert json.loads(dealer.recv())["id"] == 9
        dealer.send_multipart([b'{"op": "state"}', b'{"op": "state"}'])
        assert dealer.poll(5000)
        assert "one frame" in json.loads(dealer.recv())["error"]
    finally:
        server.stop()
        thread.join(10)


def test_a_silent_client_is_freed_and_its_recording_flushed(tmp_path):
    """After idle_timeout_s without a request the session is gone, its recording rewritten with
    every step; a closed client's session is freed at once."""
    server, thread = _start(idle_timeout_s=2.0)
    try:
        out = tmp_path / "idle.json"
        socket = _req(server.endpoint)
        assert _ask(socket, json.dumps({"op": "record", "out": str(out)}).encode())["steps"] == 0
        assert _ask(socket, b'{"op": "step", "target": [0, 0, 172]}')["ok"]
        assert len(server.clients) == 1
        deadline = time.monotonic() + 30
        while server.clients and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not server.clients
        assert len(read_result(out)["configs"]) == 2
        # The same client again gets a fresh session.
        assert _ask(socket, b'{"op": "state"}')["step"] == 0
        assert _ask(socket, b'{"op": "close"}') == {"ok": True, "closed": True}
        assert not server.clients
    finally:
        server.stop()
        thread.join(10)


def test_record_refuses_special_files(server, tmp_path):
    socket = _req(server.endpoint)
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    for target in (fifo, tmp_path, "/dev/null", tmp_path / "no" / "r.json"):
        reply = _ask(socket, json.dumps({"op": "record", "out": str(target)}).encode())
        assert not reply["ok"], target
    assert fifo.exists() and not (tmp_path / "no").exists()


def test_record_dir_keeps_recordings_inside_it(tmp_path):
    """With a record folder, ``out`` is a name under it: absolute names, '..' and a link to a
    folder outside are refused and nothing is written outside; the reply names the file as
    the client gave it."""
    inside, outside = tmp_path / "records", tmp_path / "elsewhere"
    (inside / "day1").mkdir(parents=True)
    outside.mkdir()
    os.symlink(outside, inside / "escape")
    server = Server("sim3", "pahf", bind=LOCAL, record_dir=inside)
    for out in ("run.json", "day1/run.json", "./day1/again.json"):
        reply = _respond(server, json.dumps({"op": "record", "out": out}).encode())
        assert reply == {"ok": True, "out": out, "steps": 0}
        assert read_result(inside / out)["format"] == "contiplan.track/1"
    for out, message in (
        (str(outside / "x.json"), "relative"), ("../elsewhere/x.json", "no '..'"),
        ("day1/../../elsewhere/x.json", "no '..'"), ("escape/x.json", "leads out"),
        ("", "file name"), ("a\0b.json", "relative"), ("no/such.json", "does not exist"),
        ("day1", "RECORD_DIR/day1: it is a directory"),
    ):  # fmt: skip
        reply = _respond(server, json.dumps({"op": "record", "out": out}).encode())
        assert not reply["ok"] and message in reply["error"], (out, reply)
        assert str(inside) not in reply["error"]
    assert list(outside.iterdir()) == []
    assert sorted(p.name for p in (inside / "day1").iterdir()) == ["again.json", "run.json"]
    with pytest.raises(InvalidInputError, match="does not exist"):
        Server("sim3", "pahf", bind=LOCAL, record_dir=tmp_path / "none")


def _curve_keys(tmp_path):
    """Server keys and an allowed client; ``(CurveKeys, client secret, server public)``."""
    import zmq.auth

    if not zmq.has("curve"):
        pytest.skip("libzmq without CURVE")
    keys, allowed = tmp_path / "keys", tmp_path / "allowed"
    keys.mkdir()
    allowed.mkdir()
    zmq.auth.create_certificates(keys, "server")
    client_public, client_secret = zmq.auth.create_certificates(keys, "client")
    os.replace(client_public, allowed / "client.key")
    return CurveKeys(keys / "server.key_secret", allowed), client_secret, keys / "server.key"


def test_a_remote_server_records_only_under_its_record_dir(tmp_path):
    """Allowing remote clients without a record folder refuses every record (saying which
    option is missing); with one, recordings go under it only."""
    curve, _, _ = _curve_keys(tmp_path)
    remote = {"bind": "tcp://0.0.0.0:*", "allow_remote": True, "curve": curve}
    server = Server("sim3", "pahf", **remote)
    for out in (str(tmp_path / "r.json"), "r.json"):
        reply = _respond(server, json.dumps({"op": "record", "out": out}).encode())
        assert not reply["ok"] and "--record-dir" in reply["error"]
    assert not (tmp_path / "r.json").exists()
    (tmp_path / "records").mkdir()
    server = Server("sim3", "pahf", **remote, record_dir=tmp_path / "records")
    reply = _respond(server, b'{"op": "record", "out": "r.json"}')
    assert reply["ok"] and (tmp_path / "records" / "r.json").is_file()
    reply = _respond(server, json.dumps({"op": "record", "out": str(tmp_path / "x")}).encode())
    assert not reply["ok"] and not (tmp_path / "x").exists()


def test_too_many_clients_are_refused():
    server, thread = _start(max_clients=2)
    try:
        replies = [_ask(_req(server.endpoint), b'{"op": "state"}') for _ in range(3)]
        assert [r["ok"] for r in replies] == [True, True, False]
        assert "at most 2 clients" in replies[2]["error"]
    finally:
        server.stop()
        thread.join(10)


def test_client_raises_serving_errors(server):
    with Client(server.endpoint, timeout_s=5) as client:
        with pytest.raises(ServingError, match="three"):
            client.request({"op": "step", "target": [1, 2]})
        assert client.step([0, 0, 172])["step"] == 1
    with pytest.raises(ServingError, match="no reply"):
        Client("tcp://127.0.0.1:9", timeout_s=0.3).state()


def test_sigterm_ends_the_server_and_flushes_recordings(tmp_path):
    """`contiplan serve` exits 0 on SIGTERM, having written the recording with every step."""
    out = tmp_path / "rec.json"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    process = subprocess.Popen(
        [sys.executable, "-m", "contiplan.cli", "serve", "--robot", "sim3", "--planner", "pahf",
         "--bind", LOCAL],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
    )  # fmt: skip
    try:
        line = process.stdout.readline()
        assert line.startswith("serving pahf on tcp://127.0.0.1:"), line
        endpoint = line.split()[3]
        client = Client(endpoint)
        client.record(out)
        for k in range(1, 4):
            client.step([0, 0, 170 + 2.0 * k])
        assert len(read_result(out)["configs"]) == 1  # written when asked: no steps then
        process.send_signal(signal.SIGTERM)
        assert process.wait(30) == 0
        client.close(end_session=False)
    finally:
        if process.poll() is None:
            process.kill()
    assert len(read_result(out)["configs"]) == 4
    assert process.stderr.read() == ""


def test_binds_stay_on_loopback_without_curve(tmp_path):
    for endpoint in ("tcp://127.0.0.1:5555", "tcp://[::1]:5555", "tcp://localhost:1", "ipc:///x"):
        assert is_loopback_endpoint(endpoint)
        assert check_bind(endpoint, False, None) == endpoint
    for endpoint in ("tcp://0.0.0.0:5555", "tcp://*:5555", "tcp://eth0:5555", "tcp://10.0.0.1:1"):
        assert not is_loopback_endpoint(endpoint)
        with pytest.raises(InvalidInputError, match="loopback"):
            check_bind(endpoint, False, None)
    with pytest.raises(InvalidInputError, match="CURVE"):
        check_bind("tcp://0.0.0.0:5555", True, None)
    with pytest.raises(InvalidInputError, match="endpoint"):
        check_bind("127.0.0.1:5555", False, None)


def _serves_a_step(endpoint: str) -> bool:
    with Client(endpoint, timeout_s=5) as client:
        return client.step([0.0, 0.5, 172.0])["step"] == 1


def test_an_ipc_bind_destroys_nothing(tmp_path):
    """libzmq deletes what is at an ipc path before it binds: a file, a link or a folder there
    is refused and kept, a live server's socket is refused (that server goes on), and only a
    socket nobody listens on is replaced."""
    precious = tmp_path / "precious.txt"
    precious.write_text("keep me")
    link = tmp_path / "link"
    link.symlink_to(precious)
    for path in (precious, link, tmp_path):
        with pytest.raises(InvalidInputError, match="not a socket"):
            Server("sim3", "pahf", bind=f"ipc://{path}")
    assert precious.read_text() == "keep me" and link.readlink() == precious
    with pytest.raises(InvalidInputError, match="NUL"):
        Server("sim3", "pahf", bind=f"ipc://{precious}\0")

    live, thread = _start(bind=f"ipc://{tmp_path / 'live.sock'}")
    try:
        with pytest.raises(InvalidInputError, match="in use"):
            Server("sim3", "pahf", bind=live.endpoint)
        assert _serves_a_step(live.endpoint)
    finally:
        live.stop()
        thread.join(10)
    assert not (tmp_path / "live.sock").exists()  # the server removes the socket file it made

    stale = tmp_path / "stale.sock"
    left = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    left.bind(str(stale))
    left.close()  # the file stays, with nobody listening: what a killed server leaves
    assert stat.S_ISSOCK(os.lstat(stale).st_mode)
    server, thread = _start(bind=f"ipc://{stale}")
    try:
        assert _serves_a_step(server.endpoint)
        os.rename(stale, tmp_path / "moved.sock")  # the server's socket, moved away
        stale.write_text("made since")  # and a file in its place, not the server's to remove
    finally:
        server.stop()
        thread.join(10)
    assert stale.read_text() == "made since" and (tmp_path / "moved.sock").exists()


def test_cli_refuses_an_ipc_path_it_would_destroy(tmp_path, capsys):
    from contiplan.cli import main

    precious = tmp_path / "notes.txt"
    precious.write_text("keep me")
    assert main(["serve", "--robot", "sim3", "--bind", f"ipc://{precious}"]) == 2
    err = capsys.readouterr().err
    assert "not a socket" in err and err.count("\n") == 1
    assert precious.read_text() == "keep me"


def test_curve_lets_in_only_known_clients(tmp_path):
    """With --allow-remote and CURVE keys the server binds every interface; a client with an
    allowed key is answered, one with an unknown key or none is not."""
    import zmq.auth

    curve, client_secret, server_public = _curve_keys(tmp_path)
    _, stranger_secret = zmq.auth.create_certificates(tmp_path / "keys", "stranger")
    server, thread = _start(bind="tcp://0.0.0.0:*", allow_remote=True, curve=curve)
    try:
        endpoint = "tcp://127.0.0.1:" + server.endpoint.rsplit(":", 1)[1]
        with Client(endpoint, curve=(client_secret, server_public)) as client:
            assert client.step([0, 0, 172])["step"] == 1
        with pytest.raises(ServingError, match="no reply"):
            Client(endpoint, timeout_s=1, curve=(stranger_secret, server_public)).state()
        with pytest.raises(ServingError, match="no reply"):
            Client(endpoint, timeout_s=1).state()
    finally:
        server.stop()
        thread.join(10)


def test_setpoints_over_the_socket():
    """A robot with actuator limits answers setpoints with one row a cycle per actuator; the
    step reply names its actuators; a robot without actuation answers an error."""
    tendons = os.path.join(os.path.dirname(__file__), "../../examples/robots/sim3_tendons.toml")
    server = Server(tendons, "pahf", bind=LOCAL)
    thread = serve_in_thread(server)
    try:
        with Client(server.endpoint) as client:
            step = client.step([0.0, 1.0, 172.0])
            assert len(step["actuators"]) == 12 and step["outside_limits"] == []
            rows = client.setpoints(5)
            assert rows["names"] == list(step["actuators"])
            assert np.array(rows["positions"]).shape == (5, 12) and len(rows["reached"]) == 5
            with pytest.raises(ServingError, match="cycles"):
                client.setpoints(0)
    finally:
        server.stop()
        thread.join(10)
    server, thread = _start()
    try:
        with Client(server.endpoint) as client, pytest.raises(ServingError, match="set-points"):
            client.setpoints(1)
    finally:
        server.stop()
        thread.join(10)


@pytest.mark.parametrize(
    "argv, message",
    [
        (["serve", "--robot", "sim3", "--bind", "tcp://0.0.0.0:5555"], "not a loopback"),
        (["serve", "--robot", "sim3", "--allow-remote"], "CURVE"),
        (["serve", "--robot", "sim3", "--curve-secret", "x"], "both"),
        (["serve", "--robot", "sim3", "--planner", "nope"], "unknown planner"),
        (["serve", "--robot", "sim3", "--cycle", "-1"], "cycle_s"),
        (["serve", "--robot", "sim3", "--bind", "tcp://127.0.0.1:*", "--idle-timeout", "0"],
         "idle timeout"),
        (["serve", "--robot", "sim3", "--bind", "tcp://127.0.0.1:*", "--busy-poll-ms", "-1"],
         "busy poll"),
        (["serve", "--robot", "sim3", "--bind", "tcp://127.0.0.1:*", "--busy-poll-ms", "nan"],
         "busy poll"),
        (["serve", "--robot", "sim3", "--bind", "tcp://127.0.0.1:*", "--busy-poll-ms", "5e3"],
         "busy poll"),
        (["serve", "--robot", "sim3", "--bind", "tcp://127.0.0.1:*", "--record-dir", "/no/such"],
         "record folder /no/such does not exist"),
        (["serve", "--robot", "sim3", "--bind", "tcp://127.0.0.1:*", "--realtime-priority", "0"],
         "real-time priority is an integer from 1 to 99"),
        (["serve", "--robot", "sim3", "--bind", "tcp://127.0.0.1:*",
          "--realtime-priority", "100"], "real-time priority is an integer from 1 to 99"),
        (["serve", "--robot", "sim3", "--bind", "tcp://127.0.0.1:*", "--cpu-latency-us", "-1"],
         "CPU latency is an integer from 0 to 1000000 us"),
        (["serve", "--robot", "sim3", "--bind", "tcp://127.0.0.1:*",
          "--cpu-latency-us", "1000001"], "CPU latency is an integer from 0 to 1000000 us"),
        (["view", "--live"], "needs --robot"),
        (["view"], "needs result file"),
        (["view", "--live", "--robot", "sim3", "r.json"], "no result files"),
    ],
)  # fmt: skip
def test_cli_refuses_bad_serving_options(argv, message, capsys):
    """One line on stderr, exit status 2, before anything is served."""
    from contiplan.cli import main

    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


def _io_threads() -> set[int]:
    """The ids of this process's ZeroMQ I/O threads."""
    found = set()
    for tid in os.listdir("/proc/self/task"):
        with open(f"/proc/self/task/{tid}/comm") as comm:
            if comm.read().startswith("ZMQbg/IO"):
                found.add(int(tid))
    return found


def _fifo_permitted() -> bool:
    try:
        with realtime(1):
            return True
    except InvalidInputError:
        return False


@pytest.mark.skipif(not hasattr(os, "sched_setscheduler"), reason="Linux scheduling only")
def test_a_realtime_server_serves_at_its_priority_and_leaves_it_behind():
    """With realtime_priority the serving thread and ZeroMQ's I/O thread run SCHED_FIFO at that
    priority while it serves, and the thread's scheduling is as before afterwards; where the
    system does not permit it, the server refuses to start with one line."""
    if not _fifo_permitted():
        server = Server("sim3", "pahf", bind=LOCAL, realtime_priority=3)
        with pytest.raises(InvalidInputError, match="not permitted"):
            serve_in_thread(server)
        return
    zmq.Context.instance().socket(zmq.REQ).close()  # the test's own I/O thread, made now
    others = _io_threads()
    server, thread = _start(realtime_priority=3)
    try:
        socket = _req(server.endpoint)
        assert _ask(socket, b'{"op": "state"}')["ok"]
        served = [thread.native_id, *(_io_threads() - others)]
        assert len(served) == 2
        for tid in served:
            assert os.sched_getscheduler(tid) == os.SCHED_FIFO
            assert os.sched_getparam(tid).sched_priority == 3
        assert os.sched_getscheduler(0) == os.SCHED_OTHER  # this thread was not touched
        socket.close(linger=0)
    finally:
        server.stop()
        thread.join(10)
    before = os.sched_getscheduler(0), os.sched_getparam(0)
    with realtime(2):
        assert os.sched_getscheduler(0) == os.SCHED_FIFO
    assert (os.sched_getscheduler(0), os.sched_getparam(0)) == before


def _held_cpu_latency_us() -> int | None:
    """The kernel's CPU latency limit now, read from its device (None where unreadable)."""
    try:
        with open("/dev/cpu_dma_latency", "rb", buffering=0) as device:
            return struct.unpack("=i", device.read(4))[0]
    except OSError:
        return None


def test_a_cpu_latency_server_holds_its_request_while_it_serves_and_withdraws_it():
    """With cpu_latency_us the kernel's limit is at most that while the server serves and as
    before once it stops; where the system has no such device or refuses it, the server
    refuses to start with one line."""
    before = _held_cpu_latency_us()
    try:
        with latency.cpu_latency(5):
            pass
    except InvalidInputError:
        server = Server("sim3", "pahf", bind=LOCAL, cpu_latency_us=5)
        with pytest.raises(InvalidInputError, match="CPU latency") as raised:
            serve_in_thread(server)
        assert "\n" not in str(raised.value)
        return
    if before <= 5:
        pytest.skip("another process holds the CPU latency at 5 us or less already")
    assert _held_cpu_latency_us() == before  # the block's request is withdrawn
    server, thread = _start(cpu_latency_us=5)
    try:
        socket = _req(server.endpoint)
        assert _ask(socket, b'{"op": "state"}')["ok"]
        assert _held_cpu_latency_us() <= 5
        socket.close(linger=0)
    finally:
        server.stop()
        thread.join(10)
    assert _held_cpu_latency_us() == before


@pytest.mark.parametrize(
    "device, reason",
    [
        ("missing", "lacks"),
        ("folder", "cannot hold"),
        ("file", "not a device"),
        ("fifo", "cannot hold"),
    ],
)
def test_a_cpu_latency_the_system_cannot_give_is_one_line(
    device, reason, tmp_path, monkeypatch, capsys
):
    """No CPU latency device, one that cannot be opened for writing (a folder, a FIFO nobody
    reads), or a regular file in its place: InvalidInputError with one line (from ``serve``:
    one line, exit status 2, nothing served), and nothing made or written."""
    from contiplan.cli import main

    path = tmp_path / "cpu_dma_latency"
    if device == "folder":
        path.mkdir()
    elif device == "file":
        path.write_bytes(b"not ours")
    elif device == "fifo":
        os.mkfifo(path)  # nobody reads it: a blocking open would hang
    monkeypatch.setattr(latency, "CPU_LATENCY_DEVICE", str(path))
    with pytest.raises(InvalidInputError, match=reason) as raised, latency.cpu_latency(0):
        pytest.fail("the block ran without the request")
    assert "\n" not in str(raised.value)
    argv = ["serve", "--robot", "sim3", "--planner", "pahf", "--bind", LOCAL]
    assert main([*argv, "--cpu-latency-us", "0"]) == 2
    out, err = capsys.readouterr()
    assert reason in err and err.count("\n") == 1 and "serving" not in out
    if device == "missing":
        assert not path.exists()
    elif device == "file":
        assert path.read_bytes() == b"not ours"
    assert latency.check_cpu_latency(None) is None
    for bad in (-1, 1_000_001, 1.5, True, "0"):
        with pytest.raises(InvalidInputError, match="CPU latency is an integer"):
            latency.check_cpu_latency(bad)
