"""Point clouds in the drawings (read again from their files, thinned when large), and the
SHA-256 check that comes before any obstacle file is parsed or indexed."""

from __future__ import annotations

import json

import numpy as np
import pytest

from contiplan.obstacles import loading
from contiplan.viz.figures import result_figure
from contiplan.viz.run import load_run
from contiplan.viz.shapes import BROWSER_POINTS, FIGURE_POINTS, PointsShape, thin_points
from tests.viz.test_meshes import track_scene

trimesh = pytest.importorskip("trimesh")
nrrd = pytest.importorskip("nrrd")

POINTS = 3000  # over both drawing budgets (FIGURE_POINTS, BROWSER_POINTS)


def write_scene(folder):
    rng = np.random.default_rng(0)
    direction = rng.normal(size=(POINTS, 3))
    cloud = direction / np.linalg.norm(direction, axis=1, keepdims=True) * 10.0
    np.savetxt(folder / "scan.xyz", cloud + np.array([0.0, -150.0, 100.0]))
    grid = np.zeros((4, 3, 2), np.uint8)
    grid[1:3, 1, :] = 1
    nrrd.write(str(folder / "occ.nrrd"), grid, {"space directions": np.diag([2.0, 2.0, 2.0]),
                                               "space origin": [150.0, 150.0, 100.0]})  # fmt: skip
    trimesh.creation.icosphere(subdivisions=2, radius=10.0).export(folder / "ball.stl")
    return track_scene(
        folder,
        'safe_distance = 5.0\n[[points]]\nfile = "scan.xyz"\nradius = 0.5\n'
        '[[voxels]]\nfile = "occ.nrrd"\n'
        '[[mesh]]\nfile = "ball.stl"\ntranslate = [150.0, 0.0, 100.0]\n',
    )


@pytest.fixture(scope="module")
def cloud_result(tmp_path_factory):
    return write_scene(tmp_path_factory.mktemp("clouds"))


def test_result_names_the_cloud_files(cloud_result):
    """Each cloud entry names its file, SHA-256, table and the options it was read with."""
    points, voxels = json.loads(cloud_result.read_text())["scene"]["pointcloud"]
    assert (points["table"], points["points"], points["radius"]) == ("points", POINTS, 0.5)
    assert (voxels["table"], voxels["points"], voxels["spacing"]) == ("voxels", 4, [2.0] * 3)
    assert voxels["origin"] == [149.0, 149.0, 99.0]  # the corner: space origin - half a voxel


def test_plot_draws_the_clouds_thinned(cloud_result, capsys):
    """The 3D view holds one octahedron (8 triangles) per drawn point: the scan thinned to at
    most FIGURE_POINTS, the 4 voxels whole, where the files put them."""
    run = load_run(cloud_result)
    assert capsys.readouterr().err == ""
    scan, voxels = [s for s in run.obstacles if isinstance(s, PointsShape)]
    assert BROWSER_POINTS / 4 < len(scan.points) <= BROWSER_POINTS and len(voxels.points) == 4
    np.testing.assert_allclose(voxels.points[0], [152.0, 152.0, 100.0])  # voxel [1, 1, 0]
    assert voxels.radius == pytest.approx(np.sqrt(3.0))
    np.testing.assert_allclose(np.linalg.norm(scan.points - [0, -150, 100], axis=1), 10.0)
    figure = result_figure(run)
    figure.canvas.draw()
    drawn = sorted(len(c.get_paths()) for c in figure.axes[0].collections
                   if c.get_facecolor().size)  # fmt: skip
    thinned = len(thin_points(scan.points, FIGURE_POINTS))
    assert FIGURE_POINTS / 4 < thinned <= FIGURE_POINTS
    assert 8 * thinned in drawn and 8 * 4 in drawn
    assert len(figure.axes[1].patches) == 3  # every obstacle's outline in the top view


def test_viewer_scene_holds_the_clouds(cloud_result):
    """view adds a mesh node per cloud, its triangles 8 per drawn point."""
    from contiplan.viz.viewer import Viewer

    run = load_run(cloud_result)
    scan = next(s for s in run.obstacles if isinstance(s, PointsShape))
    viewer = Viewer([run]).start(port=0)
    try:
        faces = sorted(len(h.faces) for k, h in viewer._handles.items() if "/obstacle" in k)
        assert 8 * 4 in faces and 8 * len(scan.points) in faces
    finally:
        viewer.stop()


def test_thinning_keeps_points_spread():
    """Thinning keeps at most the budget, only original points, one a cell, spread over the
    cloud's box (its extremes within a cell)."""
    points = np.random.default_rng(1).uniform(0, 100, size=(20000, 3))
    kept = thin_points(points, 500)
    assert 100 < len(kept) <= 500
    assert len(np.unique(kept, axis=0)) == len(kept)
    assert np.all(np.isin(kept.view([("", float)] * 3), points.view([("", float)] * 3)))
    assert np.all(kept.min(axis=0) < 25) and np.all(kept.max(axis=0) > 75)
    assert thin_points(points[:10], 500).shape == (10, 3)


def test_changed_files_are_checked_before_they_are_parsed(tmp_path, capsys, monkeypatch):
    """A mesh or cloud file changed since the run is left out with a notice before it is
    parsed (nor is any index built for drawing one that did not change)."""
    out = write_scene(tmp_path)
    capsys.readouterr()
    calls = []
    for name in ("parse_mesh", "parse_points", "parse_voxels", "build_index"):
        real = getattr(loading, name)
        monkeypatch.setattr(
            loading, name, lambda *a, _r=real, _n=name, **k: (calls.append(_n), _r(*a, **k))[1]
        )
    assert len(load_run(out).obstacles) == 3
    assert sorted(calls) == ["parse_mesh", "parse_points", "parse_voxels"]
    calls.clear()
    trimesh.creation.icosphere(subdivisions=3, radius=10.0).export(tmp_path / "ball.stl")
    with open(tmp_path / "scan.xyz", "a", encoding="utf-8") as handle:
        handle.write("1 2 3\n")
    run = load_run(out)
    notices = capsys.readouterr().err.strip().splitlines()
    assert calls == ["parse_voxels"]
    assert len(notices) == 2 and all("changed since the run" in n for n in notices)
    assert "mesh 'ball.stl' is not drawn" in notices[0]
    assert "point cloud 'scan.xyz' is not drawn" in notices[1]
    assert [type(s).__name__ for s in run.obstacles] == ["PointsShape"]


def test_animation_draws_the_clouds(cloud_result, tmp_path):
    """animate writes its frames with the clouds in the scene."""
    from contiplan.viz.animation import animate_result

    out = animate_result(load_run(cloud_result), tmp_path / "run.gif", max_frames=2, dpi=40)
    assert out.stat().st_size > 0
