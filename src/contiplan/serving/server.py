"""``contiplan serve``: a ZeroMQ ROUTER socket, one steering session a client (docs/serving.md).

One thread serves every client in turn, and a client's replies come in the order of its
requests. A ``step_many`` is taken in slices of about ``STEP_MANY_SLICE_S`` of planning, with
the requests of other clients answered between them (a request its own client sends meanwhile
waits behind it). A client is known by its ZeroMQ identity; its session is made on its first
request and freed on ``close`` or when it has sent nothing for ``idle_timeout_s``. Recordings
are written again (flushed) whenever a session ends: ``close``, the idle timeout, or the server
stopping (SIGTERM, SIGINT).

The socket binds to the loopback interface only, unless ``allow_remote`` is given together with
CURVE keys: ZeroMQ then encrypts every connection and accepts only clients whose public key is
in the given folder. A server that allows remote clients writes recordings only under its
``record_dir``, by names relative to it (none at all without one).
"""

from __future__ import annotations

import contextlib
import ipaddress
import math
import os
import signal
import socket as unix_socket
import stat
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path as FilePath
from pathlib import PurePosixPath
from typing import Any

from contiplan.errors import (
    ContiplanError,
    FileFormatError,
    InvalidInputError,
    MissingDependencyError,
)
from contiplan.paths.path import DEFAULT_STEP_MM
from contiplan.serving.latency import (
    check_cpu_latency,
    check_realtime_priority,
    cpu_latency,
    realtime,
)
from contiplan.serving.protocol import (
    MAX_MESSAGE_BYTES,
    ProtocolError,
    StepEncoder,
    apply,
    decode_request,
    encode_members,
    encode_reply,
    error_reply,
    ok_reply,
    step_many_targets,
)
from contiplan.serving.session import DEFAULT_PLANNER, Session, check_record_path

DEFAULT_BIND = "tcp://127.0.0.1:5555"
DEFAULT_IDLE_TIMEOUT_S = 60.0
DEFAULT_MAX_CLIENTS = 64
# Planning time a step_many takes before the socket is read again, s: another client's request
# waits behind a long step_many for about this long (and one step) at most.
STEP_MANY_SLICE_S = 0.0005
# Requests a client may send while its step_many is served (a DEALER need not wait); further
# ones are answered at once with an error.
MAX_WAITING_REQUESTS = 100


def require_zmq() -> Any:
    """The ``zmq`` module (pyzmq), or MissingDependencyError naming the extra."""
    try:
        import zmq
    except ImportError:
        raise MissingDependencyError(
            "serving needs pyzmq: pip install 'contiplan[serve]'"
        ) from None
    return zmq


@dataclass(frozen=True)
class CurveKeys:
    """CURVE keys of a server that accepts remote clients (files from ``zmq.auth``).

    Attributes:
        server_secret: The server's ``.key_secret`` certificate file.
        clients: A folder of the ``.key`` (public) certificates of the clients allowed in.
    """

    server_secret: FilePath
    clients: FilePath

    def load(self) -> tuple[bytes, bytes]:
        """The server's ``(public, secret)`` keys; InvalidInputError when unusable."""
        require_zmq()
        import zmq
        import zmq.auth

        if not self.clients.is_dir():
            raise InvalidInputError(f"client key folder {self.clients} does not exist")
        try:
            public, secret = zmq.auth.load_certificate(self.server_secret)
        except (OSError, ValueError) as exc:
            raise InvalidInputError(f"cannot read server key {self.server_secret}: {exc}") from None
        if not secret:
            raise InvalidInputError(f"{self.server_secret} holds no secret key (use .key_secret)")
        if not zmq.has("curve"):
            raise InvalidInputError("this libzmq was built without CURVE support")
        return public, secret


