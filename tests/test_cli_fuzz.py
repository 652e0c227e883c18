"""A bounded hypothesis fuzz of the command line's parsing and validation.

Argument lists are drawn from the CLI's own words (commands, flags, robot and planner names, a
valid result, model and scene file) mixed with hostile values and random text. The property:
``main`` returns 0 or ends with exit status 2 and exactly one line on stderr, never another
exception. To keep every example cheap, the first step of real work of each command (tracking,
dataset chunks, training, evaluation, drawing, serving, the experiments) is replaced by a
sentinel: an argument list that passes every check before the work counts as accepted.
"""

from __future__ import annotations

import os

import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from contiplan.cli import main


class _Accepted(BaseException):
    """Raised where a command would start its work: every check before it passed."""


def _accept(*args, **kwargs):
    raise _Accepted


WORDS = [
    "track", "dataset", "train", "evaluate-model", "plot", "animate", "view", "demo",
    "reproduce", "table2", "--robot", "--path", "--planner", "--iv", "--iv-model", "--param",
    "--step", "--obstacles", "--out", "--paths", "--seed", "--workers", "--scheduler", "--dpi",
    "--fps", "--max-frames", "--snapshots", "--port", "--output", "--progress", "sim3",
    "proto2", "pahf", "fabrik", "pso", "optimal", "pahf-refine", "pcc:20,0,0,0,0.5,0",
    "pcc:1e300,0,0", "0,0,0", "1e308,0,0", "particles=1000000", "iv=abc", "tolerance_mm=nan",
    "nan", "inf", "-inf", "-1", "0", "1", "2", "1e308", "1e-9", "5e-324", "abc", "", "=", ",",
    "--", "-", "tcp://127.0.0.1:9", "VALID", "MODEL", "SCENE", "FIFO", "OUT", "OUT.png",
    "OUT.gif", "grid_scores", "\x00", "é", "-h",
]  # fmt: skip
TOKEN = st.one_of(
    st.sampled_from(WORDS),
    st.text(max_size=10),
    st.floats().map(repr),
    st.integers(-(10**20), 10**20).map(str),
)


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """A valid result, the shipped model, a scene, a FIFO, and where outputs go."""
    from contiplan.learning.predict import shipped_model_files

    d = tmp_path_factory.mktemp("fuzz")
    assert main(["track", "--robot", "sim3", "--planner", "pahf", "--iv", "0,0,0",
                 "--path", "pcc:20,0,0,0,0.5,0", "--out", str(d / "valid.json")]) == 0  # fmt: skip
    (d / "scene.toml").write_text("safe_distance = 1\n[[sphere]]\ncenter = [90, 0, 0]\n"
                                  "radius = 5\n")  # fmt: skip
    os.mkfifo(d / "fifo")
    model = next(f for f in shipped_model_files() if f.name == "sim3.ivmodel.npz")
    return {"VALID": str(d / "valid.json"), "MODEL": str(model), "SCENE": str(d / "scene.toml"),
            "FIFO": str(d / "fifo"), "OUT": str(d / "out.json"), "OUT.png": str(d / "out.png"),
            "OUT.gif": str(d / "out.gif")}  # fmt: skip


@pytest.fixture
def sentinels(monkeypatch, tmp_path):
    """Replace the first step of each command's work by :func:`_accept`; run in a fresh folder."""
    monkeypatch.chdir(tmp_path)
    from contiplan.experiments import demo, registry
    from contiplan.learning import dataset, evaluation, training
    from contiplan.planners.base import Planner
    from contiplan.viz import animation, figures, viewer

    for owner, name in ((Planner, "track"), (dataset, "_generate_locked"),
                        (training, "fit_model"), (evaluation, "sample_paths"),
                        (figures, "result_figure"), (animation, "_writer"), (viewer, "serve"),
                        (demo, "run_demo"), (registry, "reproduce")):  # fmt: skip
        monkeypatch.setattr(owner, name, _accept)


