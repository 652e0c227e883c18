"""Tests of contiplan.obstacles.sdf: a mesh's sampled distance grid against the exact tree."""

from __future__ import annotations

import json
import math
import os
import stat

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from contiplan.cli import main
from contiplan.errors import SceneError
from contiplan.kinematics.pcc import backbone_points
from contiplan.kinematics.robot import load_robot
from contiplan.obstacles import Mesh, Scene, body_clearance, load_mesh, load_scene, point_distances
from contiplan.obstacles import sdf as sdf_module
from contiplan.obstacles.clearance import CLEARANCE_SAMPLES
from contiplan.obstacles.sdf import MAX_SDF_NODES, build_grid, error_bound, sdf_cache_path
from tests.obstacles.test_bvh import brute_force, bumpy_sphere, query_points
from tests.obstacles.test_mesh_cache import PATH3, beside_path3, export_sphere, fails_if_it_blocks

trimesh = pytest.importorskip("trimesh")


def grid_scene(triangles: np.ndarray, spacing: float, band: float | None = None,
               solid: bool = True) -> tuple[Scene, Scene]:  # fmt: skip
    """The same mesh without and with a grid."""
    mesh = Mesh(triangles, solid=solid)
    grid = build_grid(mesh.index, solid, spacing, band)
    sampled = Mesh(mesh.triangles, solid=solid, index=mesh.index, sdf=grid)
    return Scene((mesh,)), Scene((sampled,))


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31 - 1), spacing=st.floats(0.4, 2.0))
def test_nodes_hold_the_exact_clamped_distance(seed, spacing):
    """Every node holds the brute-force signed distance clamped to the band, to float32."""
    triangles = bumpy_sphere(seed, 1)
    mesh = Mesh(triangles)
    grid = build_grid(mesh.index, True, spacing, None)
    axes = [grid.origin[a] + spacing * np.arange(grid.values.shape[a]) for a in range(3)]
    nodes = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    distance, winding = brute_force(nodes, mesh.index.arrays.triangles)
    signed = np.where(np.abs(winding) > 0.5, -distance, distance)
    expected = np.clip(signed, -grid.band, grid.band)
    np.testing.assert_allclose(grid.values.reshape(-1), expected, rtol=2.0**-24, atol=1e-12)
    assert (grid.values < 0).any() and (grid.values == grid.band).any()


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31 - 1), spacing=st.floats(0.3, 2.5), solid=st.booleans())
def test_grid_distance_within_the_bound_and_never_above_the_exact(seed, spacing, solid):
    """On random points near, on, inside and far from a random closed mesh (a solid, or the
    same surface as a shell): the grid's distance is at most the exact one and at least the
    exact one minus twice the error bound (interp within the bound, minus the bound)."""
    triangles = bumpy_sphere(seed, 2)
    exact_scene, grid_scene_ = grid_scene(triangles, spacing, solid=solid)
    points = query_points(triangles, seed, 400)
    exact, _, _ = point_distances(exact_scene, points)
    sampled, _, _ = point_distances(grid_scene_, points)
    error = grid_scene_.obstacles[0].sdf.error
    band = grid_scene_.obstacles[0].sdf.band
    assert error == pytest.approx(math.sqrt(3) / 2 * spacing, rel=1e-4)
    considered = exact >= -band  # deeper inside, only "in contact" is promised
    assert np.all(sampled[considered] <= exact[considered])
    assert np.all(sampled >= exact - 2 * error - 1e-12)
    assert np.all(sampled[~considered] < 0)
    # and the grid did answer most of them (not the tree everywhere)
    assert np.count_nonzero(sampled < exact - 1e-9) > len(points) // 4


