"""Safe file access: the output rule, bounded reads of regular files, checked ``.npz`` headers.

Every file contiplan reads or writes goes through this module (rules in docs/robustness.md):

- **Output rule** (:func:`check_output_file`, :func:`check_output_dir`): an output file is a
  regular file (replaced atomically) or a new path; a directory, a device node, a FIFO, a socket
  or a symbolic link (whatever it points to, dangling included) is refused before any work is
  done. An output folder is an existing directory (a link to one is written *into*, never
  replaced) or a new path.
- **Input rule** (:func:`open_input`, :func:`read_input_bytes`, :func:`read_input_text`): only
  regular files are read (a symbolic link is followed to one), opened with ``O_NONBLOCK`` and
  checked with ``fstat`` before the first read, so a FIFO or a device is refused at once instead
  of blocking or reading forever; each kind of file has a size cap (:data:`INPUT_LIMITS`).
- ``.npz`` archives (:func:`read_npz`) are checked member by member from their ``.npy`` headers
  before any array is allocated: plain numeric or text dtypes, a shape whose byte count equals
  the member's stored size, a total under the kind's cap, then a caller's check of the shapes
  against the metadata.
- JSON (:func:`parse_json`) is nested at most :data:`MAX_JSON_DEPTH` deep.

This module depends on nothing else in contiplan but the errors, so any module can use it.
"""

from __future__ import annotations

import json
import math
import os
import stat
import tempfile
import zipfile
import zlib
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any, NamedTuple

import numpy as np

from contiplan.errors import FileFormatError, InvalidInputError

_MIB = 1 << 20
# Largest file read per kind of input, bytes (docs/robustness.md lists them).
INPUT_LIMITS: dict[str, int] = {
    "robot file": 1 * _MIB,
    "scene file": 4 * _MIB,
    "path file": 64 * _MIB,
    "result file": 256 * _MIB,
    "model file": 16 * _MIB,
    "dataset": 2048 * _MIB,
    "dataset chunk": 64 * _MIB,
    "mesh file": 256 * _MIB,
    "recording": 64 * _MIB,
    "mesh index cache": 2048 * _MIB,
}
DEFAULT_INPUT_LIMIT = 64 * _MIB
# The arrays of an .npz may hold at most this many times the kind's file cap once inflated.
NPZ_EXPANSION = 8
# The metadata string of an .npz, bytes once inflated.
NPZ_METADATA_LIMIT = 4 * _MIB
MAX_JSON_DEPTH = 64
# dtype kinds an .npz member may have: bool, signed/unsigned int, float, unicode text.
_NPZ_KINDS = frozenset("biufU")


def _reason(exc: OSError) -> str:
    return exc.strerror or str(exc)


def _describe_mode(mode: int) -> str:
    if stat.S_ISDIR(mode):
        return "a directory"
    if stat.S_ISFIFO(mode):
        return "a FIFO"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    if stat.S_ISLNK(mode):
        return "a symbolic link"
    if stat.S_ISREG(mode):
        return "a regular file"
    return "not a regular file"


def check_file_name(path: str | os.PathLike, what: str) -> Path:
    """``path`` as a Path; FileFormatError when it is empty or holds a NUL byte."""
    name = os.fspath(path)
    if not name:
        raise FileFormatError(f"the {what} name is empty")
    if "\0" in str(name):
        raise FileFormatError(f"the {what} name {name!r:.60} holds a NUL byte")
    return Path(name)


def input_limit(kind: str) -> int:
    """The size cap in bytes of one kind of input file (``"robot file"``, ``"model file"``...)."""
    return INPUT_LIMITS.get(kind, DEFAULT_INPUT_LIMIT)


# ---------------------------------------------------------------------------------------------
# output


