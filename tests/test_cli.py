"""The command-line contract of docs/conventions.md#command-line: result files and bad input."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from contextlib import nullcontext

import numpy as np
import pytest

from contiplan.cli import main
from contiplan.kinematics.robot import BUILTIN_ROBOTS
from contiplan.paths.path import Path
from contiplan.planners.pahf import DEFAULT_IV
from contiplan.planners.registry import make_planner

PATH1 = "pcc:60,0,0,0,1.2566370614,0"


def _track(tmp_path, *extra: str, out: str = "r.json") -> tuple[int, object]:
    """``contiplan track`` of PATH1 on sim3 with pahf (``extra`` may name another planner)."""
    target = tmp_path / out
    args = ["track", "--robot", "sim3", "--path", PATH1, "--planner", "pahf", "--out", str(target)]
    return main([*args, *extra]), target


def test_track_writes_a_spec_8_result(tmp_path, capsys):
    """`contiplan track` writes all fields of docs/conventions.md#result-file, consistent shapes."""
    status, target = _track(tmp_path, "--iv", "0,0,0")
    assert status == 0
    data = json.loads(target.read_text())
    assert data["format"] == "contiplan.track/1"
    assert [s["length_min"] for s in data["robot"]["segments"]] == [50, 60, 60]
    assert set(data["robot"]["segments"][0]) >= {"length_min", "length_max", "theta_max", "radius"}
    assert data["planner"] == {
        "name": "pahf",
        "params": {"iv": [0.0, 0.0, 0.0], "iv_source": "given"},
    }
    assert data["step_mm"] == 2.0
    p = len(data["path_points"])
    assert p == 30
    assert np.array(data["configs"]).shape == (p + 1, 9)
    assert len(data["tip_error_mm"]) == p and len(data["deviation_mm"]) == p
    assert data["error_mm"] == pytest.approx(max(data["deviation_mm"]))
    assert data["mean_deviation_mm"] == pytest.approx(np.mean(data["deviation_mm"]))
    assert set(data["step_time_s"]) == {"median", "p99", "max"}
    assert data["status"] == "ok"
    phis = np.array(data["configs"])[:, 3:6]
    assert np.all(phis > -math.pi) and np.all(phis <= math.pi)
    assert "error 11.79" in capsys.readouterr().out


@pytest.mark.parametrize("planner", ["pahf", "pahf-refine"])
def test_iv_from_the_command_line(tmp_path, planner):
    """``--iv`` and ``--param iv=...`` give the planner that IV: the file records it, and the
    run is the API's with that IV (and not the default IV's)."""
    robot = BUILTIN_ROBOTS["sim3"]
    path = Path.from_pcc(robot, [60, 0, 0, 0, 1.2566370614, 0])
    expected = make_planner(planner, robot, iv=(6.0, 3.0, 1.0)).track(path).error_mm
    default = make_planner(planner, robot, iv=DEFAULT_IV).track(path).error_mm
    assert abs(expected - default) > 1e-3
    args = ["--planner", planner]
    for option in (["--iv", "6,3,1"], ["--param", "iv=6,3,1"]):
        status, target = _track(tmp_path, *args, *option)
        assert status == 0
        data = json.loads(target.read_text())
        assert data["planner"]["params"]["iv"] == [6.0, 3.0, 1.0]
        assert data["planner"]["params"]["iv_source"] == "given"
        assert data["error_mm"] == pytest.approx(expected, abs=1e-12)


@pytest.mark.parametrize("planner", ["pahf", "pahf-refine"])
def test_planners_that_declare_iv_model_get_the_network_iv(tmp_path, planner):
    """Without an IV, a PCC path gets the shipped sim3 model's prediction for it."""
    from contiplan.learning import choose_iv

    robot = BUILTIN_ROBOTS["sim3"]
    expected = choose_iv(robot, Path.from_pcc(robot, [60, 0, 0, 0, 1.2566370614, 0]))
    assert expected.source == "model:sim3.ivmodel.npz"
    status, target = _track(tmp_path, "--planner", planner)
    assert status == 0
    params = json.loads(target.read_text())["planner"]["params"]
    assert params["iv_source"] == expected.source
    np.testing.assert_allclose(params["iv"], expected.iv, rtol=0, atol=1e-12)


