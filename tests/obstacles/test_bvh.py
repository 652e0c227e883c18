"""Tests of contiplan.obstacles.bvh: the mesh index against brute force over every triangle."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from numba import njit

from contiplan.errors import ContiplanWarning, SceneError
from contiplan.obstacles import Mesh, Scene, Sphere, point_distances
from contiplan.obstacles.bvh import NODE_COUNT, build_index, check_index
from contiplan.obstacles.clearance import closest_on_triangle_kernel, winding_number_kernel

trimesh = pytest.importorskip("trimesh")


@njit(cache=True)
def _brute(points, triangles, out, winding):
    """Unsigned distance to the nearest triangle (every one visited) and the winding number."""
    for s in range(points.shape[0]):
        px, py, pz = points[s, 0], points[s, 1], points[s, 2]
        best = np.inf
        for t in range(triangles.shape[0]):
            cx, cy, cz = closest_on_triangle_kernel(px, py, pz, triangles[t])
            best = min(best, (px - cx) ** 2 + (py - cy) ** 2 + (pz - cz) ** 2)
        out[s] = np.sqrt(best)
        winding[s] = winding_number_kernel(px, py, pz, triangles, 0, triangles.shape[0])


def brute_force(points: np.ndarray, triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    out, winding = np.empty(len(points)), np.empty(len(points))
    _brute(np.ascontiguousarray(points), np.ascontiguousarray(triangles), out, winding)
    return out, winding


def bumpy_sphere(seed: int, subdivisions: int = 2) -> np.ndarray:
    """A closed, non-convex, star-shaped mesh: an icosphere with random radii (mm)."""
    sphere = trimesh.creation.icosphere(subdivisions=subdivisions, radius=1.0)
    rng = np.random.default_rng(seed)
    radii = rng.uniform(8.0, 14.0, size=len(sphere.vertices))
    return np.asarray(sphere.vertices * radii[:, None])[sphere.faces]


def query_points(triangles: np.ndarray, seed: int, count: int = 300) -> np.ndarray:
    """Points near, on and inside the mesh, and some far off."""
    rng = np.random.default_rng(seed)
    pick = rng.integers(0, len(triangles), count)
    weights = rng.dirichlet(np.ones(3), count)
    on_surface = np.einsum("pk,pkc->pc", weights, triangles[pick])
    near = on_surface + rng.normal(scale=1.0, size=(count, 3))
    far = rng.uniform(-40, 40, size=(count // 3, 3))
    return np.concatenate([on_surface[: count // 3], near, far, 0.3 * near[: count // 3]])


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31 - 1), subdivisions=st.integers(0, 3))
def test_closed_mesh_distance_and_sign_equal_brute_force(seed, subdivisions):
    """On a random closed non-convex mesh: |distance| equals brute force to 1e-9 mm and the sign
    equals the brute-force winding number's wherever the point is off the surface."""
    triangles = bumpy_sphere(seed, subdivisions)
    points = query_points(triangles, seed)
    distance, _, _ = point_distances(Scene((Mesh(triangles),)), points)
    brute, winding = brute_force(points, triangles)
    np.testing.assert_allclose(np.abs(distance), brute, rtol=0, atol=1e-9)
    off = brute > 1e-6
    assert np.array_equal(distance[off] < 0, np.abs(winding[off]) > 0.5)
    assert (distance < -1e-3).any() and (distance > 1e-3).any()


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31 - 1), count=st.integers(1, 400))
def test_open_triangle_soup_distance_equals_brute_force(seed, count):
    """Random (overlapping, open) triangles: unsigned distances equal brute force to 1e-9 mm."""
    rng = np.random.default_rng(seed)
    centres = rng.uniform(-20, 20, size=(count, 1, 3))
    triangles = centres + rng.normal(scale=rng.uniform(0.1, 6.0), size=(count, 3, 3))
    points = np.concatenate([query_points(triangles, seed, 90), rng.normal(size=(5, 3)) * 60])
    distance, _, _ = point_distances(Scene((Mesh(triangles, solid=False),)), points)
    np.testing.assert_allclose(distance, brute_force(points, triangles)[0], rtol=0, atol=1e-9)