def is_loopback_endpoint(endpoint: str) -> bool:
    """Whether a ZeroMQ endpoint stays on this machine (loopback tcp, ipc, inproc)."""
    transport, sep, address = endpoint.partition("://")
    if not sep:
        return False
    if transport in ("ipc", "inproc"):
        return True
    if transport != "tcp":
        return False
    host = address.rpartition(":")[0].strip("[]")
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False  # an interface name or a wildcard


def check_bind(endpoint: str, allow_remote: bool, curve: CurveKeys | None) -> str:
    """``endpoint`` if the server may bind it; else InvalidInputError saying what is missing."""
    if not isinstance(endpoint, str) or "://" not in endpoint:
        raise InvalidInputError(
            f"bind is a ZeroMQ endpoint such as {DEFAULT_BIND}, got {endpoint!r}"
        )
    if allow_remote and curve is None:
        raise InvalidInputError("--allow-remote needs CURVE keys (--curve-secret, --curve-clients)")
    if not is_loopback_endpoint(endpoint) and not (allow_remote and curve is not None):
        raise InvalidInputError(
            f"{endpoint} is not a loopback address: the server binds 127.0.0.1 only, unless "
            "--allow-remote is given with CURVE keys"
        )
    transport, _, address = endpoint.partition("://")
    if transport == "ipc":
        _check_ipc_path(address)
    return endpoint


def _check_ipc_path(address: str) -> None:
    """InvalidInputError if an ``ipc://`` path names something binding would destroy.

    libzmq's bind first deletes whatever is at the path (to clear a socket left by a server that
    died), so a file, a link or a live server's socket there would be lost. Only a socket that
    nobody listens on is left to be replaced; ``*`` (a fresh name chosen by libzmq) and Linux's
    abstract names (``@name``) have no file.
    """
    if address == "*" or address.startswith("@"):
        return
    if "\0" in address:
        raise InvalidInputError("an ipc:// path cannot hold a NUL byte")
    try:
        mode = os.lstat(address).st_mode
    except FileNotFoundError:
        return
    except OSError as exc:
        raise InvalidInputError(f"cannot bind ipc://{address}: {exc.strerror}") from None
    if not stat.S_ISSOCK(mode):
        raise InvalidInputError(
            f"ipc://{address} exists and is not a socket (binding would delete it); "
            "choose a path where nothing is"
        )
    probe = unix_socket.socket(unix_socket.AF_UNIX, unix_socket.SOCK_STREAM)
    probe.settimeout(1.0)
    try:
        probe.connect(address)
    except (ConnectionRefusedError, FileNotFoundError):
        return  # a socket left behind: nobody listens on it
    except OSError as exc:
        raise InvalidInputError(f"cannot bind ipc://{address}: {exc.strerror}") from None
    finally:
        probe.close()
    raise InvalidInputError(f"ipc://{address} is in use: another server listens on it")


def _ipc_socket_file(endpoint: str) -> tuple[str, int, int] | None:
    """The path, device and inode of the socket file a bound ``ipc://`` endpoint made, if any."""
    transport, _, address = endpoint.partition("://")
    if transport != "ipc" or address.startswith("@"):
        return None
    try:
        info = os.lstat(address)
    except OSError:
        return None  # nothing to remove on close
    return address, info.st_dev, info.st_ino


def _remove_ipc_socket_file(socket_file: tuple[str, int, int] | None) -> None:
    """Delete the server's own socket file on close (libzmq leaves it): only if the path still
    holds that very socket, not one another server has bound there since."""
    if socket_file is None:
        return
    address, device, inode = socket_file
    with contextlib.suppress(OSError):
        info = os.lstat(address)
        if (info.st_dev, info.st_ino) == (device, inode) and stat.S_ISSOCK(info.st_mode):
            os.unlink(address)


def check_record_dir(record_dir: object) -> FilePath:
    """``record_dir`` as an absolute, resolved folder; InvalidInputError unless it is one."""
    if not isinstance(record_dir, str | os.PathLike):
        raise InvalidInputError(f"the record folder is a path, got {record_dir!r:.40}")
    folder = FilePath(record_dir).resolve()
    if not folder.is_dir():
        raise InvalidInputError(f"record folder {record_dir} does not exist")
    return folder


