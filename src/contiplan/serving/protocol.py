"""The JSON protocol of ``contiplan serve``: one JSON object a frame each way (docs/serving.md).

Requests are checked strictly (unknown operations and fields, NaN and infinities, booleans
for numbers, wrong lengths are errors) before anything is done; every answer is a JSON object
with ``"ok"``, and an error is ``{"ok": false, "error": "one line"}``.
"""

from __future__ import annotations

import json
import math
from typing import Any

from contiplan.errors import ContiplanError, InvalidInputError
from contiplan.serving.session import Session, SessionStep

# Largest request accepted, bytes; the socket drops a larger one (and disconnects its sender).
MAX_MESSAGE_BYTES = 1 << 20
# Most path points one step_many request may take (it holds the server for that long).
MAX_TARGETS_PER_REQUEST = 10_000

# The fields each operation takes, besides "op" and "id".
OPERATIONS: dict[str, frozenset[str]] = {
    "reset": frozenset({"config"}),
    "step": frozenset({"target"}),
    "step_many": frozenset({"targets", "resample"}),
    "state": frozenset(),
    "setpoints": frozenset({"cycles"}),
    "record": frozenset({"out"}),
    "close": frozenset(),
}


class ProtocolError(InvalidInputError):
    """A request that is not valid JSON, or not a valid operation."""


def _no_constants(name: str) -> float:
    raise ProtocolError(f"{name} is not a number this protocol takes (finite numbers only)")


def decode_request(payload: bytes) -> dict[str, Any]:
    """The request object of a frame, checked for its operation and fields.

    Raises:
        ProtocolError: Not UTF-8 JSON, not an object, an unknown operation or field.
    """
    if len(payload) > MAX_MESSAGE_BYTES:
        raise ProtocolError(f"a request is at most {MAX_MESSAGE_BYTES} bytes")
    try:
        request = json.loads(payload.decode("utf-8"), parse_constant=_no_constants)
    except UnicodeDecodeError:
        raise ProtocolError("a request is a JSON object in UTF-8") from None
    except json.JSONDecodeError as exc:
        raise ProtocolError(f"malformed JSON: {exc.msg} at character {exc.pos}") from None
    except RecursionError:
        raise ProtocolError("malformed JSON: nested too deeply") from None
    if not isinstance(request, dict):
        raise ProtocolError('a request is a JSON object such as {"op": "state"}')
    op = request.get("op")
    if not isinstance(op, str) or op not in OPERATIONS:
        raise ProtocolError(
            f"unknown op {op!r:.40}: one of {', '.join(OPERATIONS)}"
            if op is not None
            else 'a request needs an "op"'
        )
    unknown = sorted(set(request) - OPERATIONS[op] - {"op", "id"})
    if unknown:
        raise ProtocolError(f"{op} takes no field {', '.join(repr(u)[:40] for u in unknown)}")
    ident = request.get("id")
    if ident is not None and (
        isinstance(ident, bool) or not isinstance(ident, int | str) or len(str(ident)) > 64
    ):
        raise ProtocolError("id is an integer or a string of at most 64 characters")
    return request


def step_reply(step: SessionStep, actuator_names: tuple[str, ...]) -> dict[str, Any]:
    """The JSON object of one step (the ``step`` answer without ``ok``)."""
    return {
        "step": step.step,
        "config": step.config.tolist(),
        "tip_error_mm": step.tip_error_mm,
        "deviation_mm": step.deviation_mm,
        "clearance_mm": step.clearance_mm,
        "actuators": dict(zip(actuator_names, step.actuators.tolist(), strict=True)),
        "outcome": step.outcome.name.lower(),
        "limits": [{"segment": segment, "limit": limit} for segment, limit in step.limits],
        "outside_limits": list(step.outside_limits),
    }


def state_reply(session: Session) -> dict[str, Any]:
    """The JSON object of a session's state (the ``state`` and ``reset`` answers)."""
    config = session.config
    error = session.error_mm
    return {
        "step": session.steps,
        "config": config.tolist(),
        "actuators": dict(
            zip(session.actuator_names, session.actuators(config).tolist(), strict=True)
        ),
        "last_point": session.last_point.tolist(),
        "error_mm": None if math.isnan(error) else error,
        "robot": session.robot.name,
        "planner": session.planner.name,
        "step_mm": session.step_mm,
    }


def apply(session: Session, request: dict[str, Any]) -> dict[str, Any]:
    """Carry out a decoded request other than ``record`` and ``close`` on ``session``.

    Raises:
        ContiplanError: The request's values are invalid (nothing was done).
    """
    op = request["op"]
    if op == "step":
        if "target" not in request:
            raise ProtocolError('step needs "target": [x, y, z]')
        return step_reply(session.step(request["target"]), session.actuator_names)
    if op == "step_many":
        targets = request.get("targets")
        resample = request.get("resample", False)
        if not isinstance(resample, bool):
            raise ProtocolError("resample is true or false")
        if not isinstance(targets, list) or not targets:
            raise ProtocolError('step_many needs "targets": [[x, y, z], ...]')
        if len(targets) > MAX_TARGETS_PER_REQUEST:
            raise ProtocolError(f"step_many takes at most {MAX_TARGETS_PER_REQUEST} targets")
        points = session.resampled(targets) if resample else targets
        if len(points) > MAX_TARGETS_PER_REQUEST:
            raise ProtocolError(
                f"the targets resample to {len(points)} path points; "
                f"at most {MAX_TARGETS_PER_REQUEST} a request"
            )
        names = session.actuator_names
        return {"steps": [step_reply(s, names) for s in session.step_many(points)]}
    if op == "reset":
        session.reset(request.get("config"))
        return state_reply(session)
    if op == "state":
        return state_reply(session)
    if op == "setpoints":
        points = session.setpoints(request.get("cycles", 1))
        return {
            "names": list(session.actuator_names),
            "positions": [p.positions.tolist() for p in points],
            "velocities": [p.velocities.tolist() for p in points],
            "accelerations": [p.accelerations.tolist() for p in points],
            "reached": [bool(p.reached) for p in points],
        }
    raise ProtocolError(f"{op} is handled by the server")  # pragma: no cover


def encode_reply(reply: dict[str, Any]) -> bytes:
    """A reply as UTF-8 JSON; non-finite numbers become null."""
    try:
        return json.dumps(reply, allow_nan=False).encode("utf-8")
    except ValueError:
        from contiplan.io import _json_ready

        return json.dumps(_json_ready(reply), allow_nan=False).encode("utf-8")


def error_reply(error: BaseException | str, ident: object = None) -> dict[str, Any]:
    """``{"ok": false, "error": "one line"}`` (with the request's id when it had one)."""
    text = str(error) if isinstance(error, ContiplanError | str) else f"internal error: {error!r}"
    line = " ".join(text.split())[:500] or "error"
    reply: dict[str, Any] = {"ok": False, "error": line}
    if ident is not None:
        reply["id"] = ident
    return reply
