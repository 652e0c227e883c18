"""Tests of point clouds and occupancy grids as obstacles (unions of balls, indexed)."""

from __future__ import annotations

import hashlib
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from contiplan.errors import FileFormatError, SceneError
from contiplan.obstacles import (
    Box,
    Mesh,
    PointCloud,
    Scene,
    load_scene,
    point_distances,
    voxel_cloud,
)
from tests.obstacles.test_bvh import brute_force, bumpy_sphere


def brute_cloud(queries: np.ndarray, points: np.ndarray, radius: float) -> np.ndarray:
    return np.linalg.norm(queries[:, None] - points[None], axis=2).min(axis=1) - radius


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), count=st.integers(1, 600), radius=st.floats(0.0, 3.0))
def test_cloud_distance_equals_brute_force(seed, count, radius):
    """min |x - p| - radius over every point, to 1e-9 mm, inside the balls too."""
    rng = np.random.default_rng(seed)
    points = rng.normal(scale=rng.uniform(1.0, 20.0), size=(count, 3))
    queries = np.concatenate([points[:20] + rng.normal(scale=0.5, size=(min(20, count), 3)),
                              rng.uniform(-50, 50, size=(60, 3))])  # fmt: skip
    distance, normals, index = point_distances(Scene((PointCloud(points, radius),)), queries)
    np.testing.assert_allclose(distance, brute_cloud(queries, points, radius), atol=1e-9)
    assert np.all(index == 0)
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-12)


def test_cloud_beside_mesh_and_box():
    """A mesh, a cloud and a box in one scene: the nearest of the three, with its index."""
    mesh = bumpy_sphere(3)
    rng = np.random.default_rng(1)
    points = rng.uniform(30, 50, size=(300, 3))
    scene = Scene((Mesh(mesh), PointCloud(points, 1.5), Box([-40, 0, 0], [4, 4, 4])))
    queries = rng.uniform(-50, 55, size=(400, 3))
    distance, _, index = point_distances(scene, queries)
    unsigned, winding = brute_force(queries, mesh)
    expected = np.stack([
        np.where(np.abs(winding) > 0.5, -unsigned, unsigned),
        brute_cloud(queries, points, 1.5),
        point_distances(Scene((Box([-40, 0, 0], [4, 4, 4]),)), queries)[0],
    ])  # fmt: skip
    np.testing.assert_allclose(distance, expected.min(axis=0), atol=1e-9)
    assert np.array_equal(index, expected.argmin(axis=0))


def test_voxels_cover_the_cubes_conservatively():
    """Outside the occupied cubes the voxel cloud's distance is at most the exact distance to
    the cubes (box primitives) and at least that less 0.37 voxel; inside a cube it is
    negative."""
    rng = np.random.default_rng(2)
    grid = rng.random((6, 5, 4)) < 0.3
    spacing, origin = 2.0, np.array([10.0, -5.0, 3.0])
    cloud = voxel_cloud(grid, spacing, origin)
    centres = origin + (np.argwhere(grid) + 0.5) * spacing
    cubes = Scene(tuple(Box(c, [spacing] * 3) for c in centres))
    queries = rng.uniform(origin - 5, origin + spacing * np.array(grid.shape) + 5, (500, 3))
    exact = point_distances(cubes, queries)[0]
    approx = point_distances(Scene((cloud,)), queries)[0]
    outside = exact > 0
    slack = (math.sqrt(3.0) - 1.0) / 2.0 * spacing
    assert np.all(approx[outside] <= exact[outside] + 1e-9)
    assert np.all(approx[outside] >= exact[outside] - slack - 1e-9)
    assert np.all(approx[~outside] < 0)
    assert np.all(point_distances(Scene((cloud,)), centres)[0] < 0)


def test_scene_file_points_and_voxels(tmp_path):
    """[[points]] (text x y z) and [[voxels]] (npy) load from a scene file; bad ones are one
    clear error."""
    (tmp_path / "scan.xyz").write_text("# x y z intensity\n1 2 3 7\n4,5,6,8\n", encoding="utf-8")
    np.save(tmp_path / "occ.npy", np.ones((2, 1, 1), dtype=np.uint8))
    text = ('safe_distance = 1\n[[points]]\nfile = "scan.xyz"\nradius = 0.5\nscale = 2\n'
            '[[voxels]]\nfile = "occ.npy"\nspacing = 1.0\norigin = [100, 0, 0]\n')  # fmt: skip
    (tmp_path / "scene.toml").write_text(text, encoding="utf-8")
    scene = load_scene(tmp_path / "scene.toml")
    cloud, voxels = scene.obstacles
    np.testing.assert_allclose(cloud.points, [[2, 4, 6], [8, 10, 12]])
    np.testing.assert_allclose(voxels.points, [[100.5, 0.5, 0.5], [101.5, 0.5, 0.5]])
    sha = hashlib.sha256((tmp_path / "scan.xyz").read_bytes()).hexdigest()
    assert scene.to_dict()["pointcloud"][0] == {
        "points": 2, "radius": 0.5, "name": "scan.xyz", "file": str(tmp_path / "scan.xyz"),
        "sha256": sha, "table": "points", "scale": 2.0, "translate": [0.0, 0.0, 0.0],
    }  # fmt: skip
    assert scene.to_dict()["pointcloud"][1]["origin"] == [100.0, 0.0, 0.0]
    assert scene.to_dict()["pointcloud"][1]["spacing"] == [1.0, 1.0, 1.0]
    d = point_distances(scene, np.array([[2.0, 4.0, 7.0]]))[0]
    np.testing.assert_allclose(d, [0.5])
    np.save(tmp_path / "empty.npy", np.zeros((2, 2, 2)))
    np.save(tmp_path / "flat.npy", np.ones((2, 2)))
    (tmp_path / "bad.xyz").write_text("1 2\n", encoding="utf-8")
    for table, error, message in (
        ('[[voxels]]\nfile = "empty.npy"\nspacing = 1\n', SceneError, "no voxel"),
        ('[[voxels]]\nfile = "flat.npy"\nspacing = 1\n', SceneError, "3-D"),
        ('[[voxels]]\nfile = "occ.npy"\nspacing = 0\n', SceneError, "positive"),
        ('[[voxels]]\nfile = "absent.npy"\nspacing = 1\n', FileFormatError, "cannot read"),
        ('[[points]]\nfile = "bad.xyz"\nradius = 1\n', FileFormatError, "bad.xyz"),
        ('[[points]]\nfile = "scan.xyz"\nradius = -1\n', SceneError, "non-negative"),
        ('[[points]]\nfile = "scan.xyz"\n', SceneError, "missing radius"),
    ):
        (tmp_path / "s.toml").write_text("safe_distance = 1\n" + table, encoding="utf-8")
        with pytest.raises(error, match=message):
            load_scene(tmp_path / "s.toml")
