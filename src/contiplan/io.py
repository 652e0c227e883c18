"""Reading and writing result files, atomically (a reader never sees a half-written file).

The file rules (output only to a regular file or a new path, inputs only from size-capped
regular files) live in :mod:`contiplan.safe_io` and are re-exported here.
"""

from __future__ import annotations

import json
import math
import os
from typing import Any

from contiplan.errors import FileFormatError
from contiplan.planners.base import RESULT_FORMAT, TrackResult
from contiplan.planners.outcome import Stop
from contiplan.safe_io import (  # noqa: F401  (re-exported: the file rules live there)
    atomic_write_bytes,
    atomic_write_text,
    check_output_dir,
    check_output_file,
    parse_json,
    read_input_bytes,
    read_input_text,
)


def _json_ready(value: Any) -> Any:
    """Replace non-finite floats by None so the file is strict JSON."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _json_ready(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_ready(v) for v in value]
    return value


def write_json(path: str | os.PathLike, data: dict[str, Any]) -> None:
    """Write a JSON object atomically, non-finite numbers as null."""
    atomic_write_text(path, json.dumps(_json_ready(data), allow_nan=False) + "\n")


def write_result(path: str | os.PathLike, result: TrackResult) -> None:
    """Write a run as a ``contiplan.track/1`` JSON file, atomically."""
    write_json(path, result.to_dict())


def result_stop(data: dict[str, Any], source: str = "result") -> Stop | None:
    """The ``stop`` of a result object: None when the run completed or the file has no ``stop``
    (files written before it existed); FileFormatError when it is malformed."""
    try:
        return Stop.from_dict(data.get("stop"))
    except FileFormatError as exc:
        raise FileFormatError(f"result file {source}: {exc}") from None


def read_result(path: str | os.PathLike) -> dict[str, Any]:
    """Read a ``contiplan.track/1`` file; raises FileFormatError for anything else (including a
    malformed ``stop`` object; a file without one, as older versions wrote, is accepted)."""
    data = parse_json(read_input_text(path, "result file"), f"result file {path}")
    if not isinstance(data, dict) or data.get("format") != RESULT_FORMAT:
        found = data.get("format") if isinstance(data, dict) else None
        raise FileFormatError(
            f"result file {path} is not a {RESULT_FORMAT} file (format: {found!r})"
        )
    result_stop(data, str(path))
    return data
