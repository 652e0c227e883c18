"""Reading NRRD occupancy grids (docs/obstacles.md#point-clouds-and-occupancy-grids).

The header is parsed by pynrrd (the ``mesh`` extra); the data are read here, so that every size
is checked before anything is allocated: a 3-D grid of at most :data:`MAX_GRID_VOXELS` voxels,
raw, gzip or ASCII encoded, in the same file (no detached data, no line or byte skips).
Spacing and origin come from the header when it has them: ``space directions`` (axis-aligned,
positive: a diagonal matrix) or ``spacings``, and ``space origin`` (the centre of voxel
``[0, 0, 0]``, as NRRD places it); ``space units``, when given, must be mm.
"""

from __future__ import annotations

import io
import math
import zlib
from pathlib import Path
from typing import NamedTuple

import numpy as np

from contiplan.errors import ContiplanError, FileFormatError

# Most voxels of an occupancy grid (NumPy or NRRD), refused before its array is allocated.
MAX_GRID_VOXELS = 1 << 26

_TYPES = {
    np.int8: ("signed char", "int8", "int8_t"),
    np.uint8: ("uchar", "unsigned char", "uint8", "uint8_t"),
    np.int16: ("short", "short int", "signed short", "signed short int", "int16", "int16_t"),
    np.uint16: ("ushort", "unsigned short", "unsigned short int", "uint16", "uint16_t"),
    np.int32: ("int", "signed int", "int32", "int32_t"),
    np.uint32: ("uint", "unsigned int", "uint32", "uint32_t"),
    np.int64: (
        "longlong",
        "long long",
        "long long int",
        "signed long long",
        "signed long long int",
        "int64",
        "int64_t",
    ),
    np.uint64: ("ulonglong", "unsigned long long", "unsigned long long int", "uint64", "uint64_t"),
    np.float32: ("float",),
    np.float64: ("double",),
}
_DTYPES = {name: np.dtype(kind) for kind, names in _TYPES.items() for name in names}
_ENCODINGS = {"raw": "raw", "gzip": "gzip", "gz": "gzip", "ascii": "ascii", "text": "ascii",
              "txt": "ascii"}  # fmt: skip


class NrrdGrid(NamedTuple):
    """An occupancy grid read from NRRD.

    Attributes:
        occupancy: The grid, shape (nx, ny, nz), index ``[i, j, k]`` along the file's axes.
        spacing: Voxel edges (3,) from the header, mm, or None when it has none.
        centre: Centre of voxel ``[0, 0, 0]`` (3,) from ``space origin``, mm, or None.
    """

    occupancy: np.ndarray
    spacing: np.ndarray | None
    centre: np.ndarray | None


def check_voxel_count(shape: tuple[int, ...], what: str) -> None:
    """Refuse a grid of more than :data:`MAX_GRID_VOXELS` voxels (before it is allocated)."""
    if math.prod(shape) > MAX_GRID_VOXELS:
        raise FileFormatError(
            f"{what}: a grid of {' x '.join(map(str, shape))} voxels is more than the "
            f"{MAX_GRID_VOXELS:,} allowed"
        )