def record_path_in(record_dir: FilePath, out: object) -> FilePath:
    """The file ``out`` names under ``record_dir`` (a resolved folder): a relative name, without
    ``..``, whose folder is inside ``record_dir`` also when links are followed; then the
    session's rule (:func:`~contiplan.serving.session.check_record_path`).

    Raises:
        FileFormatError: With one line saying why.
    """
    if not isinstance(out, str) or not out:
        raise FileFormatError("out must be a file name")
    name = PurePosixPath(out)
    if name.is_absolute() or ".." in name.parts or "\\" in out or "\0" in out:
        raise FileFormatError(
            f"out is a name under the server's record folder (relative, no '..'), got {out!r:.80}"
        )
    path = record_dir.joinpath(*name.parts)
    if not path.parent.resolve().is_relative_to(record_dir):
        raise FileFormatError(f"{out!r:.80} leads out of the server's record folder")
    return check_record_path(path)


class _Client:
    """A client's session, when it was last heard from, and its step_many being served."""

    __slots__ = ("backlog", "job", "last_seen", "record_path", "session")

    def __init__(self, session: Session) -> None:
        self.session = session
        self.last_seen = time.monotonic()
        self.record_path: FilePath | None = None
        self.job: _Job | None = None
        self.backlog: deque[tuple[list[bytes], bytes]] = deque()

    def flush(self) -> str | None:
        """Write the recording again, if there is one; returns an error line when it fails."""
        if self.record_path is None:
            return None
        try:
            self.session.record(self.record_path)
        except ContiplanError as exc:
            return f"recording {self.record_path} not written: {exc}"
        return None


def _error_frame(exc: Exception, ident: object) -> bytes:
    """The error reply to a request that raised ``exc``; anything but a ContiplanError is a
    bug, answered as an internal error and said on stderr (the server keeps serving)."""
    if not isinstance(exc, ContiplanError):
        print(f"contiplan serve: internal error (please report): {exc!r}", file=sys.stderr)
    return encode_reply(error_reply(exc, ident))


class _Job:
    """A step_many being taken: its session, its path points and the step objects so far."""

    __slots__ = ("done", "envelope", "ident", "parts", "points", "session")

    def __init__(self, session: Session, points: Any, ident: object) -> None:
        self.session, self.points, self.ident = session, points, ident
        self.envelope: list[bytes] = []
        self.done = 0
        self.parts: list[bytes] = []

    def advance(self, encoder: StepEncoder, budget_s: float) -> bytes | None:
        """Take steps for about ``budget_s`` (at least one); the reply once the last is taken,
        else None. A step that fails raises (the steps before it stay taken)."""
        session, points = self.session, self.points
        clock = time.perf_counter
        until = clock() + budget_s
        while self.done < len(points):
            self.parts.append(encoder.encode(session.step(points[self.done])))
            self.done += 1
            if clock() >= until:
                break
        if self.done < len(points):
            return None
        return ok_reply(b'"steps": [' + b", ".join(self.parts) + b"]", self.ident)


# Longest busy-poll window, s (it keeps a core busy: a second is already a lot).
MAX_BUSY_POLL_S = 1.0


