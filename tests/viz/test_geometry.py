"""Drawing geometry: nearest track points, deviation ribbon, meshes."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import strategies as st

from contiplan.viz.geometry import (
    box_mesh,
    deviation_ribbon,
    shape_mesh,
    shape_outline_xy,
    sphere_mesh,
    tube_mesh,
)
from contiplan.viz.run import run_from_result
from contiplan.viz.shapes import Capsule, Sphere

coordinates = st.floats(-100, 100, allow_nan=False)


def test_ribbon_width_is_the_run_deviation(path3_result):
    """At every step the ribbon's widest place equals the result's d_k (metric of base.track)."""
    run = run_from_result(path3_result)
    for k in range(1, run.steps + 1, 7):
        quads = deviation_ribbon(run.body(k), run.track(k))
        widths = np.linalg.norm(quads[:, 0] - quads[:, 3], axis=1)
        widths = np.append(widths, np.linalg.norm(quads[-1, 1] - quads[-1, 2]))
        assert widths.max() == pytest.approx(run.deviation_mm[k - 1], abs=1e-9)


def _closed_and_outward(vertices, faces):
    """Every edge is shared by exactly two faces, and the signed volume is positive."""
    edges = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), 1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    a, b, c = (vertices[faces[:, i]] for i in range(3))
    volume = np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6
    return bool(np.all(counts == 2)), volume


def test_tube_is_closed_and_at_its_radius():
    """A capped tube around an arc is watertight, faces outward, rings at the radius."""
    angle = np.linspace(0, np.pi / 2, 30)
    line = np.stack([40 * (1 - np.cos(angle)), np.zeros_like(angle), 40 * np.sin(angle)], 1)
    vertices, faces = tube_mesh(line, 5.0, sides=16)
    closed, volume = _closed_and_outward(vertices, faces)
    assert closed and volume > 0
    rings = vertices[:-2].reshape(30, 16, 3)
    np.testing.assert_allclose(np.linalg.norm(rings - line[:, None], axis=2), 5.0, atol=1e-9)
    arc_length = 40 * np.pi / 2
    assert volume == pytest.approx(np.pi * 25 * arc_length, rel=0.05)


def test_sphere_and_box_meshes_enclose_their_volume():
    """Sphere and box meshes are closed, outward, and hold the analytic volume."""
    vertices, faces = sphere_mesh(np.array([1.0, 2.0, 3.0]), 10.0, rings=24, sectors=48)
    closed, volume = _closed_and_outward(vertices, faces)
    assert closed and volume == pytest.approx(4 / 3 * np.pi * 1000, rel=0.02)
    vertices, faces = box_mesh(np.zeros(3), np.array([2.0, 3.0, 4.0]))
    closed, volume = _closed_and_outward(vertices, faces)
    assert closed and volume == pytest.approx(24.0)


def test_top_outline_of_a_capsule_is_a_stadium():
    """A horizontal capsule's top outline spans its length plus two radii, two radii across."""
    outline = shape_outline_xy(Capsule([0, 0, 0], [20, 0, 0], 3.0))
    np.testing.assert_allclose(outline.min(axis=0), [-3, -3], atol=0.05)
    np.testing.assert_allclose(outline.max(axis=0), [23, 3], atol=0.05)
    vertices, _ = shape_mesh(Sphere([0, 0, 5], 2.0))
    np.testing.assert_allclose(np.linalg.norm(vertices - [0, 0, 5], axis=1), 2.0)
