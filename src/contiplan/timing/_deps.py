"""Lazy imports of toppra and ruckig, with one clear message when they are missing."""

from __future__ import annotations

from types import ModuleType

from contiplan.errors import MissingDependencyError

_HINT = "install the timing extra: pip install 'contiplan[timing]'"


def require_toppra() -> ModuleType:
    """The ``toppra`` package (time-optimal path parameterisation), logging quietened."""
    try:
        import toppra
    except ImportError:
        raise MissingDependencyError(f"time-optimal trajectories need toppra; {_HINT}") from None
    toppra.setup_logging("WARNING")
    return toppra


def require_ruckig() -> ModuleType:
    """The ``ruckig`` package (jerk-limited trajectories and online set-points)."""
    try:
        import ruckig
    except ImportError:
        raise MissingDependencyError(f"jerk-limited trajectories need ruckig; {_HINT}") from None
    return ruckig