def test_track_from_a_csv_file_and_a_toml_robot(tmp_path):
    """A TOML robot and a CSV polyline path work end to end."""
    robot = tmp_path / "arm.toml"
    robot.write_text("[[segment]]\nlength_min = 40\nlength_max = 80\n" * 2)
    csv = tmp_path / "line.csv"
    csv.write_text("0,0,80\n0,10,90\n")
    out = tmp_path / "r.json"
    args = ["track", "--robot", str(robot), "--path", str(csv), "--planner", "pahf"]
    assert main([*args, "--step", "1", "--out", str(out)]) == 0
    data = json.loads(out.read_text())
    assert len(data["path_points"]) == 15 and data["status"] == "ok"


BAD_INPUTS = {
    "unknown robot": ["--robot", "sim4"],
    "unknown planner": ["--planner", "rrt"],
    "pcc wrong count": ["--path", "pcc:60,0,0,0,1"],
    "pcc not numbers": ["--path", "pcc:60,0,0,0,x,0"],
    "pcc nan": ["--path", "pcc:nan,0,0,0,1,0"],
    "pcc inf": ["--path", "pcc:60,0,0,0,inf,0"],
    "pcc negative length": ["--path", "pcc:-60,0,0,0,1,0"],
    "iv two numbers": ["--iv", "1,2"],
    "iv four numbers": ["--iv", "1,2,3,4"],
    "iv not numbers": ["--iv", "a,b,c"],
    "iv nan": ["--iv", "nan,0,0"],
    "param iv two numbers": ["--param", "iv=1,2"],
    "param iv negative k_L": ["--param", "iv=-1,0,0"],
    "param iv nan": ["--param", "iv=1,nan,0"],
    "param iv a word": ["--param", "iv=abc"],
    "param iv and --iv": ["--iv", "1,2,3", "--param", "iv=1,2,3"],
    "iv for a planner without one": ["--planner", "fabrik", "--iv", "1,2,3"],
    "iv-model for a planner without one": ["--planner", "fabrik", "--iv-model", "m.npz"],
    "param iv for a planner without one": ["--planner", "fabrik", "--param", "iv=1,2,3"],
    "iv and iv-model": ["--iv", "1,2,3", "--iv-model", "m.npz"],
    "pahf-refine iv nan": ["--planner", "pahf-refine", "--iv", "nan,0,0"],
    "pahf-refine param iv negative k_L": ["--planner", "pahf-refine", "--param", "iv=-1,0,0"],
    "step zero": ["--step", "0"],
    "step negative": ["--step", "-2"],
    "step not a number": ["--step", "two"],
    "missing csv": ["--path", "/nonexistent/path.csv"],
    "missing toml": ["--robot", "/nonexistent/robot.toml"],
}


def _args(tmp_path, override: list[str]) -> list[str]:
    args = {
        "--robot": "sim3",
        "--path": PATH1,
        "--planner": "pahf",
        "--out": str(tmp_path / "r.json"),
    }
    for key, value in zip(override[::2], override[1::2], strict=True):
        args[key] = value
    return ["track", *[item for pair in args.items() for item in pair]]


@pytest.mark.parametrize("case", sorted(BAD_INPUTS))
def test_bad_input_exits_2_with_one_line_and_no_file(tmp_path, capsys, case):
    """Each bad input gives exit status 2, one line on stderr, no traceback, no output file."""
    # argparse rejects a non-numeric --step itself, by SystemExit(2)
    expect_exit = pytest.raises(SystemExit) if case == "step not a number" else nullcontext()
    with expect_exit as exit_info:
        assert main(_args(tmp_path, BAD_INPUTS[case])) == 2
    if exit_info is not None:
        assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1, err
    assert "Traceback" not in err
    assert not (tmp_path / "r.json").exists()
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    ("name", "content"),
    [
        ("bad.toml", "[[segment]\n"),
        ("neg.toml", "[[segment]]\nlength_min = -1\nlength_max = 5\n"),
        ("inverted.toml", "[[segment]]\nlength_min = 9\nlength_max = 5\n"),
        ("nan.toml", "[[segment]]\nlength_min = nan\nlength_max = 5\n"),
    ],
)
def test_malformed_robot_files_exit_2(tmp_path, capsys, name, content):
    """Malformed TOML, negative/NaN lengths and length_min > length_max exit with status 2."""
    robot = tmp_path / name
    robot.write_text(content)
    out = tmp_path / "out" / "r.json"
    args = ["track", "--robot", str(robot), "--path", PATH1, "--planner", "pahf", "--out", str(out)]
    assert main(args) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
    assert not out.exists()


