"""Obstacle primitives read from a result's scene entry."""

from __future__ import annotations

import numpy as np
import pytest

from contiplan.errors import FileFormatError
from contiplan.obstacles.scene import Scene
from contiplan.viz.shapes import (
    Box,
    Capsule,
    Sphere,
    safe_distance_from_scene,
    shape_to_dict,
    shapes_bounds,
    shapes_from_scene,
)

from .conftest import SCENE


def test_spec_tables_become_primitives():
    """SPEC 8's scene tables give one primitive per table, with their numbers."""
    shapes = shapes_from_scene(SCENE)
    assert [type(s) for s in shapes] == [Sphere, Capsule, Box]
    assert shapes[0].radius == 8.0
    np.testing.assert_array_equal(shapes[2].size, [10.0, 12.0, 14.0])
    assert safe_distance_from_scene(SCENE) == 5.0


def test_list_layout_round_trips():
    """The list layout (``type`` keys) written by shape_to_dict reads back to the same shapes."""
    shapes = shapes_from_scene(SCENE)
    again = shapes_from_scene([shape_to_dict(s) for s in shapes])
    for a, b in zip(shapes, again, strict=True):
        assert shape_to_dict(a) == shape_to_dict(b)


def test_no_scene_is_no_obstacle():
    """A result without a scene has no obstacles; unknown keys (mesh, name) are skipped."""
    assert shapes_from_scene(None) == ()
    assert shapes_from_scene({"name": "x", "mesh": [{"triangles": 4}]}) == ()


@pytest.mark.parametrize(
    "scene",
    [
        {"sphere": [{"center": [0, 0], "radius": 1}]},
        {"sphere": [{"center": [0, 0, 0], "radius": -1}]},
        {"capsule": [{"a": [0, 0, 0], "radius": 1}]},
        {"box": [{"center": [0, 0, 0], "size": [1, -1, 1]}]},
        [{"type": "cone"}],
        "sphere",
    ],
)
def test_malformed_scene_entries_are_format_errors(scene):
    """Malformed entries raise FileFormatError (one clear line), never a bare exception."""
    with pytest.raises(FileFormatError):
        shapes_from_scene(scene)


def test_bounds_enclose_every_shape():
    """The joint bounding box is the union of the analytic boxes of the three shapes."""
    lower, upper = shapes_bounds(shapes_from_scene(SCENE))
    np.testing.assert_allclose(lower, [-38.0, -33.0, 113.0])
    np.testing.assert_allclose(upper, [63.0, 36.0, 203.0])


def test_a_scene_reads_back_as_its_own_obstacles():
    """The drawings use the obstacle layer's model: a scene's entry in a result file reads back
    to obstacles that make the same scene (names included)."""
    scene = Scene(
        (Sphere([0, 0, 150], 8, "post"), Capsule([0, 0, 0], [5, 0, 0], 2), Box([1, 2, 3], [4] * 3)),
        safe_distance=5.0,
        name="s",
    )
    shapes = shapes_from_scene(scene.to_dict())
    assert Scene(shapes, scene.safe_distance, scene.name).to_dict() == scene.to_dict()
