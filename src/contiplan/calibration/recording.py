"""Recordings: CSV files of actuator positions and measured tip positions, row by row in time.

Columns (a header row, then one row per sample, in time order):

- ``time_s``: time in s (increasing is not required; rows are used in file order);
- ``label`` (optional): the pattern a row belongs to (``..._hold`` rows are transitions);
- one column per actuator, named as in the robot description (``seg{i}_tendon{j}``): the
  position in mm from ``C_init`` (a pulled tendon is negative);
- ``tip_x, tip_y, tip_z``: measured tip (marker) position in mm, in the measurement frame
  (needed to calibrate, not to predict).

Other names can be mapped with ``columns={"OLD": "NEW"}`` (``--columns OLD=NEW,...``), and the
sign of some columns flipped (``--flip NAME,...``, after renaming; ``actuators`` flips every
actuator column: servo displacements where a pull is positive).
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import NamedTuple

import numpy as np

from contiplan.errors import RecordingError
from contiplan.io import atomic_write_text
from contiplan.safe_io import read_input_text

TIP_COLUMNS = ("tip_x", "tip_y", "tip_z")


class Recording(NamedTuple):
    """One recording, m rows.

    Attributes:
        time_s: (m,) time in s.
        labels: m pattern labels ("" where the file has no ``label`` column).
        positions: (m, a) actuator positions in mm, columns in the robot's actuator order.
        tips: (m, 3) measured tip positions in mm, or None when the file has none.
        names: The actuator names, length a.
    """

    time_s: np.ndarray
    labels: tuple[str, ...]
    positions: np.ndarray
    tips: np.ndarray | None
    names: tuple[str, ...]


def parse_columns(text: str) -> dict[str, str]:
    """``OLD=NEW,OLD=NEW`` -> ``{OLD: NEW}``; raises RecordingError when malformed."""
    mapping: dict[str, str] = {}
    for item in filter(None, (part.strip() for part in text.split(","))):
        old, sep, new = item.partition("=")
        if not sep or not old.strip() or not new.strip():
            raise RecordingError(f"--columns entries must be OLD=NEW, got {item!r}")
        mapping[old.strip()] = new.strip()
    return mapping


def read_recording(
    path: str | Path,
    names: Sequence[str],
    *,
    columns: Mapping[str, str] | None = None,
    flip: Sequence[str] = (),
    tips: bool = True,
) -> Recording:
    """Read a recording CSV for a robot with actuators ``names``.

    Args:
        path: The CSV file.
        names: Actuator names in the robot's order (``ActuatorMap.names``).
        columns: Renames applied to the header first, ``{OLD: NEW}``.
        flip: Columns (after renaming) whose sign is flipped; ``"actuators"`` means all.
        tips: Whether ``tip_x, tip_y, tip_z`` are required (calibration) or optional.

    Raises:
        RecordingError: A column is missing, unknown or given twice; a number is malformed or
            not finite; the file has no rows.
        FileFormatError: The file cannot be read.
    """
    path = Path(path)
    # regular files only, under a size cap, never blocking (docs/robustness.md)
    text = read_input_text(path, "recording")
    try:
        rows = list(csv.reader(io.StringIO(text, newline="")))
    except csv.Error as exc:
        raise RecordingError(f"recording {path} is not a CSV file: {exc}") from None
    if not rows:
        raise RecordingError(f"recording {path} is empty")
    columns = dict(columns or {})
    header = [columns.get(h.strip(), h.strip()) for h in rows[0]]
    unknown_renames = set(columns) - {h.strip() for h in rows[0]}
    if unknown_renames:
        raise RecordingError(
            f"recording {path}: --columns names {', '.join(sorted(unknown_renames))}, "
            "which the header does not have"
        )
    expected = ["time_s", *names, *TIP_COLUMNS]
    allowed = {*expected, "label"}
    for name in header:
        if name not in allowed:
            raise RecordingError(
                f"recording {path}: unknown column {name!r} (expected time_s, label, "
                f"{', '.join(names)}, {', '.join(TIP_COLUMNS)}; rename with --columns OLD=NEW)"
            )
        if header.count(name) > 1:
            raise RecordingError(f"recording {path}: column {name!r} appears twice")
    required = expected if tips else expected[: 1 + len(names)]
    missing = [name for name in required if name not in header]
    if missing:
        raise RecordingError(f"recording {path}: missing column(s) {', '.join(missing)}")
    flipped = set(names) if "actuators" in flip else set()
    flipped |= {f for f in flip if f != "actuators"}
    bad_flip = flipped - set(header)
    if bad_flip:
        raise RecordingError(f"--flip names {', '.join(sorted(bad_flip))}, not a column")
    body = rows[1:]
    if not body:
        raise RecordingError(f"recording {path} has a header but no rows")
    numeric = [name for name in expected if name in header]
    index = {name: header.index(name) for name in header}
    values = np.empty((len(body), len(numeric)))
    for r, row in enumerate(body, start=2):
        if len(row) != len(header):
            raise RecordingError(
                f"recording {path}, line {r}: {len(row)} fields, the header has {len(header)}"
            )
        for c, name in enumerate(numeric):
            text = row[index[name]].strip()
            try:
                number = float(text)
            except ValueError:
                raise RecordingError(
                    f"recording {path}, line {r}, column {name}: not a number: {text!r}"
                ) from None
            if not math.isfinite(number):
                raise RecordingError(
                    f"recording {path}, line {r}, column {name}: not finite: {text!r}"
                )
            values[r - 2, c] = -number if name in flipped else number
    table = {name: values[:, c] for c, name in enumerate(numeric)}
    labels = (
        tuple(row[index["label"]].strip() for row in body)
        if "label" in index
        else ("",) * len(body)
    )
    has_tips = all(name in table for name in TIP_COLUMNS)
    return Recording(
        time_s=table["time_s"],
        labels=labels,
        positions=np.stack([table[name] for name in names], axis=1),
        tips=np.stack([table[name] for name in TIP_COLUMNS], axis=1) if has_tips else None,
        names=tuple(names),
    )  # fmt: skip


def _csv_text(header: list[str], labels: Sequence[str], numbers: np.ndarray) -> str:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(header)
    for label, row in zip(labels, numbers, strict=True):
        writer.writerow([repr(float(row[0])), label, *(repr(float(v)) for v in row[1:])])
    return buffer.getvalue()


def write_recording(path: str | Path, recording: Recording) -> None:
    """Write a recording as CSV (atomically), in the format :func:`read_recording` reads."""
    header = ["time_s", "label", *recording.names]
    blocks = [recording.time_s[:, None], recording.positions]
    if recording.tips is not None:
        header += list(TIP_COLUMNS)
        blocks.append(recording.tips)
    atomic_write_text(path, _csv_text(header, recording.labels, np.hstack(blocks)))


def write_tips(
    path: str | Path, recording: Recording, tips: np.ndarray, joints: np.ndarray | None = None
) -> None:
    """Write predicted tips (m, 3) as CSV (atomically): ``time_s, label, tip_x, tip_y, tip_z``.

    With ``joints`` (m, n+1, 3), the columns ``p{k}_x, p{k}_y, p{k}_z`` (k = 0..n) follow.
    """
    header = ["time_s", "label", *TIP_COLUMNS]
    blocks = [recording.time_s[:, None], tips]
    if joints is not None:
        header += [f"p{k}_{axis}" for k in range(joints.shape[1]) for axis in "xyz"]
        blocks.append(joints.reshape(joints.shape[0], -1))
    atomic_write_text(path, _csv_text(header, recording.labels, np.hstack(blocks)))
