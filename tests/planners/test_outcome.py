"""Structured outcomes: step outcome codes, limit flags, the run's ``stop`` and its file form."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from contiplan.errors import FileFormatError
from contiplan.io import read_result, write_result
from contiplan.kinematics.arcfit import LIMIT_LENGTH_MAX, LIMIT_LENGTH_MIN, LIMIT_THETA_MAX
from contiplan.kinematics.robot import Robot, Segment
from contiplan.paths.path import Path
from contiplan.planners.base import StepResult
from contiplan.planners.jacobian import JacobianDLS
from contiplan.planners.outcome import (
    Outcome,
    SegmentLimit,
    Stop,
    describe_limits,
    segment_limits,
    step_outcome,
)
from contiplan.planners.pahf import PAHF
from contiplan.scenarios import SIM3_PATHS
from contiplan.viz.run import load_run


def test_outcome_codes_and_json_spelling():
    """The codes are fixed integers; files spell them in lower case and read them back."""
    assert [int(o) for o in Outcome] == [0, 1, 2, 3]
    assert [o.label for o in Outcome] == ["ok", "limit", "not_converged", "blocked"]
    for outcome in Outcome:
        assert Outcome.from_label(outcome.label) is outcome
    with pytest.raises(FileFormatError, match="unknown outcome"):
        Outcome.from_label("stopped")


@pytest.mark.parametrize(
    ("tip_error", "flags", "expected"),
    [
        (0.0, [0, 0], Outcome.OK),
        (1e-6, [LIMIT_THETA_MAX, 0], Outcome.OK),  # on the point, whatever it sits on
        (2e-6, [0, LIMIT_LENGTH_MAX], Outcome.LIMIT),
        (2e-6, [0, 0], Outcome.NOT_CONVERGED),
        (math.nan, [0, 0], Outcome.NOT_CONVERGED),
    ],
)
def test_step_outcome_follows_tip_error_and_flags(tip_error, flags, expected):
    assert step_outcome(tip_error, 1e-6, np.array(flags, dtype=np.int64)) is expected


def test_limits_from_flags_one_entry_per_segment_and_limit():
    flags = np.array([0, LIMIT_LENGTH_MAX, LIMIT_LENGTH_MIN | LIMIT_THETA_MAX], dtype=np.int64)
    assert segment_limits(flags) == (
        SegmentLimit(2, "length_max"),
        SegmentLimit(3, "length_min"),
        SegmentLimit(3, "theta_max"),
    )
    prose = "segment 2 at length_max, segment 3 at length_min and theta_max"
    assert describe_limits(flags) == prose
    result = StepResult(np.zeros(9), 1.0, Outcome.LIMIT, flags)
    assert result.limit == prose
    assert StepResult(np.zeros(9), 0.0, Outcome.OK, np.zeros(3, dtype=np.int64)).limit == ""


def test_stop_round_trips_through_its_dict():
    stop = Stop(7, Outcome.LIMIT, (SegmentLimit(1, "length_max"), SegmentLimit(3, "theta_max")))
    data = json.loads(json.dumps(stop.to_dict()))
    assert data == {
        "step": 7,
        "reason": "limit",
        "limits": [{"segment": 1, "limit": "length_max"}, {"segment": 3, "limit": "theta_max"}],
    }
    assert Stop.from_dict(data) == stop
    assert Stop.from_dict(None) is None


@pytest.mark.parametrize(
    "data",
    [
        {"step": 0, "reason": "limit", "limits": []},
        {"step": 2.0, "reason": "limit", "limits": []},
        {"step": True, "reason": "limit", "limits": []},
        {"step": 2, "reason": "ok", "limits": []},
        {"step": 2, "reason": "stuck", "limits": []},
        {"step": 2, "limits": []},
        {"step": 2, "reason": "limit", "limits": [{"segment": 0, "limit": "length_max"}]},
        {"step": 2, "reason": "limit", "limits": [{"segment": 1, "limit": "speed"}]},
        {"step": 2, "reason": "limit", "limits": [{"segment": 1}]},
        [2, "limit"],
    ],
)
def test_malformed_stop_objects_are_format_errors(data):
    with pytest.raises(FileFormatError):
        Stop.from_dict(data)


def test_a_missed_step_without_limits_is_not_converged(sim3):
    """One damped-least-squares iteration a step cannot reach Q_1 (0.5 mm away), no bound hit."""
    result = JacobianDLS(sim3, max_iterations=1).track(Path.from_pcc(sim3, SIM3_PATHS["Path2"]))
    config = result.configs[-1]
    n = sim3.n
    assert np.all(config[:n] > sim3.length_min) and np.all(config[:n] < sim3.length_max)
    assert np.all(config[2 * n :] < sim3.theta_max)
    assert result.stop == Stop(1, Outcome.NOT_CONVERGED, ())
    assert result.outcome is Outcome.NOT_CONVERGED and not result.completed


def test_step_results_carry_code_and_flags_when_a_limit_holds_the_tip():
    """Growing straight beyond two 60 mm segments: reached points are OK, the first one out of
    reach is LIMIT with both segments' length_max flag."""
    robot = Robot((Segment(50.0, 60.0), Segment(50.0, 60.0)))
    planner = PAHF(robot, iv=(0, 0, 0))
    outcomes = [planner.step(np.array([0.0, 0.0, 100.0 + 2.0 * k])) for k in range(1, 12)]
    assert all(r.outcome is Outcome.OK for r in outcomes[:10])
    last = outcomes[10]
    assert last.outcome is Outcome.LIMIT and last.tip_error_mm == pytest.approx(2.0, abs=1e-9)
    np.testing.assert_array_equal(last.limit_flags, [LIMIT_LENGTH_MAX, LIMIT_LENGTH_MAX])
    assert last.limit_flags.dtype == np.int64
    # each result keeps its own flags: later steps (back in reach) change none of them
    planner.step(np.array([0.0, 0.0, 110.0]))
    np.testing.assert_array_equal(last.limit_flags, [LIMIT_LENGTH_MAX, LIMIT_LENGTH_MAX])
    assert all(not r.limit_flags.any() for r in outcomes[:10])