def test_conservative_body_clearance_and_normals(tmp_path):
    """The body clearance from a grid never exceeds the exact one and is within twice the
    bound of it; near the surface the grid's normal points along the exact one."""
    robot = load_robot("sim3")
    triangles = bumpy_sphere(3, 3)
    centre = np.array(beside_path3(12.0))
    exact_scene, sampled_scene = grid_scene(triangles + centre, 0.5)
    error = sampled_scene.obstacles[0].sdf.error
    rng = np.random.default_rng(1)
    configs = np.array([[80, 80, 80, 0, 2.0, 1.0, 0.3, 0.6, 0.9]]) + rng.normal(
        scale=[5, 5, 5, 0.3, 0.3, 0.3, 0.1, 0.1, 0.1], size=(40, 9)
    )
    for config in configs:
        exact = body_clearance(robot, config, exact_scene)
        sampled = body_clearance(robot, config, sampled_scene)
        assert exact - 2 * error - 1e-9 <= sampled <= exact
    points = query_points(triangles + centre, 5, 300)
    exact, exact_normals, _ = point_distances(exact_scene, points)
    sampled, normals, _ = point_distances(sampled_scene, points)
    near = (np.abs(exact) > 2.0) & (np.abs(exact) < 5.0)
    assert np.median(np.einsum("ij,ij->i", normals[near], exact_normals[near])) > 0.99


@pytest.mark.parametrize(
    ("spacing", "band", "message"),
    [
        (0.0, None, "positive finite"),
        (-1.0, None, "positive finite"),
        (math.nan, None, "positive finite"),
        (math.inf, None, "positive finite"),
        ("fine", None, "positive finite"),
        (True, None, "positive finite"),
        (1.0, 1.5, "at least 2 spacings"),
        (1.0, math.nan, "positive finite"),
        (1e-3, None, "allowed"),
    ],
)
def test_bad_spacing_refused(spacing, band, message):
    """A spacing that is not a positive number, a band under 2 spacings, or a grid of more than
    MAX_SDF_NODES nodes is a SceneError, before any grid is allocated."""
    mesh = Mesh(bumpy_sphere(0, 1))
    with pytest.raises(SceneError, match=message):
        build_grid(mesh.index, True, spacing, band)


def test_node_cap_counts_nodes():
    """A grid just over the cap is refused and one under it is laid out."""
    lower, upper = np.zeros(3), np.array([10.0, 10.0, 10.0])
    side = round(MAX_SDF_NODES ** (1 / 3))  # nodes an axis at the cap
    spacing = 10.0 / (side - 5)  # nodes: ceil(10 / spacing) + 4 (band) + 1
    layout = sdf_module.grid_layout(lower, upper, spacing * 1.01, 2 * spacing * 1.01, "m")
    assert math.prod(layout[3]) <= MAX_SDF_NODES
    with pytest.raises(SceneError, match="allowed"):
        sdf_module.grid_layout(lower, upper, spacing * 0.9, 2 * spacing * 0.9, "m")


def test_open_solid_refused():
    """An open mesh flagged solid has no Lipschitz signed distance to sample: refused."""
    triangles = bumpy_sphere(0, 1)[1:]
    with pytest.warns(Warning):
        mesh = Mesh(triangles, solid=True)
    with pytest.raises(SceneError, match="closed solid"):
        build_grid(mesh.index, True, 1.0, None)


@pytest.fixture
def count_grid_builds(monkeypatch):
    calls = []
    real = sdf_module.build_grid

    def counting(*args, **kwargs):
        calls.append(args[2])
        return real(*args, **kwargs)

    monkeypatch.setattr(sdf_module, "build_grid", counting)
    return calls


