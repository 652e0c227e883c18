"""Lazy imports of the optional drawing libraries, with one clear message when they are missing.

Figures are made as ``matplotlib.figure.Figure`` objects on an Agg canvas, never through
``pyplot``: no global backend switch, no display needed, nothing left open between calls.
"""

from __future__ import annotations

import math
import numbers
from types import ModuleType
from typing import Any

from contiplan.errors import InvalidInputError, MissingDependencyError

_HINT = "install the viz extra: pip install 'contiplan[viz]'"
# Resolutions accepted, dots per inch (600 dpi keeps the largest figure under 100 Mpixel).
DPI_RANGE = (10.0, 600.0)


def check_dpi(dpi: object) -> float:
    """A resolution in :data:`DPI_RANGE` (dots per inch); InvalidInputError otherwise."""
    low, high = DPI_RANGE
    if isinstance(dpi, bool) or not isinstance(dpi, numbers.Real) or not math.isfinite(dpi):
        raise InvalidInputError(f"dpi must be a finite number in [{low:g}, {high:g}], got {dpi!r}")
    if not low <= dpi <= high:
        raise InvalidInputError(f"dpi must be in [{low:g}, {high:g}], got {dpi:g}")
    return float(dpi)


def require_matplotlib() -> ModuleType:
    """The ``matplotlib`` package, or MissingDependencyError naming the extra."""
    try:
        import matplotlib
    except ImportError:
        raise MissingDependencyError(f"drawing figures needs matplotlib; {_HINT}") from None
    return matplotlib


def new_figure(width_in: float, height_in: float, dpi: float = 100.0) -> Any:
    """A fresh ``Figure`` (width x height inches) attached to an Agg canvas; dpi is checked."""
    dpi = check_dpi(dpi)
    require_matplotlib()
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=(width_in, height_in), dpi=dpi)
    FigureCanvasAgg(figure)
    return figure


def require_viser() -> ModuleType:
    """The ``viser`` package (browser 3D viewer), or MissingDependencyError naming the extra."""
    try:
        import viser
    except ImportError:
        raise MissingDependencyError(f"the 3D viewer needs viser; {_HINT}") from None
    return viser
