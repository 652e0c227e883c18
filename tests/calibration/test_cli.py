"""contiplan calibrate and contiplan forward from the command line."""

from __future__ import annotations

import json

import numpy as np
import pytest

from contiplan.calibration import predict, read_recording, write_recording
from contiplan.cli import main
from contiplan.kinematics.robot import robot_from_toml

from .synthetic import NAMES, nominal_robot, pulls, recording, true_model


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("calibration")
    rng = np.random.default_rng(9)
    truth = true_model(rng)
    (folder / "nominal.toml").write_text(nominal_robot().to_toml())
    write_recording(folder / "train.csv", recording(truth, pulls(rng, 150), 0.3, rng))
    write_recording(folder / "val.csv", recording(truth, pulls(rng, 60), 0.3, rng))
    return folder


def test_calibrate_then_forward(files, tmp_path, capsys):
    out, report, tips = tmp_path / "cal.toml", tmp_path / "report.json", tmp_path / "tips.csv"
    args = ["calibrate", "--robot", str(files / "nominal.toml"), "--data", str(files / "train.csv"),
            "--validate", str(files / "val.csv"), "--out", str(out), "--report", str(report),
            "--no-ablation"]  # fmt: skip
    assert main(args) == 0
    data = json.loads(report.read_text())
    assert data["format"] == "contiplan.calibration/1"
    assert data["validation"]["centered_rmse_mm"] < 1.0 and len(data["ablation"]) == 1
    assert "wrote" in capsys.readouterr().out
    robot = robot_from_toml(out)
    assert main(["forward", "--robot", str(out), "--actuators", str(files / "val.csv"),
                 "--out", str(tips), "--joints"]) == 0  # fmt: skip
    written = np.loadtxt(tips, delimiter=",", skiprows=1, usecols=range(2, 17))
    val = read_recording(files / "val.csv", NAMES)
    expected = predict(robot, val.positions)
    np.testing.assert_allclose(written[:, :3], expected.tips, atol=1e-5)
    np.testing.assert_allclose(written[:, 3:], expected.joints.reshape(len(val.tips), -1)[:, :12],
                               atol=1e-5)  # fmt: skip
    assert np.sqrt(np.mean(np.sum((written[:, :3] - val.tips) ** 2, axis=1))) < 1.0


def _corrupt(text: str, kind: str) -> str:
    lines = text.splitlines()
    if kind == "misnamed":
        lines[0] = lines[0].replace("seg1_tendon1", "tendon1")
    elif kind == "nan":
        fields = lines[1].split(",")
        fields[3] = "nan"
        lines[1] = ",".join(fields)
    else:  # too few rows for the parameters
        lines = lines[:5]
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("kind", ["misnamed", "nan", "too-few-rows"])
def test_bad_recordings_exit_2_and_write_nothing(files, tmp_path, capsys, kind):
    bad = tmp_path / "bad.csv"
    bad.write_text(_corrupt((files / "train.csv").read_text(), kind))
    out = tmp_path / "cal.toml"
    code = main(["calibrate", "--robot", str(files / "nominal.toml"), "--data", str(bad),
                 "--out", str(out), "--report", str(tmp_path / "r.json")])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert not out.exists() and not (tmp_path / "r.json").exists()


def test_a_robot_without_actuation_exits_2(files, tmp_path, capsys):
    bare = tmp_path / "bare.toml"
    bare.write_text("[[segment]]\nlength_min = 100.0\nlength_max = 100.0\n")
    for command in (["calibrate", "--data"], ["forward", "--actuators"]):
        code = main([command[0], "--robot", str(bare), command[1], str(files / "train.csv"),
                     "--out", str(tmp_path / "x")])  # fmt: skip
        err = capsys.readouterr().err
        assert code == 2 and "actuation" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "x").exists()
