"""The file rules of contiplan.safe_io: output rule, bounded regular-file input, checked .npz."""

from __future__ import annotations

import io
import os
import zipfile

import numpy as np
import pytest

from contiplan.errors import FileFormatError
from contiplan.safe_io import (
    ArrayHeader,
    atomic_write_text,
    check_output_dir,
    check_output_file,
    json_depth_exceeds,
    parse_json,
    read_input_bytes,
    read_input_text,
    read_npz,
)


def _npz(tmp_path, members: dict[str, bytes], name: str = "a.npz"):
    target = tmp_path / name
    with zipfile.ZipFile(target, "w") as archive:
        for member, data in members.items():
            archive.writestr(member, data)
    return target


def _npy(array: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    np.lib.format.write_array(buffer, np.asarray(array), allow_pickle=False)
    return buffer.getvalue()


def _meta(text: str = '{"format": "x"}') -> bytes:
    return _npy(np.array(text))


def test_output_rule_accepts_regular_files_and_new_paths(tmp_path):
    """A regular file and a path in a folder yet to be made pass; the Path comes back."""
    existing = tmp_path / "a.json"
    existing.write_text("x")
    assert check_output_file(existing) == existing
    assert check_output_file(tmp_path / "new" / "deeper" / "b.json").name == "b.json"
    assert check_output_dir(tmp_path) == tmp_path
    assert check_output_dir(tmp_path / "fresh") == tmp_path / "fresh"


def test_output_rule_refuses_special_files_links_and_folders(tmp_path):
    """A FIFO, a directory, a symlink (live or dangling) and a path under a file are refused."""
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    plain = tmp_path / "plain"
    plain.write_text("keep")
    live = tmp_path / "live"
    live.symlink_to(plain)
    dangling = tmp_path / "dangling"
    dangling.symlink_to(tmp_path / "nowhere")
    for target in (fifo, tmp_path, live, dangling, plain / "below.json"):
        with pytest.raises(FileFormatError):
            check_output_file(target)
        with pytest.raises(FileFormatError):
            atomic_write_text(target, "new")
    with pytest.raises(FileFormatError, match="not a directory"):
        check_output_dir(plain)
    assert plain.read_text() == "keep"
    assert fifo.exists() and live.is_symlink()


def test_input_rule_reads_regular_files_and_links_to_them(tmp_path):
    """Regular files are read whole; a symlink to one is followed."""
    target = tmp_path / "a.txt"
    target.write_text("héllo")
    link = tmp_path / "link"
    link.symlink_to(target)
    assert read_input_text(link, "robot file") == "héllo"
    assert read_input_bytes(target, "robot file") == "héllo".encode()


def test_input_rule_refuses_fifos_folders_oversize_and_binary(tmp_path):
    """A FIFO is refused at once (no writer, no blocking); a folder, a file over the cap too."""
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    big = tmp_path / "big"
    big.write_bytes(b"x" * 101)
    binary = tmp_path / "bin"
    binary.write_bytes(b"\xff\xfe\x00")
    with pytest.raises(FileFormatError, match="FIFO"):
        read_input_text(fifo, "path file")
    with pytest.raises(FileFormatError, match="directory"):
        read_input_text(tmp_path, "path file")
    with pytest.raises(FileFormatError, match="100-byte limit"):
        read_input_bytes(big, "path file", max_bytes=100)
    with pytest.raises(FileFormatError, match="UTF-8"):
        read_input_text(binary, "path file")
    with pytest.raises(FileFormatError, match="no such file"):
        read_input_text(tmp_path / "missing", "path file")


def test_json_depth_is_bounded_without_recursion():
    """Deep nesting (100,000 levels) is a FileFormatError, not a RecursionError."""
    assert not json_depth_exceeds([[1], {"a": [2]}], 3)
    assert json_depth_exceeds([[[1]]], 2)
    with pytest.raises(FileFormatError, match="deeper"):
        parse_json("[" * 100_000 + "]" * 100_000, "x")
    with pytest.raises(FileFormatError, match="deeper"):
        parse_json("[" * 65 + "]" * 65, "x")
    assert parse_json("[" * 64 + "]" * 64, "x") is not None
    with pytest.raises(FileFormatError, match="valid JSON"):
        parse_json('{"a": NaN}', "x")


def test_npz_round_trip_and_check_sees_headers_before_loading(tmp_path):
    """The arrays come back equal; ``check`` gets each header's shape and dtype first."""
    values = np.arange(6.0).reshape(2, 3)
    target = _npz(tmp_path, {"a.npy": _npy(values), "metadata.npy": _meta()})
    seen = {}
    arrays, metadata = read_npz(target, "model file", lambda h, m: seen.update(h, meta=m))
    np.testing.assert_array_equal(arrays["a"], values)
    assert arrays["a"].flags.writeable
    assert metadata == {"format": "x"}
    assert seen["a"] == ArrayHeader((2, 3), np.dtype(float), 48, False)

    def refuse(headers, metadata):
        raise FileFormatError("refused")

    with pytest.raises(FileFormatError, match="refused"):
        read_npz(target, "model file", refuse)


def test_npz_header_bomb_is_refused_before_allocation(tmp_path):
    """A 1 KB header claiming 10^12 floats is refused from its stored size, not loaded."""
    header = _npy(np.zeros(2))
    bomb = header.replace(b"(2,)", b"(1000000000000,)")
    target = _npz(tmp_path, {"a.npy": bomb, "metadata.npy": _meta()})
    with pytest.raises(FileFormatError, match="declares shape"):
        read_npz(target, "model file")


@pytest.mark.parametrize(
    "members",
    [
        {"a.npy": _npy(np.zeros(2))},  # no metadata
        {"a.npy": b"", "metadata.npy": b""},
        {"a.npy": _npy(np.zeros(2, dtype=[("x", "f8")])), "metadata.npy": _meta()},
        {"../a.npy": _npy(np.zeros(2)), "metadata.npy": _meta()},
        {"a.npy": _npy(np.zeros(2)), "metadata.npy": _meta("[1, 2]")},
        {"a.npy": _npy(np.zeros(2)), "metadata.npy": _npy(np.zeros(1))},
    ],
)
def test_npz_refuses_foreign_members(tmp_path, members):
    """No metadata, empty members, structured dtypes, odd names, non-object metadata."""
    with pytest.raises(FileFormatError):
        read_npz(_npz(tmp_path, members), "model file")
