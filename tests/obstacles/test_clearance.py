"""Tests of contiplan.obstacles.clearance against closed forms and brute-force computations."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from contiplan.kinematics.pcc import backbone_points
from contiplan.obstacles.clearance import (
    CLEARANCE_SAMPLES,
    body_clearance,
    body_clearances,
    clearance_profile,
    keeps_clearance_kernel,
    point_distances,
)
from contiplan.obstacles.scene import Box, Capsule, Mesh, Scene, Sphere

coordinate = st.floats(-60.0, 60.0)
points3 = st.tuples(coordinate, coordinate, coordinate)


def brute_capsule(p, a, b, r):
    """Distance to a capsule by dense sampling of its axis (independent of the kernel)."""
    t = np.linspace(0.0, 1.0, 20001)[:, None]
    axis = a + t * (b - a)
    return np.linalg.norm(axis - p, axis=1).min() - r


def brute_box(p, center, size):
    """Signed distance to an axis-aligned box from its definition, by dense face sampling."""
    lo, hi = center - size / 2, center + size / 2
    inside = np.all((p > lo) & (p < hi))
    grid = np.linspace(0.0, 1.0, 201)
    u, v = np.meshgrid(grid, grid)
    best = np.inf
    for axis in range(3):
        others = [k for k in range(3) if k != axis]
        for value in (lo[axis], hi[axis]):
            face = np.empty((u.size, 3))
            face[:, axis] = value
            face[:, others[0]] = lo[others[0]] + u.ravel() * size[others[0]]
            face[:, others[1]] = lo[others[1]] + v.ravel() * size[others[1]]
            best = min(best, np.linalg.norm(face - p, axis=1).min())
    return -best if inside else best


@settings(max_examples=40, deadline=None)
@given(points3)
def test_sphere_closed_form(p):
    """A sphere's signed distance is |p - c| - r and its normal points from c to p."""
    p = np.array(p)
    c, r = np.array([5.0, -3.0, 10.0]), 12.0
    d, normal, index = point_distances(Scene((Sphere(c, r),)), p[None])
    assert d[0] == pytest.approx(np.linalg.norm(p - c) - r, abs=1e-9)
    if np.linalg.norm(p - c) > 1e-6:
        np.testing.assert_allclose(normal[0], (p - c) / np.linalg.norm(p - c), atol=1e-9)
    assert index[0] == 0


@settings(max_examples=25, deadline=None)
@given(points3)
def test_capsule_matches_dense_axis_sampling(p):
    """A capsule's distance matches the minimum over a densely sampled axis, minus the radius."""
    p = np.array(p)
    a, b, r = np.array([-20.0, 5.0, 0.0]), np.array([30.0, -10.0, 25.0]), 4.0
    d = point_distances(Scene((Capsule(a, b, r),)), p[None])[0][0]
    assert d == pytest.approx(brute_capsule(p, a, b, r), abs=5e-3)


@settings(max_examples=25, deadline=None)
@given(points3)
def test_box_matches_dense_face_sampling(p):
    """A box's signed distance matches dense sampling of its faces (negative inside)."""
    p = np.array(p)
    center, size = np.array([3.0, -4.0, 6.0]), np.array([40.0, 30.0, 50.0])
    d = point_distances(Scene((Box(center, size),)), p[None])[0][0]
    assert d == pytest.approx(brute_box(p, center, size), abs=0.2)


def test_nearest_of_several_obstacles_and_empty_scene():
    """The distance is the minimum over obstacles with that obstacle's index; empty: inf, -1."""
    scene = Scene((Sphere([100, 0, 0], 1), Sphere([0, 0, 10], 2), Box([0, 50, 0], [2, 2, 2])))
    d, _, index = point_distances(scene, np.array([[0.0, 0, 0], [0, 45, 0]]))
    np.testing.assert_allclose(d, [8.0, 4.0])
    assert index.tolist() == [1, 2]
    d, _, index = point_distances(Scene(()), np.zeros((2, 3)))
    assert np.all(np.isinf(d)) and index.tolist() == [-1, -1]


def test_box_mesh_equals_box_primitive():
    """A closed box mesh (trimesh) gives the same signed distances as the Box primitive."""
    trimesh = pytest.importorskip("trimesh")
    box = trimesh.creation.box(extents=(30.0, 20.0, 10.0))
    box.apply_translation((5.0, 0.0, 40.0))
    mesh_scene = Scene((Mesh(box.triangles, solid=True),))
    box_scene = Scene((Box([5, 0, 40], [30, 20, 10]),))
    rng = np.random.default_rng(0)
    points = rng.uniform([-30, -30, 20], [40, 30, 60], size=(500, 3))
    d_mesh, n_mesh, _ = point_distances(mesh_scene, points)
    d_box, n_box, _ = point_distances(box_scene, points)
    np.testing.assert_allclose(d_mesh, d_box, atol=1e-9)
    assert (d_mesh < 0).any() and (d_mesh > 0).any()
    outside = d_box > 1e-6
    np.testing.assert_allclose(n_mesh[outside], n_box[outside], atol=1e-9)