def read_nrrd(content: bytes, path: Path) -> NrrdGrid:
    """The occupancy grid in the bytes ``content`` of the NRRD file ``path``.

    Raises:
        ContiplanError: pynrrd is missing (``pip install 'contiplan[mesh]'``).
        FileFormatError: Not NRRD, not 3-D, too large, an unsupported type or encoding,
            detached data, data that do not fit the header, non-axis-aligned or non-positive
            space directions, units other than mm.
    """
    try:
        import nrrd
    except ImportError:
        raise ContiplanError(
            "reading NRRD files needs pynrrd: pip install 'contiplan[mesh]'"
        ) from None
    what = f"occupancy file {path}"
    stream = io.BytesIO(content)
    try:
        header = nrrd.read_header(stream)
    except Exception as exc:  # pynrrd raises several kinds for a malformed header
        raise FileFormatError(f"{what} is not a readable NRRD file: {exc}") from None
    sizes = tuple(int(s) for s in np.atleast_1d(header.get("sizes", ())))
    if header.get("dimension") != 3 or len(sizes) != 3 or min(sizes) < 1:
        raise FileFormatError(f"{what}: an occupancy grid is 3-D, got sizes {list(sizes)}")
    check_voxel_count(sizes, what)
    for field in ("data file", "datafile", "line skip", "lineskip", "byte skip", "byteskip"):
        if header.get(field) not in (None, 0):
            raise FileFormatError(f"{what}: '{field}' is not supported (data in the file only)")
    dtype = _DTYPES.get(str(header.get("type", "")).lower())
    encoding = _ENCODINGS.get(str(header.get("encoding", "")).lower())
    if dtype is None or encoding is None:
        raise FileFormatError(
            f"{what}: type {header.get('type')!r} or encoding {header.get('encoding')!r} is "
            "not supported (integer or float types; raw, gzip or ascii encoding)"
        )
    if header.get("endian", "little") == "big":
        dtype = dtype.newbyteorder(">")
    count = math.prod(sizes)
    data = content[stream.tell() :]
    try:
        if encoding == "ascii":  # its numbers counted before they are parsed
            blank = np.isin(np.frombuffer(data, np.uint8), np.frombuffer(b" \t\r\n", np.uint8))
            starts = np.count_nonzero(~blank[1:] & blank[:-1]) + (len(blank) > 0 and not blank[0])
            if starts != count:
                raise ValueError(f"{starts} values, not the header's {count}")
            values = np.fromstring(data.decode("ascii"), dtype=float, sep=" ")
        else:
            if encoding == "gzip":  # inflated no further than the header's size, plus one byte
                data = zlib.decompressobj(zlib.MAX_WBITS | 16).decompress(
                    data, count * dtype.itemsize + 1
                )
            if len(data) != count * dtype.itemsize:
                raise ValueError(f"{len(data)} bytes of data, not {count * dtype.itemsize}")
            values = np.frombuffer(data, dtype)
    except (ValueError, UnicodeDecodeError, zlib.error) as exc:
        raise FileFormatError(f"{what}: its data do not fit its header ({exc})") from None
    if values.size != count:
        raise FileFormatError(f"{what}: {values.size} values, not the header's {count}")
    occupancy = values.reshape(sizes, order="F")  # NRRD's first axis is the fastest
    return NrrdGrid(occupancy, _spacing(header, what), _origin(header, what))


def _spacing(header: dict, what: str) -> np.ndarray | None:
    units = header.get("space units")
    if units is not None and any(str(u) != "mm" for u in units):
        raise FileFormatError(f"{what}: space units must be mm, got {list(units)}")
    directions = header.get("space directions")
    if directions is not None:
        matrix = np.asarray(directions, dtype=float)
        if matrix.shape != (3, 3) or not np.all(np.isfinite(matrix)):
            raise FileFormatError(f"{what}: space directions must be three 3-D vectors")
        diagonal = np.diag(matrix)
        if np.any(matrix - np.diag(diagonal)) or np.any(diagonal <= 0):
            raise FileFormatError(
                f"{what}: space directions must be axis-aligned with positive steps (a "
                f"positive diagonal), got {matrix.tolist()}"
            )
        return diagonal
    spacings = header.get("spacings")
    if spacings is not None:
        steps = np.asarray(spacings, dtype=float)
        if steps.shape != (3,) or not np.all(np.isfinite(steps)) or np.any(steps <= 0):
            raise FileFormatError(f"{what}: spacings must be three positive numbers")
        return steps
    return None


def _origin(header: dict, what: str) -> np.ndarray | None:
    origin = header.get("space origin")
    if origin is None:
        return None
    centre = np.asarray(origin, dtype=float)
    if centre.shape != (3,) or not np.all(np.isfinite(centre)):
        raise FileFormatError(f"{what}: space origin must be three finite numbers")
    return centre
