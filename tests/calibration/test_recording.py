"""Recording CSV files: the format, renames, sign flips and bad input."""

from __future__ import annotations

import numpy as np
import pytest

from contiplan.calibration import read_recording, write_recording
from contiplan.errors import RecordingError

from .synthetic import NAMES, pulls, recording, true_model

HEADER = "time_s,label," + ",".join(NAMES) + ",tip_x,tip_y,tip_z"


def _write(tmp_path, header: str, *rows: str):
    path = tmp_path / "rec.csv"
    path.write_text("\n".join([header, *rows]) + "\n")
    return path


def _row(label: str = "a", first: str = "0.5") -> str:
    return ",".join(["0.0", label, first, *["1.0"] * 8, "1", "2", "3"])


def test_write_then_read_gives_the_recording_back(tmp_path):
    rng = np.random.default_rng(0)
    original = recording(true_model(rng), pulls(rng, 5), 0.1, rng)
    write_recording(tmp_path / "r.csv", original)
    back = read_recording(tmp_path / "r.csv", NAMES)
    np.testing.assert_array_equal(back.positions, original.positions)
    np.testing.assert_array_equal(back.tips, original.tips)
    assert back.labels == original.labels


def test_columns_are_renamed_and_flipped(tmp_path):
    header = HEADER.replace("seg1_tendon1", "servo0").replace("label,", "")
    path = _write(tmp_path, header, _row().replace("a,", ""))
    got = read_recording(path, NAMES, columns={"servo0": "seg1_tendon1"}, flip=["actuators"])
    assert got.positions[0, 0] == -0.5 and got.positions[0, 1] == -1.0
    assert got.tips[0].tolist() == [1.0, 2.0, 3.0] and got.labels == ("",)
    only = read_recording(path, NAMES, columns={"servo0": "seg1_tendon1"}, flip=["tip_z"])
    assert only.positions[0, 0] == 0.5 and only.tips[0, 2] == -3.0


def test_tips_are_optional_for_prediction(tmp_path):
    header = ",".join(["time_s", *NAMES])
    path = _write(tmp_path, header, ",".join(["0", *["1"] * 9]))
    assert read_recording(path, NAMES, tips=False).tips is None
    with pytest.raises(RecordingError, match="missing column"):
        read_recording(path, NAMES)


@pytest.mark.parametrize(
    ("header", "row", "message"),
    [
        (HEADER.replace("seg2_tendon3,", ""), _row().replace("1.0,", "", 1), "missing column"),
        (HEADER.replace("seg2_tendon3", "seg2_tendon4"), _row(), "unknown column 'seg2_tendon4'"),
        (HEADER, _row(first="nan"), "not finite"),
        (HEADER, _row(first="pulled"), "not a number"),
        (HEADER, _row()[:-2], "fields"),
        (HEADER + ",tip_x", _row() + ",1", "twice"),
    ],
)
def test_bad_recordings_name_the_problem(tmp_path, header, row, message):
    with pytest.raises(RecordingError, match=message):
        read_recording(_write(tmp_path, header, row), NAMES)


def test_bad_renames_and_flips_are_refused(tmp_path):
    path = _write(tmp_path, HEADER, _row())
    with pytest.raises(RecordingError, match="does not have"):
        read_recording(path, NAMES, columns={"servo9": "seg1_tendon1"})
    with pytest.raises(RecordingError, match="not a column"):
        read_recording(path, NAMES, flip=["servo9"])
    with pytest.raises(RecordingError, match="no rows"):
        read_recording(_write(tmp_path, HEADER), NAMES)