def check_output_file(path: str | os.PathLike, what: str = "output file") -> Path:
    """Apply the output rule to a file: a regular file or a new path; returns it as a Path.

    Raises:
        FileFormatError: ``path`` is a directory, a device, a FIFO, a socket or a symbolic link,
            or a parent of it is an existing non-directory.
    """
    target = check_file_name(path, what)
    try:
        mode = os.lstat(target).st_mode
    except FileNotFoundError:
        return _new_path(target, what)
    except OSError as exc:
        raise FileFormatError(f"cannot write {what} {target}: {_reason(exc)}") from None
    if stat.S_ISLNK(mode):
        raise FileFormatError(
            f"refusing to write {what} {target}: it is a symbolic link (give its target instead)"
        )
    if not stat.S_ISREG(mode):
        raise FileFormatError(
            f"refusing to write {what} {target}: it is {_describe_mode(mode)}, not a regular file"
        )
    return target


def check_output_dir(path: str | os.PathLike, what: str = "output folder") -> Path:
    """Apply the output rule to a folder: an existing directory (or a link to one) or a new path.

    Raises:
        FileFormatError: ``path`` exists and is not a directory, or a parent of it is not one.
    """
    target = check_file_name(path, what)
    try:
        mode = os.stat(target).st_mode
    except FileNotFoundError:
        if os.path.lexists(target):
            raise FileFormatError(f"refusing to write {what} {target}: a dangling link") from None
        return _new_path(target, what)
    except OSError as exc:
        raise FileFormatError(f"cannot write {what} {target}: {_reason(exc)}") from None
    if not stat.S_ISDIR(mode):
        raise FileFormatError(
            f"refusing to write {what} {target}: it is {_describe_mode(mode)}, not a directory"
        )
    return target


def _new_path(target: Path, what: str) -> Path:
    """``target`` (absent) if its nearest existing ancestor is a directory it can be made in."""
    for parent in (target.parent, *target.parent.parents):
        if os.path.lexists(parent):
            if not parent.is_dir():
                raise FileFormatError(f"cannot write {what} {target}: {parent} is not a directory")
            break
    return target


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder and a rename.

    The output rule (:func:`check_output_file`) is applied first and again just before the
    rename. Missing parent folders are created. On any failure the target is left as it was.
    """
    target = check_output_file(path)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        handle, temporary = tempfile.mkstemp(
            dir=target.parent, prefix=f".{target.name}.", suffix=".tmp"
        )
    except OSError as exc:
        raise FileFormatError(f"cannot write {target}: {_reason(exc)}") from None
    try:
        # mkstemp creates 0600 files; give the result the permissions a plain open() would
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(temporary, 0o666 & ~umask)
        with os.fdopen(handle, "wb") as stream:
            stream.write(data)
            stream.flush()
            os.fsync(stream.fileno())
        check_output_file(target)  # the path may have changed while we wrote
        os.replace(temporary, target)
    except BaseException as exc:
        Path(temporary).unlink(missing_ok=True)
        if isinstance(exc, OSError):
            raise FileFormatError(f"cannot write {target}: {_reason(exc)}") from None
        raise


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """Write UTF-8 ``text`` to ``path`` atomically (see :func:`atomic_write_bytes`)."""
    atomic_write_bytes(path, text.encode("utf-8"))


# ---------------------------------------------------------------------------------------------
# input


def open_input(path: str | os.PathLike, kind: str, max_bytes: int | None = None) -> IO[bytes]:
    """Open a regular file for reading without ever blocking, size-checked; a binary stream.

    Args:
        path: The file (a symbolic link is followed; what it names must be a regular file).
        kind: What the file is, for messages and its cap (a key of :data:`INPUT_LIMITS`).
        max_bytes: Cap in bytes; default the kind's.

    Raises:
        FileFormatError: Missing, unreadable, not a regular file, or larger than the cap.
    """
    source = check_file_name(path, kind)
    cap = input_limit(kind) if max_bytes is None else max_bytes
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0)
    try:
        fd = os.open(source, flags | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        raise FileFormatError(f"cannot read {kind} {source}: no such file") from None
    except OSError as exc:
        raise FileFormatError(f"cannot read {kind} {source}: {_reason(exc)}") from None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            raise FileFormatError(
                f"cannot read {kind} {source}: it is {_describe_mode(info.st_mode)}, "
                "not a regular file"
            )
        if info.st_size > cap:
            raise FileFormatError(
                f"{kind} {source} is {info.st_size} bytes, more than the {cap}-byte limit"
            )
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise


def read_input_bytes(path: str | os.PathLike, kind: str, max_bytes: int | None = None) -> bytes:
    """The bytes of a regular file under its kind's cap (see :func:`open_input`)."""
    cap = input_limit(kind) if max_bytes is None else max_bytes
    with open_input(path, kind, cap) as stream:
        try:
            data = stream.read(cap + 1)
        except OSError as exc:
            raise FileFormatError(f"cannot read {kind} {path}: {_reason(exc)}") from None
    if len(data) > cap:  # it grew after the check
        raise FileFormatError(f"{kind} {path} is larger than the {cap}-byte limit")
    return data


