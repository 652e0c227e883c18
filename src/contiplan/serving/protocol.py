"""The JSON protocol of ``contiplan serve``: one JSON object a frame each way (docs/serving.md).

Requests are checked strictly (unknown operations and fields, NaN and infinities, booleans
for numbers, wrong lengths are errors) before anything is done; every answer is a JSON object
with ``"ok"``, and an error is ``{"ok": false, "error": "one line"}``.

Replies are written as ``json.dumps`` writes them (``", "`` and ``": "`` between items, so a
client that looks for ``"ok": true`` finds it). A step reply, the one a controller asks for at
every cycle, is written by :class:`StepEncoder` from parts: its floats by msgspec when it is
installed (a shortest round-trip form, several times faster than ``float.__repr__``; the same
numbers, an exponent spelled ``1e-9`` instead of ``1e-09``), else by ``json.dumps``.
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np

from contiplan.errors import ContiplanError, InvalidInputError
from contiplan.planners.outcome import Outcome
from contiplan.serving.session import Session, SessionStep, check_targets

try:
    from msgspec.json import Decoder as _FastDecoder
    from msgspec.json import encode as _fast_encode
except ImportError:  # pragma: no cover - msgspec comes with the serve extra
    _FastDecoder = _fast_encode = None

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


# The fields each operation accepts, "op" and "id" included.
_FIELDS = {op: fields | {"op", "id"} for op, fields in OPERATIONS.items()}


class ProtocolError(InvalidInputError):
    """A request that is not valid JSON, or not a valid operation."""


def _no_constants(name: str) -> float:
    raise ProtocolError(f"{name} is not a number this protocol takes (finite numbers only)")


# Made once: json.loads with an option builds a decoder at every call.
_DECODER = json.JSONDecoder(parse_constant=_no_constants)
# msgspec's decoder, several times faster, decodes what json decodes to the same objects and
# refuses the rest (NaN, infinities, numbers out of a float's range, lone surrogates, ...);
# json then decodes what it refused, as before.
_fast_decode = None if _FastDecoder is None else _FastDecoder().decode


def _slow_decode(payload: bytes) -> Any:
    """``payload`` decoded by json, with a ProtocolError for what json refuses."""
    try:
        return _DECODER.decode(payload.decode("utf-8"))
    except UnicodeDecodeError:
        raise ProtocolError("a request is a JSON object in UTF-8") from None
    except json.JSONDecodeError as exc:
        raise ProtocolError(f"malformed JSON: {exc.msg} at character {exc.pos}") from None
    except RecursionError:
        raise ProtocolError("malformed JSON: nested too deeply") from None
    except ValueError as exc:  # an integer of more digits than int() takes
        raise ProtocolError(f"malformed JSON: {exc}") from None


def decode_request(payload: bytes) -> dict[str, Any]:
    """The request object of a frame, checked for its operation and fields.

    Raises:
        ProtocolError: Not UTF-8 JSON, not an object, an unknown operation or field.
    """
    if len(payload) > MAX_MESSAGE_BYTES:
        raise ProtocolError(f"a request is at most {MAX_MESSAGE_BYTES} bytes")
    if _fast_decode is not None:
        try:
            request = _fast_decode(payload)
        except Exception:
            request = _slow_decode(payload)  # for json's verdict and its message
    else:
        request = _slow_decode(payload)
    if not isinstance(request, dict):
        raise ProtocolError('a request is a JSON object such as {"op": "state"}')
    op = request.get("op")
    if not isinstance(op, str) or op not in OPERATIONS:
        raise ProtocolError(
            f"unknown op {op!r:.40}: one of {', '.join(OPERATIONS)}"
            if op is not None
            else 'a request needs an "op"'
        )
    if not request.keys() <= _FIELDS[op]:
        unknown = sorted(set(request) - _FIELDS[op])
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


def step_many_targets(session: Session, request: dict[str, Any]) -> np.ndarray:
    """The path points (m, 3), mm, a ``step_many`` request asks ``session`` to take, each
    checked (and resampled first with ``"resample": true``).

    Raises:
        ProtocolError: No targets, more than MAX_TARGETS_PER_REQUEST, a bad ``resample``.
        ConfigurationError: A target is not three finite numbers.
    """
    targets = request.get("targets")
    resample = request.get("resample", False)
    if not isinstance(resample, bool):
        raise ProtocolError("resample is true or false")
    if not isinstance(targets, list) or not targets:
        raise ProtocolError('step_many needs "targets": [[x, y, z], ...]')
    if len(targets) > MAX_TARGETS_PER_REQUEST:
        raise ProtocolError(f"step_many takes at most {MAX_TARGETS_PER_REQUEST} targets")
    points = session.resampled(targets) if resample else check_targets(targets)
    if len(points) > MAX_TARGETS_PER_REQUEST:
        raise ProtocolError(
            f"the targets resample to {len(points)} path points; "
            f"at most {MAX_TARGETS_PER_REQUEST} a request"
        )
    return points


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
    """Carry out a decoded ``reset``, ``state`` or ``setpoints`` request on ``session`` (the
    server answers the others itself).

    Raises:
        ContiplanError: The request's values are invalid (nothing was done).
    """
    op = request["op"]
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


def ok_reply(fields: bytes, ident: object = None) -> bytes:
    """``{"ok": true, FIELDS}`` (and the request's id), as :func:`encode_reply` writes it;
    ``fields`` are encoded object members (``b'"a": 1, "b": 2'``, or empty; see
    :func:`encode_members`)."""
    if ident is None:
        tail = b"}"
    elif type(ident) is int:  # what json.dumps writes, without its encoder's set-up
        tail = b', "id": %d}' % ident
    else:
        tail = b', "id": ' + json.dumps(ident).encode("utf-8") + b"}"
    return b'{"ok": true' + (b", " + fields if fields else b"") + tail


def encode_members(reply: dict[str, Any]) -> bytes:
    """The members of an object as :func:`encode_reply` writes them (without the braces)."""
    return encode_reply(reply)[1:-1]


def _float_list(values: list[float]) -> bytes:
    # msgspec writes "[1.0,2.0]"; a float list holds no other comma
    return _fast_encode(values).replace(b",", b", ")


# An outcome's JSON spelling (an enum member's name is looked up by a descriptor each time).
_OUTCOME_NAMES = {outcome: outcome.name.lower().encode("ascii") for outcome in Outcome}


class StepEncoder:
    """Writes step objects for a session's actuator names (their JSON keys made once).

    ``encode(step)`` is ``encode_reply(step_reply(step, names))``, the same members and the
    same numbers (tested), built from parts.
    """

    def __init__(self, actuator_names: tuple[str, ...]) -> None:
        self.names = actuator_names
        self._keys = [json.dumps(name).encode("utf-8") + b": " for name in actuator_names]

    def members(self, step: SessionStep) -> bytes:
        """The step object's members, without the braces."""
        if _fast_encode is None:
            return encode_members(step_reply(step, self.names))
        number = _fast_encode
        if self._keys:
            values = _float_list(step.actuators.tolist())[1:-1].split(b", ")
            pairs = zip(self._keys, values, strict=True)
            actuators = b"{" + b", ".join(key + value for key, value in pairs) + b"}"
        else:
            actuators = b"{}"
        rare = (
            b'"limits": [], "outside_limits": []'
            if not step.limits and not step.outside_limits
            else encode_members({
                "limits": [{"segment": segment, "limit": limit} for segment, limit in step.limits],
                "outside_limits": list(step.outside_limits),
            })
        )  # fmt: skip
        return b"".join((
            b'"step": ', b"%d" % step.step,
            b', "config": ', _float_list(step.config.tolist()),
            b', "tip_error_mm": ', number(step.tip_error_mm),
            b', "deviation_mm": ', number(step.deviation_mm),
            b', "clearance_mm": ', number(step.clearance_mm),
            b', "actuators": ', actuators,
            b', "outcome": "', _OUTCOME_NAMES[step.outcome],
            b'", ', rare,
        ))  # fmt: skip

    def encode(self, step: SessionStep) -> bytes:
        """The step object ``{"step": ..., ...}``."""
        return b"{" + self.members(step) + b"}"


def error_reply(error: BaseException | str, ident: object = None) -> dict[str, Any]:
    """``{"ok": false, "error": "one line"}`` (with the request's id when it had one)."""
    text = str(error) if isinstance(error, ContiplanError | str) else f"internal error: {error!r}"
    line = " ".join(text.split())[:500] or "error"
    reply: dict[str, Any] = {"ok": False, "error": line}
    if ident is not None:
        reply["id"] = ident
    return reply
