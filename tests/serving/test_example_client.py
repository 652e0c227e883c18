"""The C example client (examples/serve_client.c) against a real server, when cc and libzmq are."""

from __future__ import annotations

import json
import pathlib
import shutil
import subprocess

import numpy as np
import pytest

pytest.importorskip("zmq", reason="pyzmq is not installed")

from contiplan.serving import Server, Session
from contiplan.serving.server import serve_in_thread

SOURCE = pathlib.Path(__file__).parents[2] / "examples" / "serve_client.c"


@pytest.fixture(scope="module")
def client_binary(tmp_path_factory):
    compiler = shutil.which("cc") or shutil.which("gcc")
    if compiler is None:
        pytest.skip("no C compiler (.ci/run installs gcc and libzmq3-dev)")
    binary = tmp_path_factory.mktemp("c") / "serve_client"
    built = subprocess.run([compiler, "-std=c99", "-Wall", "-Werror", str(SOURCE), "-lzmq",
                            "-o", str(binary)], capture_output=True, text=True)  # fmt: skip
    if built.returncode != 0 and "zmq.h" in built.stderr:
        pytest.skip("libzmq's header is not installed (.ci/run installs libzmq3-dev)")
    assert built.returncode == 0, built.stderr
    return binary


def test_the_c_client_steers_a_session(client_binary):
    """The C client's ten steps come back ok, and their configurations are exactly those of a
    Python session given the same targets (the C client prints doubles with %.17g)."""
    server = Server("sim3", bind="tcp://127.0.0.1:*")
    thread = serve_in_thread(server)
    try:
        run = subprocess.run([str(client_binary), server.endpoint, "10"], capture_output=True,
                             text=True, timeout=120)  # fmt: skip
    finally:
        server.stop()
        thread.join(10)
    assert run.returncode == 0, run.stderr
    replies = [json.loads(line) for line in run.stdout.splitlines()]
    assert len(replies) == 12 and all(r["ok"] for r in replies)
    assert replies[-1] == {"ok": True, "closed": True}
    session = Session("sim3")
    start = session.last_point
    expected = [
        session.step(start + np.array([0.5 * k, 0.0, 1.5 * k])).config for k in range(1, 11)
    ]
    assert np.array_equal([r["config"] for r in replies[1:11]], expected)
    assert [r["step"] for r in replies[1:11]] == list(range(1, 11))