def read_input_text(path: str | os.PathLike, kind: str, max_bytes: int | None = None) -> str:
    """The UTF-8 text of a regular file under its kind's cap (see :func:`open_input`)."""
    try:
        return read_input_bytes(path, kind, max_bytes).decode("utf-8")
    except UnicodeDecodeError:
        raise FileFormatError(f"{kind} {path} is not UTF-8 text") from None


def json_depth_exceeds(value: Any, max_depth: int) -> bool:
    """Whether lists and objects in ``value`` nest deeper than ``max_depth`` (no recursion)."""
    stack = [(value, 1)]
    while stack:
        item, depth = stack.pop()
        if isinstance(item, dict | list):
            if depth > max_depth:
                return True
            children = item.values() if isinstance(item, dict) else item
            stack.extend((child, depth + 1) for child in children if isinstance(child, dict | list))
    return False


def parse_json(text: str, source: str, max_depth: int = MAX_JSON_DEPTH) -> Any:
    """Parse JSON text nested at most ``max_depth`` deep; FileFormatError otherwise.

    ``NaN``/``Infinity`` literals and integers of more than 4300 digits are refused too.
    """

    def refuse_constant(name: str) -> None:
        raise ValueError(f"non-standard constant {name}")

    try:
        data = json.loads(text, parse_constant=refuse_constant)
    except RecursionError:
        raise FileFormatError(f"{source} nests deeper than {max_depth} levels") from None
    except ValueError as exc:  # JSONDecodeError, huge integers, NaN literals
        raise FileFormatError(f"{source} is not valid JSON: {exc}") from None
    if json_depth_exceeds(data, max_depth):
        raise FileFormatError(f"{source} nests deeper than {max_depth} levels")
    return data


# ---------------------------------------------------------------------------------------------
# .npz archives


class ArrayHeader(NamedTuple):
    """What an ``.npy`` member's header declares (``nbytes`` = product of shape x itemsize)."""

    shape: tuple[int, ...]
    dtype: np.dtype
    nbytes: int
    fortran_order: bool


NpzCheck = Callable[[dict[str, ArrayHeader], dict[str, Any]], None]


def _npy_header(stream: IO[bytes], member: zipfile.ZipInfo, what: str) -> ArrayHeader:
    version = np.lib.format.read_magic(stream)
    if version == (1, 0):
        shape, fortran, dtype = np.lib.format.read_array_header_1_0(stream)
    elif version in ((2, 0), (3, 0)):
        shape, fortran, dtype = np.lib.format.read_array_header_2_0(stream)
    else:
        raise ValueError(f"unsupported .npy version {version}")
    if dtype.hasobject or dtype.kind not in _NPZ_KINDS or dtype.fields is not None:
        raise FileFormatError(f"{what}: member {member.filename} has dtype {dtype}")
    nbytes = math.prod(shape) * dtype.itemsize  # Python ints: no overflow
    if nbytes != member.file_size - stream.tell():
        raise FileFormatError(
            f"{what}: member {member.filename} declares shape {shape} ({nbytes} bytes) but "
            f"stores {member.file_size - stream.tell()} bytes"
        )
    return ArrayHeader(tuple(shape), dtype, nbytes, bool(fortran))


