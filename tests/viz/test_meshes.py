"""Meshes in the drawings: the result file names the scene and mesh files, and plot, animate and
view read the mesh again (decimated when large), skipping with a notice a mesh that changed."""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest

from contiplan.cli import main
from contiplan.viz.figures import result_figure
from contiplan.viz.run import load_run
from contiplan.viz.shapes import (
    BROWSER_TRIANGLES,
    FIGURE_TRIANGLES,
    MeshShape,
    decimate,
    shapes_from_scene,
)

trimesh = pytest.importorskip("trimesh")

PATH4 = "pcc:80,80,0,3.141592653589793,1.2566370614359172,1.2566370614359172"
# Beside the path, far enough not to block it: a ball of 5,120 triangles (over the figure's
# budget, under the browser's), a box of 12, and a sphere primitive.
SCENE_TEXT = """safe_distance = 5.0
[[mesh]]
file = "ball.stl"
translate = [150.0, 0.0, 100.0]
[[mesh]]
file = "box.obj"
scale = 2.0
translate = [-150.0, 0.0, 100.0]
[[sphere]]
center = [0.0, 150.0, 100.0]
radius = 5.0
"""


def write_scene(folder):
    trimesh.creation.icosphere(subdivisions=4, radius=10.0).export(folder / "ball.stl")
    trimesh.creation.box(extents=(10.0, 10.0, 10.0)).export(folder / "box.obj")
    return track_scene(folder, SCENE_TEXT)


def track_scene(folder, scene_text):
    """``contiplan track --obstacles`` with ``scene_text`` as ``folder/scene.toml``: the
    result file."""
    (folder / "scene.toml").write_text(scene_text, encoding="utf-8")
    out = folder / "result.json"
    args = ["track", "--robot", "sim3", "--path", PATH4, "--planner", "pahf",
            "--obstacles", str(folder / "scene.toml"), "--out", str(out)]  # fmt: skip
    assert main(args) == 0
    return out


@pytest.fixture(scope="module")
def mesh_result(tmp_path_factory):
    """A ``contiplan track --obstacles`` result with two mesh files and a sphere."""
    return write_scene(tmp_path_factory.mktemp("meshes"))


def test_result_names_the_scene_and_mesh_files(mesh_result):
    """The scene entry gives the scene file's absolute path; each mesh its file, scale,
    translate and the SHA-256 of its bytes."""
    folder = mesh_result.parent
    scene = json.loads(mesh_result.read_text())["scene"]
    assert scene["file"] == str((folder / "scene.toml").resolve())
    ball, box = scene["mesh"]
    assert ball["file"] == str((folder / "ball.stl").resolve())
    assert ball["sha256"] == hashlib.sha256((folder / "ball.stl").read_bytes()).hexdigest()
    assert (ball["scale"], ball["translate"], ball["triangles"]) == (1.0, [150.0, 0, 100], 5120)
    assert (box["scale"], box["translate"], box["triangles"]) == (2.0, [-150.0, 0, 100], 12)


def test_plot_draws_the_meshes_decimated_for_matplotlib(mesh_result, capsys):
    """The 3D view holds one polygon collection per mesh: the box's 12 triangles as they are,
    the ball's 5,120 cut to the decimation rule's count (at most 5,000); the deviation and
    clearance panel is as without meshes."""
    run = load_run(mesh_result)
    meshes = [s for s in run.obstacles if isinstance(s, MeshShape)]
    assert [m.triangles for m in meshes] == [5120, 12]
    assert capsys.readouterr().err == ""
    figure = result_figure(run)
    figure.canvas.draw()
    ax3d, top, dev = figure.axes[:3]
    drawn = sorted(len(c.get_paths()) for c in ax3d.collections if c.get_facecolor().size)
    expected = len(decimate(meshes[0].vertices, meshes[0].faces, FIGURE_TRIANGLES)[1])
    assert expected <= FIGURE_TRIANGLES
    assert 12 in drawn and expected in drawn
    assert len(top.patches) == 3  # every obstacle's outline in the top view
    labels = [t.get_text() for t in dev.get_legend().get_texts()]
    assert "clearance" in labels and "safe distance" in labels
    # The ball is drawn where the scene put it.
    np.testing.assert_allclose(meshes[0].bounds[0], [140.0, -10.0, 90.0], atol=1e-6)
    np.testing.assert_allclose(meshes[0].vertices.mean(axis=0), [150.0, 0.0, 100.0], atol=0.5)


def test_viewer_scene_holds_the_meshes(mesh_result):
    """view adds one mesh node per obstacle; the ball (under the browser's budget) whole."""
    from contiplan.viz.viewer import Viewer

    viewer = Viewer([load_run(mesh_result)]).start(port=0)
    try:
        nodes = {k: v for k, v in viewer._handles.items() if "/obstacle" in k}
        assert len(nodes) == 3
        faces = sorted(len(h.faces) for h in nodes.values())
        assert 5120 in faces and 12 in faces
    finally:
        viewer.stop()