def test_bounded_queries_and_several_meshes():
    """Two meshes and a sphere: the nearest of all (tree offsets right), and each obstacle's
    index; points beyond every obstacle's reach report none when bounded."""
    first = bumpy_sphere(1)
    second = bumpy_sphere(2) + np.array([60.0, 0, 0])
    scene = Scene((Mesh(first), Sphere([0, 60, 0], 5), Mesh(second)))
    points = np.concatenate([query_points(first, 3, 60), query_points(second, 4, 60)])
    distance, _, index = point_distances(scene, points)
    d1, w1 = brute_force(points, first)
    d2, w2 = brute_force(points, second)
    signed1 = np.where(np.abs(w1) > 0.5, -d1, d1)
    signed2 = np.where(np.abs(w2) > 0.5, -d2, d2)
    ball = np.linalg.norm(points - [0, 60, 0], axis=1) - 5
    expected = np.min([signed1, ball, signed2], axis=0)
    np.testing.assert_allclose(distance, expected, rtol=0, atol=1e-9)
    assert np.array_equal(index, np.argmin([signed1, ball, signed2], axis=0))


def test_inward_oriented_mesh_is_signed_the_same():
    """Flipping every triangle (normals inwards) changes no signed distance."""
    triangles = bumpy_sphere(5)
    points = query_points(triangles, 6)
    outward = point_distances(Scene((Mesh(triangles),)), points)[0]
    flipped = Mesh(triangles[:, ::-1])
    assert flipped.index.inward and not Mesh(triangles).index.inward
    np.testing.assert_allclose(point_distances(Scene((flipped,)), points)[0], outward, atol=1e-9)


def test_degenerate_triangles_are_left_out_and_counted():
    """Zero-area triangles (repeated and collinear vertices) are counted and skipped; the rest
    is still a closed mesh with the same distances."""
    triangles = bumpy_sphere(7)
    a, b = triangles[:5, 0], triangles[:5, 1]
    repeated = np.stack([a, a, b], axis=1)
    collinear = np.stack([a, b, 0.5 * (a + b)], axis=1)
    mesh = Mesh(np.concatenate([triangles, repeated, collinear]))
    assert mesh.index.degenerate == 10
    assert len(mesh.index.arrays.triangles) == len(triangles)
    points = query_points(triangles, 8)
    expected = point_distances(Scene((Mesh(triangles),)), points)[0]
    np.testing.assert_allclose(point_distances(Scene((mesh,)), points)[0], expected, atol=1e-12)
    with pytest.raises(SceneError, match="degenerate"):
        Mesh(repeated)


def test_open_mesh_flagged_solid_warns_and_uses_winding_number():
    """A solid mesh with a hole warns (open edges counted) and is still signed correctly."""
    triangles = bumpy_sphere(9)[1:]  # one triangle removed: three open edges
    with pytest.warns(ContiplanWarning, match="3 edges"):
        mesh = Mesh(triangles, solid=True)
    assert not mesh.index.closed
    points = query_points(triangles, 10)
    brute, winding = brute_force(points, triangles)
    distance = point_distances(Scene((mesh,)), points)[0]
    np.testing.assert_allclose(np.abs(distance), brute, atol=1e-9)
    off = brute > 1e-6
    assert np.array_equal(distance[off] < 0, np.abs(winding[off]) > 0.5)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        Mesh(triangles, solid=False)  # a shell: no warning


def test_tree_is_balanced_and_checked():
    """Leaves hold at most LEAF_SIZE triangles, the depth is log2, and check_index refuses an
    index of other triangles."""
    triangles = bumpy_sphere(11, subdivisions=4)
    index = build_index(triangles)
    counts = index.arrays.nodes[:, NODE_COUNT]
    assert counts.max() <= 4 and counts.sum() == len(triangles)
    assert len(index.arrays.nodes) <= 2 * len(triangles)
    assert check_index(index, triangles)
    assert not check_index(index, triangles + 1e-9)
    assert not check_index(index, triangles[:-1])
    with pytest.raises(SceneError, match="does not fit"):
        Mesh(triangles[::-1], index=index)
