"""Command line of the learning part: bad input is exit status 2 and one clear line."""

from __future__ import annotations

import json

import numpy as np
import pytest

from contiplan.cli import main


def _run(capsys, *argv):
    status = main(list(argv))
    captured = capsys.readouterr()
    return status, captured.out, captured.err


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["dataset", "--robot", "sim9", "--paths", "3", "--out", "{tmp}/d.npz"], "unknown robot"),
        (["dataset", "--robot", "sim3", "--paths", "0", "--out", "{tmp}/d.npz"], "positive"),
        (["dataset", "--robot", "sim3", "--paths", "-2", "--out", "{tmp}/d.npz"], "positive"),
        (
            [
                "dataset",
                "--robot",
                "sim3",
                "--paths",
                "2",
                "--out",
                "{tmp}/d.npz",
                "--scheduler",
                "tcp://127.0.0.1:9",
            ],
            "cannot connect",
        ),
        (
            [
                "dataset",
                "--robot",
                "sim3",
                "--paths",
                "2",
                "--out",
                "{tmp}/d.npz",
                "--scheduler",
                "localhost:9",
            ],
            "tcp://HOST:PORT",
        ),
        (["train", "{tmp}/missing.npz", "--out", "{tmp}/m.npz"], "cannot read dataset"),
        (["train", "{tmp}/garbage.npz", "--out", "{tmp}/m.npz"], "corrupted"),
        (["evaluate-model", "{tmp}/garbage.npz", "--paths", "2"], "corrupted"),
        (["evaluate-model", "{tmp}/missing.npz", "--paths", "0"], "positive"),
    ],
)
def test_bad_input_is_exit_2_with_one_line(tmp_path, capsys, argv, message):
    """Unknown robot, N <= 0, unreachable scheduler, unreadable DATA or MODEL: exit 2, one line."""
    (tmp_path / "garbage.npz").write_bytes(b"not a zip file at all")
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    status, _out, err = _run(capsys, *argv)
    assert status == 2
    assert message in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "d.npz").exists() and not (tmp_path / "m.npz").exists()


def test_pahf_without_iv_uses_the_model_matching_the_robot(tmp_path, capsys):
    """`track --planner pahf` on a pcc: path records the model's IV and its source."""
    out = tmp_path / "r.json"
    status, _, err = _run(
        capsys,
        "track",
        "--robot",
        "sim3",
        "--path",
        "pcc:50,50,0,1.5708,0.7854,1.0472",
        "--planner",
        "pahf",
        "--out",
        str(out),
    )
    assert status == 0 and err == ""
    params = json.loads(out.read_text())["planner"]["params"]
    assert params["iv_source"] == "model:sim3.ivmodel.npz"
    from contiplan.kinematics.robot import load_robot
    from contiplan.learning import predict_iv

    expected = predict_iv(load_robot("sim3"), [50, 50, 0, 1.5708, 0.7854, 1.0472])
    np.testing.assert_allclose(params["iv"], expected)


def test_pahf_without_model_or_pcc_says_so_and_uses_the_default(tmp_path, capsys):
    """A robot without a model, or a CSV path, runs with DEFAULT_IV and a one-line notice."""
    from contiplan.planners.pahf import DEFAULT_IV

    robot = tmp_path / "odd.toml"
    robot.write_text(
        "[[segment]]\nlength_min = 40\nlength_max = 90\n"
        "[[segment]]\nlength_min = 40\nlength_max = 90\n"
    )
    out = tmp_path / "r.json"
    status, _, err = _run(
        capsys,
        "track",
        "--robot",
        str(robot),
        "--path",
        "pcc:40,0,0,0,0.5,0",
        "--planner",
        "pahf",
        "--out",
        str(out),
    )
    assert status == 0 and "no shipped IV model" in err and "contiplan train" in err
    params = json.loads(out.read_text())["planner"]["params"]
    assert params["iv_source"] == "default"
    np.testing.assert_allclose(params["iv"], DEFAULT_IV)
    csv = tmp_path / "p.csv"
    csv.write_text("0,0,170\n0,10,175\n0,20,185\n")
    status, _, err = _run(
        capsys,
        "track",
        "--robot",
        "sim3",
        "--path",
        str(csv),
        "--planner",
        "pahf",
        "--out",
        str(out),
    )
    assert status == 0 and "no PCC parameters" in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("planner", ["pahf", "pahf-refine"])
def test_iv_model_option_uses_the_file_and_refuses_another_robot(tmp_path, capsys, sim3, planner):
    """`--iv-model M` predicts with M for its robot, for every planner that takes an IV; for
    another robot: exit 2, one line."""
    from contiplan.learning.grid import IVGrid
    from contiplan.learning.training import TrainingOptions, fit_model
    from tests.learning.test_network import _synthetic

    grid = IVGrid(k_l=(0.0, 4.0), theta_rot=(0.0, np.pi), theta_y=(0.0, np.pi / 2, np.pi))
    data = _synthetic(sim3, grid, lambda c, ivs: np.linspace(2, 1, len(ivs)), n=40)
    model = fit_model(data, np.arange(40), TrainingOptions(hidden_layers=(4,), max_iter=5), 0)
    model.save(tmp_path / "mine.ivmodel.npz")
    out = tmp_path / "r.json"
    common = ["--path", "pcc:60,0,0,0,1.2,0", "--planner", planner, "--out", str(out)]
    status, _, err = _run(
        capsys,
        "track",
        "--robot",
        "sim3",
        *common,
        "--iv-model",
        str(tmp_path / "mine.ivmodel.npz"),
    )
    assert status == 0, err
    params = json.loads(out.read_text())["planner"]["params"]
    assert params["iv_source"] == "model:mine.ivmodel.npz"
    predicted = model.predict(np.array([[60.0, 0.0, 0.0, 0.0, 1.2, 0.0]]))[0]
    np.testing.assert_allclose(params["iv"], predicted, rtol=0, atol=1e-12)
    assert np.any(np.all(np.isclose(grid.ivs(), params["iv"]), axis=1))
    out.unlink()
    status, _, err = _run(
        capsys,
        "track",
        "--robot",
        "proto2",
        *common,
        "--iv-model",
        str(tmp_path / "mine.ivmodel.npz"),
    )
    assert status == 2 and "trained for robot 'sim3'" in err and len(err.splitlines()) == 1
    assert not out.exists()