def test_result_file_has_stop_beside_status(tmp_path, sim3):
    completed = PAHF(sim3).track(Path.from_pcc(sim3, SIM3_PATHS["Path1"]))
    assert completed.completed and completed.outcome is Outcome.OK and completed.stop is None
    write_result(tmp_path / "ok.json", completed)
    data = read_result(tmp_path / "ok.json")
    assert data["stop"] is None and data["status"] == "ok"
    stopped = PAHF(sim3, iv=(0, 0, 0)).track(Path.from_pcc(sim3, [400.0, 0.0, 0.0]))
    write_result(tmp_path / "stopped.json", stopped)
    run = load_run(tmp_path / "stopped.json")
    assert run.stop == stopped.stop and run.outcome is Outcome.LIMIT and not run.completed


def test_readers_accept_files_without_stop(tmp_path, sim3):
    """Files written before ``stop`` existed are read; ``status`` then says whether it completed."""
    stopped = PAHF(sim3, iv=(0, 0, 0)).track(Path.from_pcc(sim3, [400.0, 0.0, 0.0]))
    completed = PAHF(sim3).track(Path.from_pcc(sim3, SIM3_PATHS["Path1"]))
    for name, result, done in (("old-ok", completed, True), ("old-stop", stopped, False)):
        data = result.to_dict()
        del data["stop"]
        (tmp_path / f"{name}.json").write_text(json.dumps(data))
        assert "stop" not in read_result(tmp_path / f"{name}.json")
        run = load_run(tmp_path / f"{name}.json")
        assert run.stop is None and run.completed is done
        assert run.outcome is (Outcome.OK if done else None)


def test_malformed_stop_in_a_file_is_a_format_error(tmp_path, sim3):
    data = PAHF(sim3).track(Path.from_pcc(sim3, SIM3_PATHS["Path1"])).to_dict()
    data["stop"] = {"step": "three", "reason": "limit", "limits": []}
    (tmp_path / "bad.json").write_text(json.dumps(data))
    with pytest.raises(FileFormatError, match=r"bad\.json"):
        read_result(tmp_path / "bad.json")
