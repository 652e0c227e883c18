"""`contiplan trajectory` and `contiplan plot T.json`: files written, bad input exits 2."""

from __future__ import annotations

import json

import pytest

from contiplan.cli import main

from .conftest import EXAMPLES

ROBOT = str(EXAMPLES / "sim3_tendons.toml")


@pytest.fixture(scope="module")
def result_file(tmp_path_factory, path3_plan):
    """The Path3 plan as a contiplan.track/1 file."""
    file = tmp_path_factory.mktemp("plan") / "r.json"
    file.write_text(json.dumps(path3_plan))
    return file


@pytest.mark.parametrize("suffix", ["json", "csv", "mcap"])
def test_trajectory_writes_each_format(tmp_path, capsys, result_file, suffix):
    """Each format is written, and the summary names duration and travel bound."""
    out = tmp_path / f"t.{suffix}"
    assert main(["trajectory", str(result_file), "--robot", ROBOT, "--out", str(out)]) == 0
    assert out.stat().st_size > 0
    assert "travel bound" in capsys.readouterr().out


def test_plot_of_a_trajectory(tmp_path, result_file):
    """`contiplan plot T.json` draws the trajectory figure."""
    out = tmp_path / "t.json"
    main(["trajectory", str(result_file), "--robot", ROBOT, "--out", str(out), "--rate", "20"])
    figure = tmp_path / "t.png"
    assert main(["plot", str(out), "--out", str(figure)]) == 0
    assert figure.read_bytes()[:4] == b"\x89PNG"


BAD_ACTUATION = (
    "[[segment]]\nlength_min = 50\nlength_max = 100\n[segment.actuation]\ncount = 2\n"
    "distance_mm = 8\n"
)


@pytest.mark.parametrize(
    ("robot", "extra", "message"),
    [
        ("proto2", [], "planned for robot"),
        ("sim3", [], "no [segment.actuation]"),
        (ROBOT, ["--rate", "0"], "rate"),
        (ROBOT, ["--rate", "nan"], "rate"),
        ("bad.toml", [], "at least 3"),
        ("low.toml", [], "actuator seg"),
    ],
)
def test_bad_input_exits_2_and_keeps_the_old_file(
    tmp_path, capsys, result_file, robot, extra, message
):
    """Another robot, no actuation, a bad rate, a bad table or a position limit: one line on
    stderr, exit status 2, and the existing output file left as it was."""
    (tmp_path / "bad.toml").write_text(BAD_ACTUATION)
    low = (
        (EXAMPLES / "sim3_tendons.toml")
        .read_text()
        .replace("max_position = 160.0", "max_position = 5.0")
    )
    (tmp_path / "low.toml").write_text(low)
    robot = str(tmp_path / robot) if robot.endswith(".toml") and robot != ROBOT else robot
    out = tmp_path / "t.json"
    out.write_text("old")
    status = main(["trajectory", str(result_file), "--robot", robot, "--out", str(out), *extra])
    err = capsys.readouterr().err
    assert status == 2 and message in err and len(err.strip().splitlines()) == 1
    assert out.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.toml", "low.toml", "t.json"]


def test_bad_suffix_and_missing_result(tmp_path, capsys, result_file):
    """An unknown suffix or a missing result file exits 2 and writes nothing."""
    assert (
        main(["trajectory", str(result_file), "--robot", ROBOT, "--out", str(tmp_path / "t.yaml")])
        == 2
    )
    assert (
        main(
            [
                "trajectory",
                str(tmp_path / "none.json"),
                "--robot",
                ROBOT,
                "--out",
                str(tmp_path / "t.json"),
            ]
        )
        == 2
    )
    assert not list(tmp_path.iterdir())
