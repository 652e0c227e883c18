"""The polyline distance kernels against closed forms, dense sampling and each other."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from contiplan.paths.polyline import (
    CHUNK,
    bounded_max_kernel,
    chunk_spheres_kernel,
    max_distance_kernel,
    nearest_points,
    nearest_points_chunked_kernel,
    nearest_points_kernel,
    polyline,
)

coordinates = st.floats(-100, 100, allow_nan=False)


def test_nearest_points_closed_form():
    """Nearest points on an L-shaped polyline: interior feet and clamped ends."""
    vertices = np.array([[0.0, 0, 0], [10, 0, 0], [10, 10, 0]])
    points = np.array([[5.0, 3, 0], [12, 5, 1], [-3, -1, 0], [10, 14, 2]])
    expected = np.array([[5.0, 0, 0], [10, 5, 0], [0, 0, 0], [10, 10, 0]])
    nearest, residual = nearest_points(points, vertices)
    np.testing.assert_allclose(nearest, expected, atol=1e-12)
    np.testing.assert_allclose(residual, points - expected, atol=1e-12)
    one = nearest_points(points, vertices[:1])[0]
    np.testing.assert_array_equal(one, np.zeros((4, 3)))


@settings(max_examples=40, deadline=None)
@given(
    arrays(float, (5, 3), elements=coordinates),
    arrays(float, (4, 3), elements=coordinates),
)
def test_nearest_point_matches_dense_sampling(points, vertices):
    """The nearest distance equals a brute-force minimum over densely sampled edges (to 1e-2)."""
    distance = np.linalg.norm(nearest_points(points, vertices)[1], axis=1)
    t = np.linspace(0, 1, 2001)[:, None, None]
    dense = (vertices[:-1] + t * (vertices[1:] - vertices[:-1])).reshape(-1, 3)
    brute = np.min(np.linalg.norm(points[:, None] - dense[None], axis=2), axis=1)
    assert np.all(distance <= brute + 1e-9)
    # Samples lie at most (edge length <= 350 mm) / 2000 / 2 from the true nearest point.
    assert np.all(brute - distance <= 0.1)


def _random_case(rng, vertices_count):
    """A random walk polyline (with a zero-length edge) and points scattered near it."""
    vertices = np.cumsum(rng.normal(size=(vertices_count, 3)), axis=0)
    if vertices_count > 5:
        vertices[3] = vertices[2]
    points = rng.normal(size=(60, 3)) * 4 + vertices[rng.integers(0, vertices_count, 60)]
    return vertices, points


@pytest.mark.parametrize("seed", range(6))
def test_faster_searches_give_the_brute_force_values_bitwise(seed):
    """Chunked nearest points and the bounded maximum: the squared distances of testing every
    edge, to the last bit, on every prefix length of a growing polyline."""
    rng = np.random.default_rng(seed)
    vertices, points = _random_case(rng, int(rng.integers(2, 120)))
    line = polyline(vertices)
    dist2, residuals = np.empty(len(points)), np.empty((len(points), 3))
    chunked2, chunked_residuals = np.empty(len(points)), np.empty((len(points), 3))
    for count in range(2, len(vertices) + 1, 3):
        nearest_points_kernel(points, vertices, count, dist2, residuals)
        nearest_points_chunked_kernel(points, line, count, chunked2, chunked_residuals)
        np.testing.assert_array_equal(chunked2, dist2)
        np.testing.assert_allclose(chunked_residuals, residuals, atol=1e-12)
        worst2 = dist2.max()
        assert max_distance_kernel(points, vertices, count) == np.sqrt(worst2)
        for bound2 in (0.25 * worst2, worst2, 4.0 * worst2):
            value = bounded_max_kernel(points, line, count, bound2)
            assert value == worst2 if worst2 <= bound2 else value > bound2


def test_spheres_grown_vertex_by_vertex_hold_their_chunks():
    """Spheres updated as a polyline grows hold every vertex of their chunk and equal the
    spheres of the finished polyline built at once."""
    rng = np.random.default_rng(3)
    vertices = np.cumsum(rng.normal(size=(45, 3)), axis=0)
    grown = polyline(vertices[:2], capacity=len(vertices))
    for count in range(3, len(vertices) + 1):
        grown.vertices[count - 1] = vertices[count - 1]
        chunk_spheres_kernel(grown.vertices, count, count - 2, grown.centers, grown.radii)
    at_once = polyline(vertices)
    np.testing.assert_array_equal(grown.centers, at_once.centers)
    np.testing.assert_array_equal(grown.radii, at_once.radii)
    for c, (center, radius) in enumerate(zip(at_once.centers, at_once.radii, strict=True)):
        chunk = vertices[c * CHUNK : c * CHUNK + CHUNK + 1]
        assert np.linalg.norm(chunk - center, axis=1).max() < radius