class Server:
    """The steering server.

    Args:
        robot: The robot (a Robot or what ``load_robot`` takes).
        planner: Planner name; default ``pahf-refine``.
        scene: Obstacles, or None.
        params: Planner options.
        bind: ZeroMQ endpoint; default ``tcp://127.0.0.1:5555`` (``tcp://127.0.0.1:*`` picks a
            free port; :attr:`endpoint` says which).
        step_mm: The sessions' resampling step, mm.
        idle_timeout_s: A client silent this long has its session freed (> 0), s.
        max_clients: Most sessions at once; a further client gets an error.
        allow_remote: Allow a non-loopback ``bind`` (needs ``curve``).
        curve: CURVE keys: every connection is then encrypted and authenticated.
        cycle_s: Controller cycle of the sessions' online set-points, s.
        target_period_s: Time between a client's steps for the set-points, s, or None.
        busy_poll_s: After each request, poll the socket without sleeping for this long (s,
            >= 0; default 0, always sleep in the poll). A request that arrives within it is
            taken at once instead of after the kernel wakes the server, which cuts the round
            trip of a fast controller loop at the cost of one core kept busy while it lasts
            (docs/serving.md#latency).
        record_dir: A folder: ``record`` then takes names relative to it and writes nowhere
            else. Without it a loopback server writes where ``out`` says, and one that allows
            remote clients refuses ``record``.
        realtime_priority: Serve at this SCHED_FIFO priority (1-99; Linux, root or
            CAP_SYS_NICE), the serving thread and ZeroMQ's I/O thread: a request then takes a
            core from any ordinary process at once, which cuts the round trip's tail on a
            loaded machine; but the server, busy-polling or planning a long ``step_many``,
            then holds that core from them too (docs/serving.md#latency). Default None.
        cpu_latency_us: Hold every CPU of the machine to wake within this many us while
            serving (0-1,000,000; Linux's CPU latency QoS, root): with 0 idle CPUs poll instead
            of halting, so a request finds a CPU awake, which cuts the round trip's median and
            tail, at the cost of idle CPUs kept busy, machine-wide (docs/serving.md#latency).
            Default None.

    Attributes:
        endpoint: The bound endpoint, once serving.
        clients: The live sessions by ZeroMQ identity.
    """

    def __init__(
        self,
        robot: Any,
        planner: str = DEFAULT_PLANNER,
        scene: Any = None,
        params: dict[str, Any] | None = None,
        bind: str = DEFAULT_BIND,
        step_mm: float = DEFAULT_STEP_MM,
        idle_timeout_s: float = DEFAULT_IDLE_TIMEOUT_S,
        max_clients: int = DEFAULT_MAX_CLIENTS,
        allow_remote: bool = False,
        curve: CurveKeys | None = None,
        cycle_s: float = 0.001,
        target_period_s: float | None = None,
        busy_poll_s: float = 0.0,
        record_dir: str | os.PathLike | None = None,
        realtime_priority: int | None = None,
        cpu_latency_us: int | None = None,
    ) -> None:
        self.bind = check_bind(bind, allow_remote, curve)
        self.realtime_priority = check_realtime_priority(realtime_priority)
        self.cpu_latency_us = check_cpu_latency(cpu_latency_us)
        self.allow_remote = allow_remote
        self.record_dir = None if record_dir is None else check_record_dir(record_dir)
        if not (isinstance(busy_poll_s, int | float) and 0 <= busy_poll_s <= MAX_BUSY_POLL_S):
            raise InvalidInputError(
                f"busy poll must be 0 to {MAX_BUSY_POLL_S:g} s, got {busy_poll_s!r}"
            )
        self.busy_poll_s = float(busy_poll_s)
        if not (isinstance(idle_timeout_s, int | float) and 0 < idle_timeout_s < float("inf")):
            raise InvalidInputError(
                f"idle timeout must be a positive number of s, got {idle_timeout_s!r}"
            )
        if isinstance(max_clients, bool) or not isinstance(max_clients, int) or max_clients < 1:
            raise InvalidInputError(f"max clients must be a positive integer, got {max_clients!r}")
        self.curve_keys = None if curve is None else curve.load()
        self.curve = curve
        # One session now: checks robot, planner, options and scene, and compiles the kernels.
        probe = Session(robot, planner, scene, params, step_mm, cycle_s=cycle_s,
                        target_period_s=target_period_s)  # fmt: skip
        self._session_options = {
            "robot": probe.robot, "planner": planner, "scene": probe.scene, "params": params,
            "step_mm": step_mm, "cycle_s": cycle_s, "target_period_s": target_period_s,
        }  # fmt: skip
        self.idle_timeout_s = float(idle_timeout_s)
        self.max_clients = max_clients
        self.clients: dict[bytes, _Client] = {}
        self._encoder = StepEncoder(probe.actuator_names)
        self._jobs: deque[_Client] = deque()  # clients whose step_many is being served
        self.endpoint: str | None = None
        self.ready = threading.Event()
        self._stopping = threading.Event()

    # -- requests ---------------------------------------------------------------------------

    def _client(self, identity: bytes) -> _Client:
        client = self.clients.get(identity)
        if client is None:
            if len(self.clients) >= self.max_clients:
                self.expire()
            if len(self.clients) >= self.max_clients:
                raise InvalidInputError(
                    f"the server serves at most {self.max_clients} clients at once"
                )
            client = self.clients[identity] = _Client(Session(**self._session_options))
        return client

    def respond(self, identity: bytes, payload: bytes) -> bytes:
        """The reply frame to one request frame from client ``identity`` (never raises for
        input); a ``step_many`` is taken whole."""
        answer = self._begin(identity, payload)
        return self._continue(answer, math.inf) if isinstance(answer, _Job) else answer

    def _begin(self, identity: bytes, payload: bytes) -> bytes | _Job:
        """The reply frame to a request, or the job of a step_many (checked, not started)."""
        ident = None
        try:
            request = decode_request(payload)
            ident = request.get("id")
            return self._answer(identity, request)
        except Exception as exc:
            return _error_frame(exc, ident)

    def _continue(self, job: _Job, budget_s: float) -> bytes | None:
        """``job.advance``, with an error reply for an exception."""
        try:
            return job.advance(self._encoder, budget_s)
        except Exception as exc:
            return _error_frame(exc, job.ident)

    def _answer(self, identity: bytes, request: dict[str, Any]) -> bytes | _Job:
        ident, op = request.get("id"), request["op"]
        if op == "close":
            client = self.clients.pop(identity, None)
            warning = client.flush() if client is not None else None
            if warning:
                raise InvalidInputError(warning)
            return ok_reply(b'"closed": ' + (b"true" if client is not None else b"false"), ident)
        client = self._client(identity)
        client.last_seen = time.monotonic()
        session = client.session
        if op == "step":
            if "target" not in request:
                raise ProtocolError('step needs "target": [x, y, z]')
            return ok_reply(self._encoder.members(session.step(request["target"])), ident)
        if op == "step_many":
            return _Job(session, step_many_targets(session, request), ident)
        if op == "record":
            reply = self._record(client, request.get("out"))
        else:
            reply = apply(session, request)
        return ok_reply(encode_members(reply), ident)

    def _record(self, client: _Client, out: object) -> dict[str, Any]:
        """Write ``client``'s recording to ``out`` now and again when its session ends."""
        if self.record_dir is None:
            if self.allow_remote:
                raise InvalidInputError(
                    "record is off: a server that allows remote clients writes recordings only "
                    "under its --record-dir"
                )
            path = check_record_path(out)
            client.session.record(path)
            client.record_path = path
            return {"out": str(path), "steps": client.session.steps}
        # A client names files under the folder and is not told where the folder is.
        try:
            path = record_path_in(self.record_dir, out)
            client.session.record(path)
        except ContiplanError as exc:
            raise type(exc)(str(exc).replace(str(self.record_dir), "RECORD_DIR")) from None
        client.record_path = path
        return {"out": out, "steps": client.session.steps}

    def expire(self, now: float | None = None) -> list[bytes]:
        """Free the sessions of clients silent for ``idle_timeout_s`` (recordings flushed)."""
        now = time.monotonic() if now is None else now
        gone = [i for i, c in self.clients.items() if now - c.last_seen > self.idle_timeout_s]
        for identity in gone:
            self._note(self.clients.pop(identity).flush())
        return gone

    def _note(self, warning: str | None) -> None:
        if warning:
            print(f"contiplan serve: {warning}", file=sys.stderr)

    # -- the loop ---------------------------------------------------------------------------

    def stop(self) -> None:
        """Ask :meth:`serve` to return (from another thread or a signal handler)."""
        self._stopping.set()

    def serve(self, poll_ms: int = 100, announce: Any = None) -> None:
        """Answer requests until :meth:`stop`; then flush every recording and close.

        ``announce``, when given, is called with the bound endpoint once requests are taken.

        The socket is made and closed in the calling thread (ZeroMQ sockets are not shared
        between threads).
        """
        zmq = require_zmq()
        with cpu_latency(self.cpu_latency_us), realtime(self.realtime_priority):
            self._serve(zmq, poll_ms, announce)

    def _serve(self, zmq: Any, poll_ms: int, announce: Any) -> None:
        context = zmq.Context()
        socket = context.socket(zmq.ROUTER)
        socket.setsockopt(zmq.LINGER, 0)
        # Larger requests are dropped by libzmq, which also disconnects their sender.
        socket.setsockopt(zmq.MAXMSGSIZE, MAX_MESSAGE_BYTES)
        authenticator = None
        socket_file = None
        try:
            if self.curve_keys is not None:
                from zmq.auth.thread import ThreadAuthenticator

                authenticator = ThreadAuthenticator(context)
                authenticator.start()
                authenticator.configure_curve(domain="*", location=str(self.curve.clients))
                socket.curve_publickey, socket.curve_secretkey = self.curve_keys
                socket.curve_server = True
            try:
                socket.bind(self.bind)
            except zmq.ZMQError as exc:
                raise InvalidInputError(f"cannot bind {self.bind}: {exc}") from None
            self.endpoint = socket.getsockopt_string(zmq.LAST_ENDPOINT)
            socket_file = _ipc_socket_file(self.endpoint)
            self.ready.set()
            if announce is not None:
                announce(self.endpoint)
            # a blocking receive waits at most poll_ms, so a stop is seen that soon
            socket.setsockopt(zmq.RCVTIMEO, poll_ms)
            next_expiry = time.monotonic() + 1.0
            busy_until = 0.0
            while not self._stopping.is_set():
                if self._jobs or time.monotonic() < busy_until:
                    # within the busy-poll window after a request, and while a step_many is
                    # being served, look for requests without sleeping
                    if socket.get(zmq.EVENTS) & zmq.POLLIN:
                        self._drain(socket, zmq)
                        busy_until = time.monotonic() + self.busy_poll_s
                    if self._jobs:
                        self._advance(socket, zmq)
                else:
                    try:
                        self._request(socket, zmq, 0)
                    except zmq.Again:
                        pass  # poll_ms without a request
                    else:
                        self._drain(socket, zmq)
                        busy_until = time.monotonic() + self.busy_poll_s
                if time.monotonic() >= next_expiry:
                    self.expire()
                    next_expiry = time.monotonic() + min(1.0, self.idle_timeout_s / 4)
        finally:
            self._jobs.clear()
            for identity in list(self.clients):
                self._note(self.clients.pop(identity).flush())
            socket.close(linger=0)
            if authenticator is not None:
                authenticator.stop()
            context.term()
            _remove_ipc_socket_file(socket_file)
            self.ready.clear()

    def _drain(self, socket: Any, zmq: Any) -> None:
        """Answer every request waiting on the socket (or queue it behind its client's job)."""
        try:
            while not self._stopping.is_set() and socket.get(zmq.EVENTS) & zmq.POLLIN:
                self._request(socket, zmq, zmq.NOBLOCK)
        except zmq.Again:
            pass  # none after all

    def _request(self, socket: Any, zmq: Any, flags: int) -> None:
        """Receive one request (zmq.Again when none comes) and answer it, or queue it behind
        its client's job. The frames are read one by one (``recv_multipart`` asks after every
        frame whether another follows; after a ROUTER's identity frame one always does)."""
        identity = socket.recv(flags)
        first = socket.recv()
        # A REQ client puts an empty delimiter frame first; a DEALER client need not.
        if not socket.get(zmq.RCVMORE):
            envelope, body = [identity], [first]
        else:
            envelope, body = ([identity, b""], []) if first == b"" else ([identity], [first])
            while True:
                body.append(socket.recv())
                if not socket.get(zmq.RCVMORE):
                    break
        if len(body) != 1:
            error = ProtocolError("a request is one JSON object in one frame")
            self._send(socket, zmq, envelope, encode_reply(error_reply(error)))
            return
        client = self.clients.get(identity)
        if client is not None and client.job is not None:
            if len(client.backlog) < MAX_WAITING_REQUESTS:
                client.backlog.append((envelope, body[0]))
            else:
                error = InvalidInputError(
                    f"more than {MAX_WAITING_REQUESTS} requests sent while a step_many is "
                    "served: this one is refused"
                )
                self._send(socket, zmq, envelope, encode_reply(error_reply(error)))
            return
        self._take(socket, zmq, identity, envelope, body[0])

    def _take(self, socket: Any, zmq: Any, identity: bytes, envelope: list[bytes],
              payload: bytes) -> None:  # fmt: skip
        """Answer a request, or start its step_many."""
        answer = self._begin(identity, payload)
        if isinstance(answer, _Job):
            answer.envelope = envelope
            client = self.clients[identity]
            client.job = answer
            self._jobs.append(client)
        else:
            self._send(socket, zmq, envelope, answer)

    def _advance(self, socket: Any, zmq: Any) -> None:
        """One slice of the next step_many in turn; once it is done, its reply, then its
        client's waiting requests (up to the next step_many)."""
        client = self._jobs.popleft()
        job = client.job
        reply = self._continue(job, STEP_MANY_SLICE_S)
        client.last_seen = time.monotonic()
        if reply is None:
            self._jobs.append(client)
            return
        client.job = None
        self._send(socket, zmq, job.envelope, reply)
        identity = job.envelope[0]
        while True:
            current = self.clients.get(identity)
            if current is not None and current is not client:
                # a close in the backlog ended the session: the rest is the new session's
                current.backlog.extend(client.backlog)
                client.backlog.clear()
                client = current
            if client.job is not None or not client.backlog:
                return
            envelope, payload = client.backlog.popleft()
            self._take(socket, zmq, identity, envelope, payload)

    def _send(self, socket: Any, zmq: Any, envelope: list[bytes], payload: bytes) -> None:
        # A client whose queue is full (it stopped reading) loses this reply (the router drops
        # it whole). Frame by frame: send_multipart checks each frame's type in Python first.
        more = zmq.SNDMORE | zmq.NOBLOCK
        try:
            for frame in envelope:
                socket.send(frame, more)
            socket.send(payload, zmq.NOBLOCK)
        except zmq.Again:
            pass

    def serve_until_signalled(self, announce: Any = None) -> None:
        """:meth:`serve` in this (main) thread until SIGTERM or SIGINT."""
        previous = {}
        for number in (signal.SIGINT, signal.SIGTERM):
            previous[number] = signal.signal(number, lambda *_: self.stop())
        try:
            self.serve(announce=announce)
        finally:
            for number, handler in previous.items():
                signal.signal(number, handler)


def serve_in_thread(server: Server, timeout_s: float = 30.0) -> threading.Thread:
    """Run ``server.serve()`` in a daemon thread; returns once it is bound (for tests, tools).

    Raises:
        InvalidInputError: The server did not come up within ``timeout_s``.
    """
    errors: list[BaseException] = []

    def run() -> None:
        try:
            server.serve()
        except BaseException as exc:  # reported to the caller below
            errors.append(exc)
            server.ready.set()

    thread = threading.Thread(target=run, name="contiplan-serve", daemon=True)
    thread.start()
    if not server.ready.wait(timeout_s) or errors:
        server.stop()
        raise errors[0] if errors else InvalidInputError("the server did not start")
    return thread