def test_mesh_distance_matches_surface_sampler():
    """An icosphere's distance matches the minimum over many surface samples (brute force)."""
    trimesh = pytest.importorskip("trimesh")
    sphere = trimesh.creation.icosphere(subdivisions=2, radius=15.0)
    scene = Scene((Mesh(sphere.triangles, solid=True),))
    samples, _ = trimesh.sample.sample_surface_even(sphere, 60000, seed=3)
    rng = np.random.default_rng(2)
    direction = rng.normal(size=(50, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    points = direction * rng.uniform(16.0, 40.0, size=(50, 1))
    d = point_distances(scene, points)[0]
    brute = np.array([np.linalg.norm(samples - p, axis=1).min() for p in points])
    assert np.all(d <= brute + 1e-9)  # samples lie on the surface: never nearer than it
    np.testing.assert_allclose(d, brute, atol=0.3)
    # inside the closed mesh the distance is negative (winding number)
    inside = point_distances(scene, direction[:10] * 5.0)[0]
    assert np.all(inside < -8.0)


def test_open_mesh_is_a_shell():
    """An open mesh (one triangle) has unsigned distance on both sides."""
    tri = np.array([[[0.0, 0, 0], [10, 0, 0], [0, 10, 0]]])
    scene = Scene((Mesh(tri, solid=False),))
    d = point_distances(scene, np.array([[1.0, 1, 3], [1.0, 1, -3], [-4.0, 0, 3]]))[0]
    np.testing.assert_allclose(d, [3.0, 3.0, 5.0])


def test_body_clearance_matches_dense_backbone(sim3):
    """Body clearance equals a brute-force minimum over a dense backbone, radius subtracted."""
    config = np.array([60.0, 80, 70, 0.3, 2.0, -1.0, 0.6, 0.9, 0.4])
    scene = Scene((Sphere([30, 10, 90], 8), Capsule([-40, 0, 150], [40, 30, 160], 3)))
    dense = backbone_points(config, 2000)
    centers = [np.array([30.0, 10, 90]), None]
    sphere_d = np.linalg.norm(dense - centers[0], axis=1) - 8
    capsule_d = np.array([brute_capsule(p, np.array([-40.0, 0, 150]), np.array([40.0, 30, 160]),
                                        3) for p in dense[::20]])  # fmt: skip
    radius = 5.0  # every sim3 segment
    brute = min(sphere_d.min(), capsule_d.min()) - radius
    fine = body_clearance(sim3, config, scene, samples_per_segment=2000)
    assert fine == pytest.approx(brute, abs=0.05)
    coarse = body_clearance(sim3, config, scene)
    assert brute - 1e-9 <= coarse + 0.05 and coarse <= brute + 1.0
    per_sample = body_clearances(sim3, config, scene, 10)
    assert per_sample.shape == (30,)
    profile = clearance_profile(sim3, np.vstack([config, sim3.initial_config()]), scene)
    assert profile[0] == pytest.approx(coarse)
    assert profile[1] == pytest.approx(body_clearance(sim3, sim3.initial_config(), scene))


def test_segment_radius_is_subtracted(sim3):
    """A point obstacle (radius 0) beside the straight body: clearance = distance - radius."""
    scene = Scene((Sphere([20.0, 0, 80], 0.0),))
    assert body_clearance(sim3, sim3.initial_config(), scene, 61) == pytest.approx(15.0)


def test_bounded_clearance_check_decides_as_full_clearances(sim3):
    """``keeps_clearance_kernel`` (bounded queries, the reference only when needed) decides as
    the full per-sample clearances do: clearance(config) >= min(safe, clearance(reference)),
    on random pairs of nearby configurations beside a sphere, a capsule, a box and a closed
    mesh placed at the reference body's samples, with safe distances on both sides."""
    trimesh = pytest.importorskip("trimesh")
    rng = np.random.default_rng(7)
    low = np.concatenate([sim3.length_min, np.full(3, -np.pi), np.zeros(3)])
    high = np.concatenate([sim3.length_max, np.full(3, np.pi), np.full(3, 0.5 * np.pi)])
    samples = np.empty((3 * CLEARANCE_SAMPLES, 3))
    decisions, branches = set(), set()
    for _ in range(150):
        reference = rng.uniform(low, high)
        config = reference + rng.normal(0.0, 2.0, 9) * (high - low) / 100
        body = backbone_points(reference, CLEARANCE_SAMPLES)
        anchors = body[rng.choice(len(body), 4)] + rng.normal(0.0, 1.0, (4, 3)) * 12.0
        ball = trimesh.creation.icosphere(subdivisions=2, radius=6.0)
        ball.apply_translation(anchors[3])
        scene = Scene(
            (
                Sphere(anchors[0], 4.0),
                Capsule(anchors[1], anchors[1] + rng.normal(0.0, 10.0, 3), 2.0),
                Box(anchors[2], rng.uniform(2.0, 10.0, 3)),
                Mesh(ball.triangles, solid=True),
            )
        )
        safe = float(rng.uniform(-2.0, 10.0))
        full = body_clearances(sim3, config, scene).min()
        needed = min(safe, body_clearances(sim3, reference, scene).min())
        keeps = keeps_clearance_kernel(config, reference, sim3.radius, CLEARANCE_SAMPLES,
                                       *scene.arrays, safe, samples)  # fmt: skip
        assert keeps == (full >= needed)
        decisions.add(bool(keeps))
        branches.add(bool(full >= safe))
    assert decisions == {True, False} and branches == {True, False}
