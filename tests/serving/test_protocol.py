"""The protocol's encoders: the step encoder built from parts writes what json.dumps writes."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from contiplan.planners.outcome import Outcome, SegmentLimit
from contiplan.serving import protocol
from contiplan.serving.protocol import (
    ProtocolError,
    StepEncoder,
    decode_request,
    encode_members,
    encode_reply,
    ok_reply,
    step_reply,
)
from contiplan.serving.session import SessionStep

SPECIAL = [0.0, -0.0, 1e-9, 1.234567e-9, 1e16, 1e-300, 5e-324, 1.7976931348623157e308, math.pi,
           -2.5, 123456789.123456789, math.nan, math.inf, -math.inf]  # fmt: skip


def _random_step(rng: np.random.Generator, names: tuple[str, ...]) -> SessionStep:
    def number() -> float:
        if rng.random() < 0.3:
            return float(rng.choice(SPECIAL))
        return float(rng.normal() * 10.0 ** rng.integers(-8, 9))

    limits = tuple(
        SegmentLimit(int(rng.integers(1, 4)), str(rng.choice(["length_max", "theta_max"])))
        for _ in range(int(rng.integers(0, 3)))
    )
    outside = tuple(name for name in names if rng.random() < 0.2)
    return SessionStep(
        step=int(rng.integers(0, 10**9)), target=np.zeros(3),
        config=np.array([number() for _ in range(9)]),
        actuators=np.array([number() for _ in names]), tip_error_mm=number(),
        deviation_mm=number(), clearance_mm=None if rng.random() < 0.5 else number(),
        outcome=Outcome(int(rng.integers(0, 4))), limits=limits, outside_limits=outside,
    )  # fmt: skip


def _finite_or_none(value: object) -> object:
    """What a non-finite number becomes in a reply (null), recursively."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite_or_none(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_finite_or_none(v) for v in value]
    return value


@pytest.mark.parametrize(
    "names", [(), ("seg1_tendon1", "seg1_tendon2"), ('quote"d, name: {x}', "ünï", "a\\b")]
)
def test_step_encoder_writes_the_reference_reply(names):
    """For random steps (special floats, NaN and infinities, limits, odd actuator names), the
    encoder's bytes parse to exactly the object json.dumps writes for step_reply (floats bit for
    bit, non-finite as null), with the same key order and separators."""
    rng = np.random.default_rng(len(names))
    encoder = StepEncoder(names)
    for _ in range(2000):
        step = _random_step(rng, names)
        fast = encoder.encode(step)
        reference = encode_reply(step_reply(step, names))
        parsed = json.loads(fast)
        assert parsed == json.loads(reference)
        assert list(parsed) == list(json.loads(reference))
        assert parsed == _finite_or_none(step_reply(step, names))
        for value, original in zip(parsed["config"], step.config.tolist(), strict=True):
            assert value is None or math.copysign(1, value) == math.copysign(1, original)
        assert fast.startswith(b'{"step": ') and b', "outcome": "' in fast


def test_step_encoder_without_msgspec_is_the_reference(monkeypatch):
    step = _random_step(np.random.default_rng(3), ("a",))
    monkeypatch.setattr(protocol, "_fast_encode", None)
    assert StepEncoder(("a",)).encode(step) == encode_reply(step_reply(step, ("a",)))


@pytest.mark.parametrize("ident", [None, 7, -3, 10**30, "a", 'q"uote', "x" * 64])
def test_ok_reply_is_what_json_dumps_writes(ident):
    for fields in ({}, {"closed": True}, {"steps": [{"step": 1}, {"step": 2}]}):
        reply = {"ok": True, **fields}
        if ident is not None:
            reply["id"] = ident
        assert ok_reply(encode_members(fields), ident) == json.dumps(reply).encode()


def _decoded(payload: bytes) -> object:
    """What decode_request makes of ``payload``: the request, or the error's type and line."""
    try:
        return decode_request(payload)
    except ProtocolError as exc:
        return type(exc), str(exc)


EDGES = [
    b'{"op": "step", "target": [1.5, -2, 3e2], "id": 12}', b'{"op":"state","op":"reset"}',
    b'{"op": "step", "target": [1e400, 0, 0]}', b'{"op": "step", "target": [NaN, 0, 0]}',
    b'{"op": "step", "target": [-Infinity, 0, 0]}', b'{"op": "state", "id": "\\ud800"}',
    b'{"op": "state", "id": "\\ud83d\\ude00"}', b'{"op": "state", "id": "a\x01"}',
    b'\xef\xbb\xbf{"op": "state"}', b'{"op": "state"} x', b'[1,]', b'01', b'\xff', b"",
    b'{"op": "state", "id": ' + b"9" * 5000 + b"}", b'{"op": "state", "id": ' + b"9" * 40 + b"}",
    b'{"op": "step", "target": [' + b"9" * 400 + b", 0, 0]}", b"[" * 100_000,
    b' \t\n{"op": "state"}\r\n', b'{"op": "record", "out": "\\u0000"}', b"1.0e-400",
]  # fmt: skip


def test_fast_decoding_gives_what_json_gives(monkeypatch):
    """msgspec decodes a request to the same object (or the same error line) as json alone:
    edge cases of numbers, strings and nesting, then random JSON-like and random bytes."""
    rng = np.random.default_rng(7)
    alphabet = [*b'{}[]",:.-+eE0123456789 truefalsnul\\x\n"', 0xFF, 0xC3, 0xA9, 0x01]
    payloads = EDGES + [
        bytes(rng.choice(alphabet, size=int(rng.integers(1, 40))).tolist()) for _ in range(3000)
    ] + [rng.bytes(int(rng.integers(1, 40))) for _ in range(1000)] + [
        json.dumps({"op": "step", "target": rng.normal(size=3).tolist(), "id": k}).encode()
        for k in range(200)
    ]  # fmt: skip
    fast = [_decoded(payload) for payload in payloads]
    monkeypatch.setattr(protocol, "_fast_decode", None)
    slow = [_decoded(payload) for payload in payloads]
    for payload, a, b in zip(payloads, fast, slow, strict=True):
        assert repr(a) == repr(b), payload[:80]  # repr: NaN == NaN, -0.0 apart from 0.0
    assert sum(isinstance(answer, dict) for answer in slow) > 200