def test_animation_draws_the_meshes(mesh_result, tmp_path):
    """animate writes its frames with the meshes in the scene."""
    from contiplan.viz.animation import animate_result

    out = animate_result(load_run(mesh_result), tmp_path / "run.gif", max_frames=2, dpi=40)
    assert out.stat().st_size > 0


def test_decimation_bounds_the_count_and_keeps_the_box():
    """A sphere of 81,920 triangles: at most the budget kept, every triangle's corners in
    three different cells, the box within one cell of the original on every side."""
    sphere = trimesh.creation.icosphere(subdivisions=6, radius=50.0)
    for budget in (FIGURE_TRIANGLES, BROWSER_TRIANGLES):
        vertices, faces, cell = decimate(sphere.vertices, sphere.faces, budget)
        assert budget / 4 < len(faces) <= budget
        assert cell > 0
        lower = sphere.vertices.min(axis=0)
        keys = np.floor((vertices - lower) / cell).astype(int)[faces]
        assert np.all(np.any(keys[:, 0] != keys[:, 1], axis=1))
        assert np.all(np.any(keys[:, 1] != keys[:, 2], axis=1))
        assert np.all(np.any(keys[:, 0] != keys[:, 2], axis=1))
        assert np.all(np.abs(vertices.min(axis=0) - lower) <= cell)
        assert np.all(np.abs(vertices.max(axis=0) - sphere.vertices.max(axis=0)) <= cell)
        assert faces.max() == len(vertices) - 1  # only referenced vertices are kept
    vertices, faces, cell = decimate(sphere.vertices, sphere.faces, 10**6)
    assert cell == 0 and np.array_equal(faces, sphere.faces)
    assert np.array_equal(vertices, sphere.vertices)


def test_changed_or_missing_mesh_is_skipped_with_a_notice(tmp_path, capsys):
    """A mesh file changed since the run (another SHA-256) or gone is left out with one notice
    each; the other obstacles are still drawn."""
    out = write_scene(tmp_path)
    capsys.readouterr()
    trimesh.creation.icosphere(subdivisions=3, radius=10.0).export(tmp_path / "ball.stl")
    (tmp_path / "box.obj").unlink()
    run = load_run(out)
    notices = capsys.readouterr().err.strip().splitlines()
    assert len(notices) == 2
    assert "'ball.stl' is not drawn" in notices[0] and "changed since the run" in notices[0]
    assert "'box.obj' is not drawn" in notices[1] and "cannot read" in notices[1]
    assert [type(s).__name__ for s in run.obstacles] == ["Sphere"]
    result_figure(run).canvas.draw()


def test_old_result_without_mesh_files_still_draws(mesh_result, tmp_path, capsys):
    """A result written before the fields existed (meshes by name and triangle count, no scene
    file): the primitives are drawn, each mesh left out with a notice."""
    data = json.loads(mesh_result.read_text())
    data["scene"].pop("file")
    for entry in data["scene"]["mesh"]:
        for key in ("file", "scale", "translate", "sha256"):
            entry.pop(key)
    old = tmp_path / "old.json"
    old.write_text(json.dumps(data), encoding="utf-8")
    run = load_run(old)
    assert [type(s).__name__ for s in run.obstacles] == ["Sphere"]
    assert capsys.readouterr().err.count("does not name its file") == 2
    result_figure(run).canvas.draw()


def test_relative_mesh_file_is_read_from_the_given_folder(mesh_result):
    """A hand-written entry with a relative file is resolved against ``base_dir``."""
    entry = json.loads(mesh_result.read_text())["scene"]["mesh"][1]
    entry["file"] = "box.obj"
    (shape,) = shapes_from_scene({"mesh": [entry]}, mesh_result.parent)
    assert shape.triangles == 12
    np.testing.assert_allclose(shape.bounds[1], [-140.0, 10.0, 110.0], atol=1e-9)


def test_plot_command_draws_the_mesh(mesh_result, tmp_path, capsys):
    """``contiplan plot`` on the result: exit 0, no notice, and the picture differs from the
    same result with its meshes left out (an old file) where the mesh lies."""
    with_mesh, without = tmp_path / "with.png", tmp_path / "without.png"
    assert main(["plot", str(mesh_result), "--out", str(with_mesh)]) == 0
    assert capsys.readouterr().err == ""
    data = json.loads(mesh_result.read_text())
    for entry in data["scene"]["mesh"]:
        entry.pop("file")
    old = tmp_path / "old.json"
    old.write_text(json.dumps(data), encoding="utf-8")
    assert main(["plot", str(old), "--out", str(without)]) == 0
    from matplotlib.image import imread

    assert np.abs(imread(with_mesh) - imread(without)).sum() > 100