def test_grid_cache_hit_and_invalidation(tmp_path, count_grid_builds):
    """The grid is cached next to the mesh: reused for the same file and options, rebuilt for
    another spacing, band, file content, or a corrupt cache, and never trusted when stale."""
    stl = export_sphere(tmp_path / "ball.stl")
    first = load_mesh(stl, sdf_spacing=1.0)
    assert sdf_cache_path(stl).is_file() and count_grid_builds == [1.0]
    second = load_mesh(stl, sdf_spacing=1.0)
    assert count_grid_builds == [1.0]
    np.testing.assert_array_equal(first.sdf.values, second.sdf.values)
    assert second.sdf.error == first.sdf.error
    load_mesh(stl, sdf_spacing=0.8)
    assert count_grid_builds == [1.0, 0.8]
    load_mesh(stl, sdf_spacing=0.8, sdf_band=5.0)
    assert count_grid_builds == [1.0, 0.8, 0.8]
    # a flipped byte in the stored values: the digest does not match, rebuilt
    data = bytearray(sdf_cache_path(stl).read_bytes())
    data[-5] ^= 0x40
    sdf_cache_path(stl).write_bytes(bytes(data))
    rebuilt = load_mesh(stl, sdf_spacing=0.8, sdf_band=5.0)
    assert count_grid_builds == [1.0, 0.8, 0.8, 0.8]
    assert np.all(np.isfinite(rebuilt.sdf.values))
    sdf_cache_path(stl).write_bytes(b"not a zip")
    load_mesh(stl, sdf_spacing=0.8, sdf_band=5.0)
    assert len(count_grid_builds) == 5
    # another mesh in the same file: the cached grid of the old one is not used
    export_sphere(stl, radius=12.0)
    bigger = load_mesh(stl, sdf_spacing=0.8, sdf_band=5.0)
    assert len(count_grid_builds) == 6 and bigger.sdf.values.shape > rebuilt.sdf.values.shape
    load_mesh(stl, sdf_spacing=0.8, sdf_band=5.0, cache=False)
    assert len(count_grid_builds) == 7


@pytest.mark.parametrize(
    ("sdf", "message"),
    [
        ("0.5", "must be a table"),
        ("{band = 3.0}", "must be a table"),
        ("{spacing = 0.5, bands = 3.0}", "must be a table"),
        ("{spacing = 0}", "positive finite"),
        ("{spacing = nan}", "positive finite"),
        ("{spacing = 0.0001}", "allowed"),
    ],
)
def test_bad_sdf_in_scene_file_exit_2(tmp_path, capsys, sdf, message):
    """A bad sdf table in a scene file: exit 2, one line naming the mesh table, no result."""
    export_sphere(tmp_path / "ball.stl")
    scene = tmp_path / "scene.toml"
    scene.write_text(f'safe_distance = 5\n[[mesh]]\nfile = "ball.stl"\nsdf = {sdf}\n'
                     f"translate = {beside_path3(10.0)}\n", encoding="utf-8")  # fmt: skip
    out = tmp_path / "r.json"
    status = main(["track", "--robot", "sim3", "--path", PATH3, "--planner", "pahf",
                   "--obstacles", str(scene), "--out", str(out)])  # fmt: skip
    err = capsys.readouterr().err
    errors = [line for line in err.splitlines() if line.startswith("contiplan: error:")]
    assert status == 2 and len(errors) == 1 and message in errors[0] and "[[mesh]] #1" in errors[0]
    assert not out.exists() and "Traceback" not in err


def test_scene_with_grid_end_to_end(tmp_path):
    """A scene whose mesh has a grid, tracked by PAHF with the posture adjustment through the
    CLI: the adjustment works, the reported clearance is the grid's (below the exact one over
    every triangle, within twice the bound of it), and the body keeps at least the clearance
    that the exact run reports minus twice the bound."""
    export_sphere(tmp_path / "ball.stl", radius=11.0, subdivisions=3)
    text = (f'safe_distance = 5\n[[mesh]]\nfile = "ball.stl"\ntranslate = {beside_path3(10.0)}\n'
            "sdf = {spacing = 0.4, band = 12.0}\n")  # fmt: skip
    (tmp_path / "grid.toml").write_text(text, encoding="utf-8")
    (tmp_path / "exact.toml").write_text(text.rsplit("sdf", 1)[0], encoding="utf-8")
    results = {}
    for name in ("grid", "exact"):
        out = tmp_path / f"{name}.json"
        scene = str(tmp_path / f"{name}.toml")
        status = main(["track", "--robot", "sim3", "--path", PATH3, "--planner", "pahf",
                       "--obstacles", scene, "--out", str(out)])  # fmt: skip
        assert status == 0
        results[name] = json.loads(out.read_text())
    grid = load_scene(tmp_path / "grid.toml").obstacles[0].sdf
    assert grid.error == pytest.approx(error_bound(0.4, 12.0))
    data = results["grid"]
    assert data["adjusted_steps"] > 0
    robot = load_robot("sim3")
    configs = np.array(data["configs"])
    samples = np.concatenate([backbone_points(c, CLEARANCE_SAMPLES) for c in configs])
    mesh = load_scene(tmp_path / "exact.toml").obstacles[0]
    distance, winding = brute_force(samples, mesh.index.arrays.triangles)
    assert np.all(np.abs(winding) < 0.5)
    radii = np.tile(np.repeat(robot.radius, CLEARANCE_SAMPLES), len(configs))
    exact = (distance - radii).min()
    # strictly below: the grid answered (band 12 > safe 5 + radius 5 + 2 errors)
    assert exact - 2 * grid.error - 1e-9 <= data["min_clearance_mm"] < exact - 1e-3
    assert exact >= results["exact"]["min_clearance_mm"] - 2 * grid.error