@pytest.mark.parametrize(
    "content", ["0,0,170\n0,1\n", "0,0,100\n0,10,100\n", "not,a,number\n1,2,x\n", "0,0,170\n"]
)
def test_bad_csv_paths_exit_2(tmp_path, capsys, content):
    """Malformed CSV, too few points, or a CSV that does not start at the initial tip exit 2."""
    csv = tmp_path / "path.csv"
    csv.write_text(content)
    out = tmp_path / "r.json"
    args = ["track", "--robot", "sim3", "--path", str(csv), "--planner", "pahf", "--out", str(out)]
    assert main(args) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
    assert not out.exists()


def test_unreachable_path_still_writes_a_result(tmp_path):
    """A path beyond the length limits writes a result whose stop object says where and why.

    sim3 straight up: the tip reaches sum(length_max); the first point beyond it, in 2 mm
    steps from the initial tip height, is where the run stops, every segment at length_max.
    """
    out = tmp_path / "r.json"
    args = ["track", "--robot", "sim3", "--path", "pcc:400,0,0", "--planner", "pahf"]
    assert main([*args, "--iv", "0,0,0", "--out", str(out)]) == 0
    data = json.loads(out.read_text())
    sim3 = BUILTIN_ROBOTS["sim3"]
    start_height = sim3.initial_config()[: sim3.n].sum()
    step = int((sim3.length_max.sum() - start_height) // 2.0) + 1
    limits = [{"segment": i + 1, "limit": "length_max"} for i in range(sim3.n)]
    assert data["stop"] == {"step": step, "reason": "limit", "limits": limits}
    assert data["status"] != "ok"
    assert len(data["configs"]) == len(data["tip_error_mm"]) + 1 < len(data["path_points"]) + 1


def test_installed_command_has_no_traceback(tmp_path):
    """The real entry point prints one line and exits 2 on bad input."""
    proc = subprocess.run(
        [sys.executable, "-m", "contiplan.cli", *_args(tmp_path, ["--path", "pcc:1,2"])],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1 and "Traceback" not in proc.stderr


def test_demo_writes_results_and_a_table(tmp_path, capsys):
    """`contiplan demo` prints a table of Paths 1-3 and writes one result per path."""
    assert main(["demo", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    for name in ("Path1", "Path2", "Path3"):
        assert f"| {name} |" in out
        assert json.loads((tmp_path / f"{name}.json").read_text())["status"] == "ok"
    assert (tmp_path / "summary.md").read_text().startswith("| path |")


@pytest.mark.parametrize(
    ("planner", "param"),
    [
        ("pso", "particles=0"),
        ("fabrik", "tolerance_mm=-1"),
        ("jacobian", "damping=-0.5"),
        ("pso", "bogus=1"),
        ("pso", "particles"),
        ("fabrik", "tolerance_mm=nan"),
    ],
)
def test_planner_options_out_of_range_exit_2(tmp_path, capsys, planner, param):
    """Out-of-range, unknown or malformed --param options give exit 2, one line, no file."""
    args = _args(tmp_path, ["--planner", planner])
    assert main([*args, "--param", param]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not (tmp_path / "r.json").exists()


def test_planner_options_reach_the_planner(tmp_path):
    """--param KEY=VALUE options configure the planner and are recorded in the result."""
    args = _args(tmp_path, ["--planner", "pso", "--path", "pcc:10,0,0"])
    assert main([*args, "--param", "particles=6", "--param", "iterations=4"]) == 0
    params = json.loads((tmp_path / "r.json").read_text())["planner"]["params"]
    assert params["particles"] == 6 and params["iterations"] == 4


def test_python_dash_m_contiplan_is_the_command_line(tmp_path):
    """``python -m contiplan`` runs the command line: a run writes its file, bad input exits 2."""
    out = tmp_path / "r.json"
    args = [sys.executable, "-m", "contiplan", "track", "--robot", "sim3", "--path", "pcc:4,0,0"]
    run = {"capture_output": True, "text": True, "timeout": 300, "check": False}
    done = subprocess.run([*args, "--planner", "pahf", "--out", str(out)], **run)
    assert done.returncode == 0, done.stderr
    assert json.loads(out.read_text())["stop"] is None
    bad = subprocess.run([*args, "--planner", "nope", "--out", str(tmp_path / "x.json")], **run)
    assert bad.returncode == 2 and "unknown planner" in bad.stderr
    assert not (tmp_path / "x.json").exists()