# A valid argument list per command (placeholders filled from ``files``): the fuzz mutates them.
VALID = {
    "track": ["--robot", "sim3", "--planner", "pahf", "--iv", "0,0,0", "--path",
              "pcc:20,0,0,0,0.5,0", "--out", "OUT"],
    "dataset": ["--robot", "sim3", "--paths", "2", "--out", "OUT"],
    "train": ["VALID", "--out", "OUT"],
    "evaluate-model": ["MODEL", "--paths", "2"],
    "plot": ["VALID", "--out", "OUT.png"],
    "animate": ["VALID", "--out", "OUT.gif"],
    "view": ["VALID"],
    "demo": ["--out", "OUT"],
    "reproduce": ["table2", "--out", "OUT"],
}  # fmt: skip
FLAGS = sorted({word for words in VALID.values() for word in words if word.startswith("--")}
               | {"--param", "--step", "--obstacles", "--iv-model", "--seed", "--workers",
                  "--scheduler", "--dpi", "--fps", "--max-frames", "--snapshots", "--port",
                  "--output", "--progress"})  # fmt: skip


@st.composite
def mutated_commands(draw) -> list[str]:
    """A valid command with up to three of its values replaced, flags added or words dropped."""
    command = draw(st.sampled_from(sorted(VALID)))
    argv = list(VALID[command])
    for _ in range(draw(st.sampled_from([0, 0, 1, 1, 2, 3]))):
        kind = draw(st.sampled_from(["value", "value", "flag", "drop", "insert"]))
        if kind == "value" and argv:
            argv[draw(st.integers(0, len(argv) - 1))] = draw(TOKEN)
        elif kind == "flag":
            flag, value = draw(st.sampled_from(FLAGS)), draw(TOKEN)
            argv += draw(st.sampled_from([[flag, value], [f"{flag}={value}"]]))
        elif kind == "drop" and argv:
            del argv[draw(st.integers(0, len(argv) - 1))]
        else:
            argv.insert(draw(st.integers(0, len(argv))), draw(TOKEN))
    return [command, *argv]


def _outcome(argv: list[str], capsys) -> tuple[int | None, str]:
    """Run the CLI: ``(None, "")`` when it reached its work, else ``(exit status, stderr)``."""
    capsys.readouterr()
    try:
        status = main(argv)
    except _Accepted:
        return None, ""
    except SystemExit as exc:  # argparse: errors (2), --help (0)
        status = exc.code
    return status, capsys.readouterr().err


@settings(
    max_examples=150,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@given(st.one_of(mutated_commands(), mutated_commands(), st.lists(TOKEN, max_size=8)))
def test_any_argument_list_is_accepted_or_refused_in_one_line(files, sentinels, capsys, argv):
    """0, or status 2 and one line on stderr; no other exception escapes."""
    argv = [files.get(token, token) for token in argv]
    status, err = _outcome(argv, capsys)
    event("accepted: reached its work" if status is None else f"exit status {status}")
    assert status in (None, 0, 2), (argv, status, err)
    if status == 2:
        assert len(err.splitlines()) == 1 and err.startswith("contiplan"), (argv, err)
    assert "Traceback" not in err


@settings(max_examples=60, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture])  # fmt: skip
@given(
    iv=TOKEN,
    step=TOKEN,
    param=st.tuples(
        st.sampled_from(
            ["tolerance_mm", "control_points", "max_adjust_iterations", "bogus", "iv", ""]
        ),
        TOKEN,
    ),
)
def test_track_options_are_validated_before_work(files, sentinels, capsys, iv, step, param):
    """A well-formed track command with fuzzed --iv, --step and --param values."""
    argv = ["track", "--robot", "sim3", "--planner", "pahf", "--path", "pcc:20,0,0,0,0.5,0",
            f"--iv={iv}", f"--step={step}", "--param", f"{param[0]}={param[1]}",
            "--out", files["OUT"]]  # fmt: skip
    status, err = _outcome(argv, capsys)
    event("accepted: reached its work" if status is None else f"exit status {status}")
    assert status is None or (status == 2 and len(err.splitlines()) == 1), (argv, status, err)


@pytest.mark.parametrize("command", sorted(set(VALID) - {"train"}))
def test_the_sentinels_are_reached_by_valid_commands(files, sentinels, capsys, command):
    """Guards the fuzz: each unmutated command (but train, which has no valid dataset here)
    reaches its sentinel, so the property above checks validation and not only argparse."""
    if command in ("plot", "animate", "view"):
        pytest.importorskip("matplotlib")
    argv = [command, *(files.get(token, token) for token in VALID[command])]
    assert _outcome(argv, capsys) == (None, "")