def _npy_array(stream: IO[bytes], member: zipfile.ZipInfo, what: str) -> np.ndarray:
    """The array of an ``.npy`` member: header checked first, then exactly its bytes read."""
    header = _npy_header(stream, member, what)
    data = bytearray(stream.read(header.nbytes))  # writable, like np.load's arrays
    if len(data) != header.nbytes:
        raise FileFormatError(f"{what}: member {member.filename} is truncated")
    array = np.frombuffer(data, dtype=header.dtype)
    return array.reshape(header.shape, order="F" if header.fortran_order else "C")


def read_npz(
    path: str | os.PathLike, kind: str, check: NpzCheck | None = None
) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Arrays and JSON metadata of a contiplan ``.npz``, every size checked before loading.

    Args:
        path: The archive: ``NAME.npy`` members plus a ``metadata.npy`` JSON string.
        kind: What it is (``"model file"``, ``"dataset"``...), for messages and its cap.
        check: Called with the headers (by array name, metadata excluded) and the metadata
            before any array is read; raises to refuse shapes that do not fit the metadata.

    Raises:
        FileFormatError: Not a regular file, over the caps, corrupted, a header that lies about
            its size, missing metadata, or refused by ``check``.
    """
    source = Path(path)
    what = f"{kind} {source}"
    with open_input(source, kind) as stream:
        try:
            with zipfile.ZipFile(stream) as archive:
                members = _npz_members(archive, kind, what)
                metadata = _npz_metadata(archive, members.pop("metadata", None), what)
                headers = {}
                for name, member in members.items():
                    with archive.open(member) as handle:
                        headers[name] = _npy_header(handle, member, what)
                if check is not None:
                    try:
                        check(headers, metadata)
                    except (FileFormatError, InvalidInputError) as exc:
                        raise FileFormatError(f"{what}: {exc}") from None
                arrays = {}
                for name, member in members.items():
                    with archive.open(member) as handle:
                        arrays[name] = _npy_array(handle, member, what)
        except FileFormatError:
            raise
        except InvalidInputError as exc:
            raise FileFormatError(f"{what}: {exc}") from None
        except OSError as exc:
            raise FileFormatError(f"cannot read {what}: {_reason(exc)}") from None
        except (ValueError, zipfile.BadZipFile, EOFError, zlib.error, NotImplementedError) as exc:
            raise FileFormatError(f"{what} is corrupted or not an .npz file ({exc})") from None
    return arrays, metadata


def _npz_members(archive: zipfile.ZipFile, kind: str, what: str) -> dict[str, zipfile.ZipInfo]:
    members: dict[str, zipfile.ZipInfo] = {}
    budget = input_limit(kind) * NPZ_EXPANSION
    total = 0
    for member in archive.infolist():
        name = member.filename
        if not name.endswith(".npy") or "/" in name or name[:-4] in members:
            raise FileFormatError(f"{what} has an unexpected member {name!r}")
        total += member.file_size
        if total > budget:
            raise FileFormatError(f"{what} inflates to more than {budget} bytes")
        members[name[:-4]] = member
    return members


def _npz_metadata(
    archive: zipfile.ZipFile, member: zipfile.ZipInfo | None, what: str
) -> dict[str, Any]:
    if member is None or member.file_size > NPZ_METADATA_LIMIT:
        raise FileFormatError(f"{what} has no contiplan metadata")
    with archive.open(member) as handle:
        text = _npy_array(handle, member, what)
    if text.dtype.kind != "U" or text.size != 1:
        raise FileFormatError(f"{what} has no contiplan metadata")
    metadata = parse_json(str(text.reshape(-1)[0]), f"{what} metadata")
    if not isinstance(metadata, dict):
        raise FileFormatError(f"{what} has no contiplan metadata")
    return metadata
