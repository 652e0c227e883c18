"""Tests of NRRD occupancy grids: spacing and origin from the header, hostile files refused."""

from __future__ import annotations

import gzip

import numpy as np
import pytest

from contiplan.errors import FileFormatError, SceneError
from contiplan.obstacles import Box, Scene, load_scene, load_voxels, point_distances
from contiplan.obstacles.nrrd_grid import MAX_GRID_VOXELS

nrrd = pytest.importorskip("nrrd")

DIRECTIONS = np.diag([1.0, 2.0, 0.5])
CENTRE = np.array([10.0, -4.0, 3.0])  # NRRD's space origin: the centre of voxel [0, 0, 0]


def write(path, grid, **header):
    fields = {"space directions": DIRECTIONS, "space origin": CENTRE,
              "space": "left-posterior-superior"} | header  # fmt: skip
    nrrd.write(str(path), grid, {k: v for k, v in fields.items() if v is not None})
    return path


def grid_of(seed=0, shape=(5, 4, 6)):
    return (np.random.default_rng(seed).random(shape) < 0.3).astype(np.uint8)


@pytest.mark.parametrize("encoding", ["raw", "gzip", "ascii"])
@pytest.mark.parametrize("dtype", [np.uint8, np.int16, np.float32, ">u2"])
def test_voxels_at_the_header_positions(tmp_path, encoding, dtype):
    """Every occupied voxel becomes a ball at ``space origin + index * direction`` (the NRRD
    voxel centre), of radius half the voxel's diagonal, for each encoding and type."""
    grid = grid_of()
    path = write(tmp_path / "occ.nrrd", grid.astype(dtype), encoding=encoding)
    cloud = load_voxels(path)
    expected = CENTRE + np.argwhere(grid) @ DIRECTIONS
    np.testing.assert_allclose(cloud.points, expected, atol=1e-12)
    assert cloud.radius == pytest.approx(np.linalg.norm(np.diag(DIRECTIONS)) / 2)


def test_anisotropic_voxels_cover_the_boxes_conservatively(tmp_path):
    """Outside the occupied boxes the cloud's distance is at most the exact one (box
    primitives) and at least that less (|s| - min s) / 2; inside a box it is negative."""
    grid = grid_of(1, (6, 5, 7))
    cloud = load_voxels(write(tmp_path / "occ.nrrd", grid))
    steps = np.diag(DIRECTIONS)
    boxes = Scene(tuple(Box(c, steps) for c in CENTRE + np.argwhere(grid) * steps))
    queries = np.random.default_rng(2).uniform(CENTRE - 5, CENTRE + steps * grid.shape + 5,
                                               (800, 3))  # fmt: skip
    exact = point_distances(boxes, queries)[0]
    approx = point_distances(Scene((cloud,)), queries)[0]
    outside = exact > 0
    slack = (np.linalg.norm(steps) - steps.min()) / 2
    assert np.all(approx[outside] <= exact[outside] + 1e-9)
    assert np.all(approx[outside] >= exact[outside] - slack - 1e-9)
    assert np.all(approx[~outside] < 0)


def test_scene_file_spacing_and_origin_checked_against_the_header(tmp_path):
    """From a scene file: spacing and origin from the header; given too, they must agree (the
    origin being the voxel corner, half a voxel below NRRD's space origin)."""
    write(tmp_path / "occ.nrrd", grid_of())
    write(tmp_path / "bare.nrrd", grid_of(), **{"space directions": None, "space origin": None})
    corner = (CENTRE - np.diag(DIRECTIONS) / 2).tolist()

    def scene(table):
        (tmp_path / "s.toml").write_text(f"safe_distance = 1\n[[voxels]]\n{table}\n", "utf-8")
        return load_scene(tmp_path / "s.toml").obstacles[0]

    base = scene('file = "occ.nrrd"')
    same = scene(f'file = "occ.nrrd"\nspacing = [1.0, 2.0, 0.5]\norigin = {corner}')
    np.testing.assert_array_equal(base.points, same.points)
    bare = scene('file = "bare.nrrd"\nspacing = 2.0\norigin = [1.0, 1.0, 1.0]')
    np.testing.assert_allclose(bare.points[0], 1.0 + (np.argwhere(grid_of())[0] + 0.5) * 2.0)
    for table, message in (
        ('file = "occ.nrrd"\nspacing = 1.0', "differs from the file's"),
        ('file = "occ.nrrd"\norigin = [0.0, 0.0, 0.0]', "differs from the file's voxel corner"),
        ('file = "bare.nrrd"', "gives no spacing"),
        ('file = "bare.nrrd"\nspacing = [1.0, 2.0]', "one number or three"),
    ):
        with pytest.raises(SceneError, match=message):
            scene(table)


