"""Tests of ``contiplan track --obstacles``: result fields, bad scenes (exit 2, one line)."""

from __future__ import annotations

import json

import pytest

from contiplan.cli import main
from contiplan.obstacles.loading import shipped_scene_path

PATH4 = "pcc:80,80,0,3.141592653589793,1.2566370614359172,1.2566370614359172"


def run(tmp_path, scene_text, name="scene.toml", planner="pahf"):
    scene = tmp_path / name
    scene.write_text(scene_text, encoding="utf-8")
    out = tmp_path / "result.json"
    args = ["track", "--robot", "sim3", "--path", PATH4, "--planner", planner,
            "--obstacles", str(scene), "--out", str(out)]  # fmt: skip
    if planner == "pahf":
        args += ["--iv", "8,3.141592653589793,1.9634954084936207"]
    return main(args), out


def test_result_has_clearance(tmp_path, capsys):
    """With a shipped scene the result has min clearance, per-step clearance, adjusted steps."""
    out = tmp_path / "r.json"
    scene = str(shipped_scene_path("fig9_path4"))
    status = main(["track", "--robot", "sim3", "--path", PATH4, "--planner", "pahf",
                   "--obstacles", scene, "--out", str(out)])  # fmt: skip
    assert status == 0
    data = json.loads(out.read_text())
    assert data["min_clearance_mm"] > 0
    assert len(data["clearance_mm"]) == len(data["path_points"])
    assert data["adjusted_steps"] > 0
    assert data["safe_distance_mm"] == 5.0
    assert data["planner"]["params"]["scene"] == "fig9_path4"
    assert "min clearance" in capsys.readouterr().out


def test_other_planners_get_clearance_only(tmp_path):
    """A planner without a scene option runs unchanged and its result reports the clearance."""
    status, out = run(tmp_path, shipped_scene_path("fig9_path4").read_text(), planner="fabrik")
    assert status == 0
    data = json.loads(out.read_text())
    assert data["adjusted_steps"] == 0 and "min_clearance_mm" in data


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("safe_distance = 5\n[[sphere]]\ncenter = [0,0,100]\nradius = -1\n", "non-negative"),
        ("safe_distance = 5\n[[box]]\ncenter = [0,0,100]\nsize = [1,nan,1]\n", "finite"),
        ("safe_distance = 5\n[[cylinder]]\nradius = 1\n", "unknown table"),
        ('safe_distance = 5\n[[mesh]]\nfile = "absent.stl"\n', "cannot read mesh file"),
        ("safe_distance = 5\n[[sphere]]\ncenter = [8,0,100]\nradius = 4\n", "starting body"),
        ("safe_distance = 5\n[[sphere]]\ncenter = [0,0,173]\nradius = 2\n", "starting body"),
        ("safe_distance = [5\n", "not valid TOML"),
    ],
)
def test_bad_scene_exit_2(tmp_path, capsys, text, message):
    """A bad scene gives exit status 2, one clear line on stderr, and no result file."""
    status, out = run(tmp_path, text)
    err = capsys.readouterr().err
    assert status == 2
    errors = [line for line in err.splitlines() if line.startswith("contiplan: error:")]
    assert len(errors) == 1 and message in errors[0] and "Traceback" not in err
    assert not out.exists()


def test_blocked_path_is_a_result(tmp_path):
    """An obstacle on the path itself gives a result whose status says blocked, and where."""
    status, out = run(tmp_path, "safe_distance = 5\n[[sphere]]\ncenter = [20,0,215]\nradius = 4\n")
    assert status == 0
    data = json.loads(out.read_text())
    assert data["stop"] == {"step": 21, "reason": "blocked", "limits": []}