def test_two_meshes_with_grids_and_one_without():
    """Grids stacked in one scene answer as each alone: the nearest of the single-mesh scenes."""
    first = grid_scene(bumpy_sphere(1, 1), 0.7)[1].obstacles[0]
    moved = bumpy_sphere(2, 1) + np.array([40.0, 0.0, 0.0])
    second = grid_scene(moved, 0.5, 3.0)[1].obstacles[0]
    plain = Mesh(bumpy_sphere(3, 1) + np.array([0.0, 40.0, 0.0]))
    points = np.random.default_rng(0).uniform(-20, 60, size=(3000, 3))
    alone = np.stack([point_distances(Scene((m,)), points)[0] for m in (first, second, plain)])
    together, _, index = point_distances(Scene((first, plain, second)), points)
    np.testing.assert_array_equal(together, alone.min(axis=0))
    assert set(np.unique(index)) == {0, 1, 2}


def test_the_interpolation_bound_is_tight():
    """A tiny closed tetrahedron at a cell's centre: the interpolated distance there is nearly
    (sqrt 3 / 2) h above the exact one (the bound cannot be lowered), and within it."""
    h, e = 1.0, 1e-3
    tiny = e * np.array([[1.0, 1.0, 1.0], [1.0, -1.0, -1.0], [-1.0, 1.0, -1.0],
                         [-1.0, -1.0, 1.0]])  # fmt: skip
    faces = np.array([[0, 1, 2], [0, 3, 1], [0, 2, 3], [1, 3, 2]])
    mesh = Mesh(tiny[faces])
    # the grid starts at the box's corner (-e) less the band: 0 is then a cell centre
    grid = build_grid(mesh.index, True, h, 2.5 * h - e)
    np.testing.assert_allclose(grid.origin, -2.5 * h)
    at = np.zeros((1, 3))
    exact = point_distances(Scene((mesh,)), at)[0][0]
    sampled = point_distances(Scene((Mesh(mesh.triangles, index=mesh.index, sdf=grid),)), at)
    interpolated = sampled[0][0] + grid.error
    assert 0.99 * math.sqrt(3) / 2 * h < interpolated - exact <= grid.error


def test_fifo_or_folder_in_the_grid_cache_place(tmp_path, count_grid_builds):
    """A FIFO where the grid's cache would be (a plain read would block) or a folder there:
    the grid is built, the mesh loads, and the FIFO or folder is left as it was."""
    stl = export_sphere(tmp_path / "ball.stl")
    where = sdf_cache_path(stl)
    os.mkfifo(where)
    with fails_if_it_blocks():
        mesh = load_mesh(stl, sdf_spacing=1.0)
    assert count_grid_builds == [1.0] and stat.S_ISFIFO(os.lstat(where).st_mode)
    assert point_distances(Scene((mesh,)), np.zeros((1, 3)))[0][0] < -9.0
    where.unlink()
    where.mkdir()
    assert load_mesh(stl, sdf_spacing=1.0).sdf is not None and where.is_dir()
    assert count_grid_builds == [1.0, 1.0]
