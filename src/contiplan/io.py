"""Reading and writing result files, atomically (a reader never sees a half-written file)."""

from __future__ import annotations

import json
import math
import os
import tempfile
from pathlib import Path
from typing import Any

from contiplan.errors import FileFormatError
from contiplan.planners.base import RESULT_FORMAT, TrackResult
from contiplan.planners.outcome import Stop


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder and a rename.

    Missing parent folders are created. On any failure the target is left as it was.
    """
    target = Path(path)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        handle, temporary = tempfile.mkstemp(
            dir=target.parent, prefix=f".{target.name}.", suffix=".tmp"
        )
    except OSError as exc:
        raise FileFormatError(f"cannot write {target}: {exc.strerror or exc}") from None
    try:
        # mkstemp creates 0600 files; give the result the permissions a plain open() would
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(temporary, 0o666 & ~umask)
        with os.fdopen(handle, "wb") as stream:
            stream.write(data)
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(temporary, target)
    except BaseException as exc:
        Path(temporary).unlink(missing_ok=True)
        if isinstance(exc, OSError):
            raise FileFormatError(f"cannot write {target}: {exc.strerror or exc}") from None
        raise


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """Write UTF-8 ``text`` to ``path`` atomically (see :func:`atomic_write_bytes`)."""
    atomic_write_bytes(path, text.encode("utf-8"))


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
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise FileFormatError(f"cannot read result file {path}: {exc.strerror or exc}") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise FileFormatError(f"result file {path} is not valid JSON: {exc}") from None
    if not isinstance(data, dict) or data.get("format") != RESULT_FORMAT:
        found = data.get("format") if isinstance(data, dict) else None
        raise FileFormatError(
            f"result file {path} is not a {RESULT_FORMAT} file (format: {found!r})"
        )
    result_stop(data, str(path))
    return data