def header_file(path, lines, data=b""):
    path.write_bytes(("NRRD0004\n" + "\n".join(lines) + "\n\n").encode() + data)
    return path


GOOD = ["type: uint8", "dimension: 3", "sizes: 2 2 2", "encoding: raw"]


def replaced(field, line):
    return [line if g.startswith(field) else g for g in GOOD] + (
        [] if any(g.startswith(field) for g in GOOD) else [line]
    )


@pytest.mark.parametrize(
    ("lines", "data", "message"),
    [
        (replaced("sizes", "sizes: 100000 100000 100000"), b"\x01" * 8, "allowed"),
        (replaced("sizes", f"sizes: {MAX_GRID_VOXELS // 4 + 1} 2 2"), b"", "allowed"),
        (replaced("dimension", "dimension: 2"), b"\x01" * 4, "3-D"),
        (
            [*replaced("dimension", "dimension: 2")[:2], "sizes: 2 2", "encoding: raw"],
            b"\x01" * 4,
            "3-D",
        ),
        (replaced("encoding", "encoding: bzip2"), b"\x01" * 8, "not supported"),
        (replaced("encoding", "encoding: hex"), b"01" * 8, "not supported"),
        (replaced("type", "type: block"), b"\x01" * 8, "not supported"),
        ([*GOOD, "space directions: (1,0,0) (0,1,0.5) (0,0,1)"], b"\x01" * 8, "axis-aligned"),
        ([*GOOD, "space directions: (-1,0,0) (0,1,0) (0,0,1)"], b"\x01" * 8, "axis-aligned"),
        (
            [*GOOD, 'space units: "m" "m" "m"', "space directions: (1,0,0) (0,1,0) (0,0,1)"],
            b"\x01" * 8,
            "must be mm",
        ),
        ([*GOOD, "data file: other.raw"], b"", "not supported"),
        ([*GOOD, "byte skip: 4"], b"\x01" * 12, "not supported"),
        (GOOD, b"\x01" * 7, "do not fit"),
        (GOOD, b"\x01" * 9, "do not fit"),
        (replaced("encoding", "encoding: gzip"), gzip.compress(b"\x01" * 10**6), "do not fit"),
        (replaced("encoding", "encoding: gzip"), b"not gzip", "do not fit"),
        (replaced("encoding", "encoding: ascii"), b"1 0 1 0 1 0 1", "not the header"),
        (replaced("encoding", "encoding: ascii"), b"1 0 1 0 1 0 1 1 1", "not the header"),
        (["type: uint8", "dimension: three"], b"", "not a readable NRRD"),
    ],
)
def test_hostile_nrrd_refused(tmp_path, lines, data, message):
    """Oversized, wrongly shaped, unsupported, detached, skewed or lying files: one clear
    FileFormatError, before any grid of the declared size is allocated."""
    path = header_file(tmp_path / "bad.nrrd", lines, data)
    with pytest.raises(FileFormatError, match=message):
        load_voxels(path, spacing=1.0)


def test_garbage_and_corrupt_gzip(tmp_path):
    """Garbage is not NRRD; a corrupted gzip member is refused."""
    (tmp_path / "junk.nrrd").write_bytes(b"\x00\xffjunk" * 10)
    with pytest.raises(FileFormatError, match="NRRD"):
        load_voxels(tmp_path / "junk.nrrd", spacing=1.0)
    # a hand-corrupted gzip member of a good file
    path = write(tmp_path / "occ.nrrd", grid_of(), encoding="gzip")
    content = bytearray(path.read_bytes())
    content[-12] ^= 0xFF
    path.write_bytes(bytes(content))
    with pytest.raises(FileFormatError, match="do not fit"):
        load_voxels(path)
