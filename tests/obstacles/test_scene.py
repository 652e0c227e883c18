"""Tests of contiplan.obstacles.scene: validated value objects and their packed arrays."""

from __future__ import annotations

import math

import numpy as np
import pytest

from contiplan.errors import InvalidInputError, SceneError
from contiplan.obstacles.bvh import NODE_COUNT, NODE_FIRST
from contiplan.obstacles.scene import (
    KIND_BOX,
    KIND_CAPSULE,
    KIND_SPHERE,
    Box,
    Capsule,
    Mesh,
    Scene,
    Sphere,
)


@pytest.mark.parametrize(
    "build",
    [
        lambda: Sphere([0, 0, 0], -1.0),
        lambda: Sphere([0, 0, math.nan], 1.0),
        lambda: Sphere([0, 0], 1.0),
        lambda: Sphere([0, 0, 0], math.inf),
        lambda: Capsule([0, 0, 0], [1, 1, 1], -0.5),
        lambda: Box([0, 0, 0], [1, -1, 1]),
        lambda: Box([0, 0, 0], [1, math.nan, 1]),
        lambda: Mesh(np.zeros((0, 3, 3))),
        lambda: Mesh(np.full((1, 3, 3), math.nan)),
        lambda: Scene((), safe_distance=-1.0),
        lambda: Scene((), safe_distance=math.nan),
        lambda: Scene(("not an obstacle",)),
    ],
)
def test_invalid_obstacles_raise_scene_error(build):
    """Negative or non-finite sizes, wrong shapes and foreign objects raise SceneError."""
    with pytest.raises(SceneError):
        build()


def test_scene_error_is_invalid_input():
    """SceneError is an InvalidInputError, so the CLI reports it with exit status 2."""
    assert issubclass(SceneError, InvalidInputError)


def test_packed_arrays_follow_file_order():
    """Primitive rows keep kind, obstacle index and geometry; meshes get a bounding box row."""
    tri = np.array([[[0.0, 0, 0], [1, 0, 0], [0, 2, 0]]])
    scene = Scene(
        (Sphere([1, 2, 3], 4), Mesh(tri, solid=False), Capsule([0, 0, 0], [0, 0, 5], 1),
         Box([1, 1, 1], [2, 4, 6])),
    )  # fmt: skip
    prims, radii, (triangles, nodes, grid_values), meshes = scene.arrays
    assert prims[:, 0].tolist() == [KIND_SPHERE, KIND_CAPSULE, KIND_BOX]
    assert prims[:, 1].tolist() == [0, 2, 3]
    np.testing.assert_allclose(prims[2, 2:], [1, 1, 1, 1, 2, 3])
    np.testing.assert_allclose(radii, [4, 1, 0])
    assert triangles.shape == (1, 10, 3) and nodes[:, [NODE_FIRST, NODE_COUNT]].tolist() == [[0, 1]]
    np.testing.assert_allclose(meshes[0], [1, 0, 1, 0, 0, 0, 0, 1, 2, 0, 0, 0, 0] + [0] * 10)
    assert grid_values.shape == (0,) and grid_values.dtype == np.float32  # no grid


def test_describe_and_to_dict():
    """Obstacles are named in messages and the scene dict uses the TOML tables' layout."""
    scene = Scene((Sphere([0, 0, 0], 1, name="post"), Box([0, 0, 0], [1, 1, 1])), 3.0, "s")
    assert scene.describe(0) == "sphere 'post' (#1)"
    assert scene.describe(1) == "box #2"
    data = scene.to_dict()
    assert data["safe_distance"] == 3.0
    assert data["sphere"][0]["radius"] == 1.0
    assert data["box"][0]["size"] == [1.0, 1.0, 1.0]
