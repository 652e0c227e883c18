"""A Python client of ``contiplan serve`` (a ZeroMQ REQ socket; docs/serving.md)."""

from __future__ import annotations

import itertools
import json
import os
from pathlib import Path as FilePath
from typing import Any

from contiplan.errors import ServingError
from contiplan.serving.server import DEFAULT_BIND, require_zmq


class Client:
    """One steering session on a server.

    Each method sends one request and returns the reply object (with ``"ok": true``).

    Args:
        endpoint: The server's endpoint; default ``tcp://127.0.0.1:5555``.
        timeout_s: How long to wait for a reply (> 0), s; a request not answered in time raises
            ServingError and the socket is made again (a REQ socket cannot send twice).
        curve: For a server with CURVE keys: ``(client_secret_file, server_public_file)``,
            certificate files written by ``zmq.auth.create_certificates``.

    Raises:
        ServingError: From every method when the server answers an error or times out.
    """

    def __init__(
        self,
        endpoint: str = DEFAULT_BIND,
        timeout_s: float = 10.0,
        curve: tuple[str | os.PathLike, str | os.PathLike] | None = None,
    ) -> None:
        self._zmq = require_zmq()
        self.endpoint = endpoint
        self.timeout_ms = int(1000 * timeout_s)
        self._curve = None
        if curve is not None:
            import zmq.auth

            public, secret = zmq.auth.load_certificate(FilePath(curve[0]))
            server_public, _ = zmq.auth.load_certificate(FilePath(curve[1]))
            self._curve = (public, secret, server_public)
        self._context = self._zmq.Context.instance()
        self._ids = itertools.count(1)
        self._socket = self._connect()

    def _connect(self) -> Any:
        zmq = self._zmq
        socket = self._context.socket(zmq.REQ)
        socket.setsockopt(zmq.LINGER, 0)
        if self._curve is not None:
            socket.curve_publickey, socket.curve_secretkey, socket.curve_serverkey = self._curve
        socket.connect(self.endpoint)
        return socket

    def request(self, request: dict[str, Any]) -> dict[str, Any]:
        """Send one request object; returns the reply (``id`` is added and checked)."""
        ident = next(self._ids)
        self._socket.send(json.dumps({**request, "id": ident}, allow_nan=False).encode())
        if not self._socket.poll(self.timeout_ms):
            self._socket.close(linger=0)
            self._socket = self._connect()
            raise ServingError(f"no reply from {self.endpoint} within {self.timeout_ms} ms")
        reply = json.loads(self._socket.recv())
        if reply.get("id") not in (ident, None):
            raise ServingError(f"reply {reply.get('id')} to request {ident}")  # pragma: no cover
        if not reply.get("ok"):
            raise ServingError(reply.get("error", "error"))
        return reply

    def reset(self, config: Any = None) -> dict[str, Any]:
        """Start again at ``config`` (3n,), default ``C_init``; returns the state."""
        return self.request(
            {"op": "reset"} if config is None else {"op": "reset", "config": list(config)}
        )

    def step(self, target: Any) -> dict[str, Any]:
        """Take ``target`` [x, y, z] (mm) as the next path point; returns the step."""
        return self.request({"op": "step", "target": [float(v) for v in target]})

    def step_many(self, targets: Any, resample: bool = False) -> list[dict[str, Any]]:
        """Take each target (m, 3) in turn, or resample their polyline at the step first."""
        points = [[float(v) for v in point] for point in targets]
        reply = self.request({"op": "step_many", "targets": points, "resample": resample})
        return reply["steps"]

    def state(self) -> dict[str, Any]:
        """The session's step count, configuration, actuators and error so far."""
        return self.request({"op": "state"})

    def setpoints(self, cycles: int = 1) -> dict[str, Any]:
        """The next ``cycles`` controller cycles' actuator set-points (``names``, then
        ``positions``, ``velocities``, ``accelerations``: one row a cycle; ``reached``)."""
        return self.request({"op": "setpoints", "cycles": cycles})

    def record(self, out: str | os.PathLike) -> dict[str, Any]:
        """Have the server write the session as a result file at ``out`` (its file system)."""
        return self.request({"op": "record", "out": os.fspath(out)})

    def close(self, end_session: bool = True) -> None:
        """Close the socket, first ending the session (the server flushes its recording)
        unless ``end_session`` is false (the server then frees it after its idle timeout)."""
        try:
            if end_session:
                self.request({"op": "close"})
        finally:
            self._socket.close(linger=0)

    def __enter__(self) -> Client:
        return self

    def __exit__(self, *exc: object) -> None:
        if not self._socket.closed:
            self.close()
