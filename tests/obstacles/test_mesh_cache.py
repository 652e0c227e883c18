"""Tests of mesh files: the index cache next to the file, ``solid``, a scanned-style mesh."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import stat

import numpy as np
import pytest

from contiplan.cli import main
from contiplan.errors import SceneError
from contiplan.kinematics.pcc import backbone_points
from contiplan.kinematics.robot import load_robot
from contiplan.metrics import SAMPLES_PER_SEGMENT, reference_track
from contiplan.obstacles import bvh, load_mesh, load_scene, point_distances
from contiplan.obstacles.bvh import cache_path, read_cached_index, write_cached_index
from contiplan.obstacles.clearance import CLEARANCE_SAMPLES
from contiplan.obstacles.scene import Scene
from contiplan.paths.path import Path
from contiplan.paths.polyline import nearest_points
from contiplan.planners.pahf import PAHF
from contiplan.safe_io import read_npz
from contiplan.scenarios import SIM3_PATHS
from tests.obstacles.test_bvh import brute_force

trimesh = pytest.importorskip("trimesh")


def export_sphere(path, radius=10.0, subdivisions=2):
    trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius).export(path)
    return path


@contextlib.contextmanager
def fails_if_it_blocks(seconds: int = 20):
    """Fail the test if the block takes more than ``seconds`` (a read blocked on a FIFO)."""
    previous = signal.signal(signal.SIGALRM, lambda *_: pytest.fail("reading the FIFO blocked"))
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


@pytest.fixture
def count_builds(monkeypatch):
    """Counts calls of build_index made by the loader."""
    calls = []
    real = bvh.build_index

    def counting(triangles, *args, **kwargs):
        calls.append(len(triangles))
        return real(triangles, *args, **kwargs)

    monkeypatch.setattr("contiplan.obstacles.loading.build_index", counting)
    return calls


def test_cache_is_written_then_used(tmp_path, count_builds):
    """The first load builds and writes the cache, the second builds nothing and answers the
    same distances."""
    stl = export_sphere(tmp_path / "ball.stl")
    first = load_mesh(stl)
    assert cache_path(stl).is_file() and count_builds == [320]
    second = load_mesh(stl)
    assert count_builds == [320]
    points = np.random.default_rng(0).uniform(-15, 15, size=(200, 3))
    np.testing.assert_array_equal(
        point_distances(Scene((first,)), points)[0], point_distances(Scene((second,)), points)[0]
    )


def test_changed_file_or_options_rebuild(tmp_path, count_builds):
    """A changed mesh file, or another scale, is not answered from the old cache."""
    stl = export_sphere(tmp_path / "ball.stl")
    load_mesh(stl)
    export_sphere(stl, radius=20.0)  # same name, other content
    mesh = load_mesh(stl)
    assert count_builds == [320, 320]
    distance = point_distances(Scene((mesh,)), np.zeros((1, 3)))[0]
    assert distance[0] < -19.0  # the new, larger ball
    load_mesh(stl, scale=2.0)
    assert len(count_builds) == 3


def test_corrupt_or_foreign_cache_is_rebuilt(tmp_path, count_builds):
    """A cache that is not an npz, or holds another mesh's index under this file's key, is
    rebuilt and overwritten, never used."""
    stl = export_sphere(tmp_path / "ball.stl")
    load_mesh(stl)
    where = cache_path(stl)
    where.write_bytes(b"not a cache")
    load_mesh(stl)
    assert len(count_builds) == 2
    key = read_npz(where, "mesh index cache")[1]["key"]
    other = bvh.build_index(trimesh.creation.icosphere(subdivisions=2, radius=3.0).triangles)
    assert write_cached_index(where, key, other)
    triangles = load_mesh(stl, cache=False).triangles
    assert read_cached_index(where, key, triangles) is None
    mesh = load_mesh(stl)
    assert len(count_builds) == 4
    assert point_distances(Scene((mesh,)), np.zeros((1, 3)))[0][0] < -9.0


def test_a_fifo_in_the_cache_place_is_neither_read_nor_replaced(tmp_path, count_builds):
    """A FIFO where the cache would be (nothing writes to it: a plain read would block for
    ever) is skipped: the index is built, the FIFO is left as it was."""
    stl = export_sphere(tmp_path / "ball.stl")
    where = cache_path(stl)
    os.mkfifo(where)
    with fails_if_it_blocks():
        mesh = load_mesh(stl)
    assert len(count_builds) == 1 and stat.S_ISFIFO(os.lstat(where).st_mode)
    assert point_distances(Scene((mesh,)), np.zeros((1, 3)))[0][0] < -9.0


def test_unwritable_cache_loads_without_error(tmp_path):
    """When the cache cannot be written (here its name is taken by a folder, which stops root
    too; and a read-only folder where the user is not root) the mesh loads, unchanged, and no
    temporary file is left behind."""
    stl = export_sphere(tmp_path / "ball.stl")
    cache_path(stl).mkdir()
    assert load_mesh(stl).index.closed
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ball.stl", cache_path(stl).name]
    if os.geteuid() == 0:
        return
    folder = tmp_path / "ro"
    folder.mkdir()
    stl = export_sphere(folder / "ball.stl")
    folder.chmod(0o555)
    try:
        assert load_mesh(stl).index.closed
        assert sorted(p.name for p in folder.iterdir()) == ["ball.stl"]
    finally:
        folder.chmod(0o755)


def test_solid_key(tmp_path):
    """solid = true refuses an open mesh with one line naming it; solid = false makes a closed
    mesh a shell; by default a closed mesh is a solid and an open one a shell."""
    sphere = trimesh.creation.icosphere(subdivisions=1, radius=10.0)
    open_mesh = trimesh.Trimesh(sphere.vertices, sphere.faces[1:])
    open_mesh.export(tmp_path / "open.stl")
    sphere.export(tmp_path / "closed.stl")

    def scene(file, solid=None):
        text = f'safe_distance = 1\n[[mesh]]\nfile = "{file}"\n'
        if solid is not None:
            text += f"solid = {solid}\n"
        path = tmp_path / "scene.toml"
        path.write_text(text, encoding="utf-8")
        return load_scene(path)

    with pytest.raises(SceneError, match=r"open\.stl is not closed \(3 edges"):
        scene("open.stl", "true")
    with pytest.raises(SceneError, match="solid must be true or false"):
        scene("open.stl", '"yes"')
    assert not scene("open.stl").obstacles[0].solid
    assert scene("closed.stl").obstacles[0].solid
    assert not scene("closed.stl", "false").obstacles[0].solid


def scanned_mesh(seed=0):
    """A scan-like closed surface: a noisy ellipsoid of 20,480 small triangles, plus collapsed
    and collinear triangles as scanners leave them."""
    sphere = trimesh.creation.icosphere(subdivisions=5, radius=1.0)
    rng = np.random.default_rng(seed)
    vertices = sphere.vertices * np.array([12.0, 11.0, 10.0])
    vertices += rng.normal(scale=0.05, size=vertices.shape)
    faces = sphere.faces
    picked = faces[rng.choice(len(faces), 40, replace=False)]
    collapsed = np.stack([picked[:, 0], picked[:, 0], picked[:, 1]], axis=1)
    return np.asarray(vertices[np.concatenate([faces, collapsed])]), len(faces)


PATH3 = "pcc:" + ",".join(str(v) for v in SIM3_PATHS["Path3"])


def beside_path3(reach: float) -> list[float]:
    """A centre ``reach`` + 2 mm beyond the body where plain PAHF's body bulges out of Path3's
    track at the last step (the body then comes within safe_distance)."""
    robot = load_robot("sim3")
    path = Path.from_pcc(robot, SIM3_PATHS["Path3"], 2.0)
    plain = PAHF(robot).track(path)
    samples = backbone_points(plain.configs[-1], SAMPLES_PER_SEGMENT)
    track, start = reference_track(plain.configs[0], path.points)
    _, away = nearest_points(samples, track[: start + len(path)])
    s = int(np.argmax(np.linalg.norm(away, axis=1)))
    centre = samples[s] + away[s] / np.linalg.norm(away[s]) * (robot.radius.max() + 2.0 + reach)
    return [float(v) for v in centre]


def test_scanned_style_mesh_end_to_end(tmp_path):
    """A scanned-style mesh written to PLY, in a scene file, tracked by PAHF with the posture
    adjustment through the CLI: the degenerate triangles are counted and skipped, the mesh is
    a solid, and the result's clearance equals the brute force over every triangle."""
    triangles, kept = scanned_mesh()
    # collinear along x, so that they stay collinear when the file rounds to float32
    collinear = np.repeat(triangles[:10, :1], 3, axis=1) + np.array([[0.0], [1.0], [0.5]]) * [
        1,
        0,
        0,
    ]
    triangles = np.concatenate([triangles, collinear])
    flat = triangles.reshape(-1, 3)
    faces = np.arange(len(flat)).reshape(-1, 3)
    trimesh.Trimesh(flat, faces, process=False).export(tmp_path / "scan.ply")
    (tmp_path / "scene.toml").write_text(
        f'safe_distance = 5\n[[mesh]]\nfile = "scan.ply"\ntranslate = {beside_path3(10.0)}\n',
        encoding="utf-8",
    )
    scene = load_scene(tmp_path / "scene.toml")
    mesh = scene.obstacles[0]
    assert mesh.solid and mesh.index.closed
    assert mesh.index.degenerate == len(mesh.triangles) - kept >= 40
    assert scene.to_dict()["mesh"][0]["degenerate"] == mesh.index.degenerate
    out = tmp_path / "result.json"
    status = main(["track", "--robot", "sim3", "--path", PATH3,
                   "--planner", "pahf", "--obstacles", str(tmp_path / "scene.toml"),
                   "--out", str(out)])  # fmt: skip
    assert status == 0
    data = json.loads(out.read_text())
    assert data["adjusted_steps"] > 0
    # brute force: every non-degenerate triangle, closed mesh, the body never inside
    robot = load_robot("sim3")
    configs = np.array(data["configs"])
    samples = np.concatenate([backbone_points(c, CLEARANCE_SAMPLES) for c in configs])
    distance, winding = brute_force(samples, mesh.index.arrays.triangles)
    assert np.all(np.abs(winding) < 0.5)
    radii = np.tile(np.repeat(robot.radius, CLEARANCE_SAMPLES), len(configs))
    np.testing.assert_allclose(data["min_clearance_mm"], (distance - radii).min(), atol=1e-9)
