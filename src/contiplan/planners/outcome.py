"""Outcomes as data: what became of a planner step, and where and why a tracking run stopped.

A step's :class:`Outcome` follows from its tip error and the per-segment ``LIMIT_*`` bit masks
of :mod:`contiplan.kinematics.arcfit`: the tip on the point is :attr:`Outcome.OK` (whatever
limits the shape sits on), a miss with a limit active is :attr:`Outcome.LIMIT`, a miss with
none is :attr:`Outcome.NOT_CONVERGED`. :attr:`Outcome.BLOCKED` comes from the run, not the
planner: the next path point lies inside an obstacle. A run that stopped early records a
:class:`Stop`; result files write it as the ``stop`` object (``docs/conventions.md``, result
file format).
"""

from __future__ import annotations

import enum
from collections.abc import Mapping
from typing import Any, NamedTuple

import numpy as np

from contiplan.errors import FileFormatError
from contiplan.kinematics.arcfit import LIMIT_NAMES, limit_names


class Outcome(enum.IntEnum):
    """What became of a step (or why a run stopped); JSON spelling ``outcome.name.lower()``."""

    OK = 0
    """The tip reached the path point."""
    LIMIT = 1
    """A length or bending limit kept the tip off the point."""
    NOT_CONVERGED = 2
    """The tip missed the point with no limit active."""
    BLOCKED = 3
    """The next path point lies inside an obstacle (the run stops before it)."""

    @property
    def label(self) -> str:
        """The JSON spelling: ``"ok"``, ``"limit"``, ``"not_converged"``, ``"blocked"``."""
        return self.name.lower()

    @classmethod
    def from_label(cls, label: object) -> Outcome:
        """The outcome spelt ``label`` in a file; FileFormatError for anything else."""
        if isinstance(label, str) and label.upper() in cls.__members__:
            return cls[label.upper()]
        raise FileFormatError(
            f"unknown outcome {label!r}: one of {', '.join(o.label for o in cls)}"
        )


def step_outcome(tip_error_mm: float, tolerance_mm: float, limit_flags: np.ndarray) -> Outcome:
    """The outcome of a step with tip error ``tip_error_mm`` (mm) and ``limit_flags`` (n,).

    A NaN tip error is a miss.
    """
    if tip_error_mm <= tolerance_mm:
        return Outcome.OK
    return Outcome.LIMIT if limit_flags.any() else Outcome.NOT_CONVERGED


class SegmentLimit(NamedTuple):
    """One limit a segment sits on.

    Attributes:
        segment: Segment number, 1-based (1 at the base).
        limit: ``"length_min"``, ``"length_max"`` or ``"theta_max"``.
    """

    segment: int
    limit: str


def segment_limits(limit_flags: np.ndarray) -> tuple[SegmentLimit, ...]:
    """The limits set in per-segment ``LIMIT_*`` bit masks (n,), base segment first."""
    return tuple(
        SegmentLimit(i + 1, name)
        for i, flags in enumerate(np.asarray(limit_flags).tolist())
        for name in limit_names(flags)
    )


def describe_limits(limit_flags: np.ndarray) -> str:
    """Prose for people: ``"segment 2 at length_max, segment 3 at length_min and theta_max"``."""
    return ", ".join(
        f"segment {i + 1} at {' and '.join(limit_names(flags))}"
        for i, flags in enumerate(np.asarray(limit_flags).tolist())
        if flags
    )


_LIMIT_LABELS = frozenset(LIMIT_NAMES.values())


class Stop(NamedTuple):
    """Where and why a tracking run stopped before the end of its path.

    Attributes:
        step: 1-based index ``k`` of the path point ``Q_k`` where the run stopped (for
            :attr:`Outcome.BLOCKED` the point it did not step to; else the step that missed).
        reason: Why (never :attr:`Outcome.OK`).
        limits: The limits active at that step (empty when none, and for a blocked point).
    """

    step: int
    reason: Outcome
    limits: tuple[SegmentLimit, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        """The result file's ``stop``: ``{"step", "reason", "limits": [{segment, limit}]}``."""
        return {
            "step": self.step,
            "reason": self.reason.label,
            "limits": [{"segment": s.segment, "limit": s.limit} for s in self.limits],
        }

    @classmethod
    def from_dict(cls, data: object) -> Stop | None:
        """A stop from a result file's ``stop`` value (None for null); FileFormatError if bad."""
        if data is None:
            return None
        try:
            if not isinstance(data, Mapping):
                raise TypeError
            step = data["step"]
            if isinstance(step, bool) or not isinstance(step, int) or step < 1:
                raise TypeError
            reason = Outcome.from_label(data["reason"])
            limits = []
            for entry in data.get("limits", []):
                segment, limit = entry["segment"], entry["limit"]
                if isinstance(segment, bool) or not isinstance(segment, int) or segment < 1:
                    raise TypeError
                if limit not in _LIMIT_LABELS:
                    raise TypeError
                limits.append(SegmentLimit(segment, limit))
        except (TypeError, KeyError):
            raise FileFormatError(
                f"invalid stop object {data!r}: expected "
                '{"step": k >= 1, "reason": ..., "limits": [{"segment": i >= 1, "limit": ...}]}'
            ) from None
        if reason is Outcome.OK:
            raise FileFormatError("a stop object's reason cannot be 'ok'")
        return cls(step, reason, tuple(limits))
