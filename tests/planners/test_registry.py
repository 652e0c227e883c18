"""The registry: options checked against the signature, a constructor's TypeError kept a bug,
and the inputs (IV, IV model, scene) each planner declares."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from contiplan.cli import main
from contiplan.errors import PlannerError
from contiplan.planners import registry
from contiplan.planners.base import Planner, PlannerInputs, StepResult
from contiplan.planners.outcome import Outcome
from contiplan.planners.registry import make_planner, planner_inputs, planner_names, register

PATH = "pcc:60,0,0,0,1.2,0"


class _Buggy(Planner):
    """A planner whose constructor has a bug that raises TypeError."""

    name = "buggy"

    def __init__(self, robot: Any, gain: float = 1.0) -> None:
        self.gain = math.sqrt(str(gain))  # type: ignore[arg-type]  # the bug
        super().__init__(robot)

    @property
    def params(self) -> dict[str, Any]:
        return {"gain": self.gain}

    def _step(self, target: np.ndarray) -> StepResult:
        return StepResult(self.config_, 0.0, Outcome.OK, np.zeros(self.robot.n, dtype=np.int64))


@pytest.fixture
def buggy(monkeypatch):
    """``_Buggy`` registered as ``buggy`` for this test only."""
    monkeypatch.setattr(registry, "_PLANNERS", dict(registry._PLANNERS))
    register(_Buggy)
    return _Buggy


def test_type_error_inside_a_constructor_propagates(buggy, sim3):
    """From the API the bug surfaces as the TypeError it is, with its traceback."""
    with pytest.raises(TypeError, match="must be real number") as caught:
        make_planner("buggy", sim3, gain=2.0)
    assert not isinstance(caught.value, PlannerError)
    assert caught.traceback[-1].name == "__init__"


@pytest.mark.parametrize(
    ("params", "message"),
    [({"gian": 2.0}, "has no option gian; its options: gain"), ({"robot": 1}, "its options")],
)
def test_unknown_options_stay_planner_errors(buggy, sim3, params, message):
    """Options the signature does not take are bad input, refused before construction."""
    with pytest.raises(PlannerError, match=message):
        make_planner("buggy", sim3, **params)


def test_invalid_option_values_stay_planner_errors(sim3):
    with pytest.raises(PlannerError, match="tolerance_mm"):
        make_planner("fabrik", sim3, tolerance_mm=-1.0)


def test_cli_reports_a_bug_with_exit_1_and_one_line(buggy, tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("CONTIPLAN_TRACEBACK", raising=False)
    out = tmp_path / "r.json"
    args = ["track", "--robot", "sim3", "--path", PATH, "--planner", "buggy", "--out", str(out)]
    assert main(args) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "report" in err[0] and "TypeError: must be real number" in err[0]
    assert not out.exists()
    assert main([*args, "--param", "gian=2"]) == 2  # a wrong option is still bad input
    assert "has no option gian" in capsys.readouterr().err
    monkeypatch.setenv("CONTIPLAN_TRACEBACK", "1")
    with pytest.raises(TypeError):
        main(args)


def test_declarations_match_constructors():
    """Each built-in planner's inputs name options its constructor takes (checked at register)."""
    declared = {name: planner_inputs(name) for name in planner_names()}
    assert declared["pahf"] == PlannerInputs(iv=True, iv_model=True, scene=True)
    assert declared["optimal"] == PlannerInputs(scene=True)
    assert declared["pahf-refine"] == PlannerInputs(iv=True, iv_model=True, scene=True)
    for name in ("fabrik", "crrik", "jacobian", "pso"):
        assert declared[name] == PlannerInputs()
    for name, inputs in declared.items():
        options = registry.planner_options(name)
        assert inputs.iv == ("iv" in options) and inputs.scene == ("scene" in options)


def test_register_refuses_a_declaration_the_constructor_does_not_take(monkeypatch):
    monkeypatch.setattr(registry, "_PLANNERS", dict(registry._PLANNERS))

    class NoScene(_Buggy):
        name = "no-scene"
        inputs = PlannerInputs(scene=True)

    class ModelOnly(_Buggy):
        name = "model-only"
        inputs = PlannerInputs(iv_model=True)

    for cls, message in ((NoScene, "declares scene"), (ModelOnly, "iv_model without iv")):
        with pytest.raises(TypeError, match=message):
            register(cls)
        assert cls.name not in registry._PLANNERS
