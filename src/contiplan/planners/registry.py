"""Planner registry: names on the command line map to planner classes.

Planners are imported lazily by name, so a run pays only for the planner it uses. A planner
module registers its class with :func:`register`; :data:`PLANNER_MODULES` says where each
built-in planner lives.

Options are checked against the constructor's signature before the planner is built: an unknown
option is a :class:`~contiplan.errors.PlannerError` (bad input), while a ``TypeError`` raised
inside a constructor is a bug and propagates as it is.
"""

from __future__ import annotations

import importlib
import importlib.util
import inspect
from typing import Any

from contiplan.errors import PlannerError
from contiplan.kinematics.robot import Robot
from contiplan.planners.base import Planner, PlannerInputs

PLANNER_MODULES: dict[str, str] = {
    "pahf": "contiplan.planners.pahf",
    "fabrik": "contiplan.planners.fabrik",
    "crrik": "contiplan.planners.crrik",
    "pso": "contiplan.planners.pso",
    "jacobian": "contiplan.planners.jacobian",
    "optimal": "contiplan.planners.optimal",
    "pahf-refine": "contiplan.planners.pahf_refine",
}

_PLANNERS: dict[str, type[Planner]] = {}

# The constructor options each declared input needs (PlannerInputs field -> parameter names).
_INPUT_OPTIONS = {"iv": ("iv", "iv_source"), "scene": ("scene",)}


def register(cls: type[Planner]) -> type[Planner]:
    """Class decorator: make a planner selectable by its ``name``.

    Raises:
        TypeError: The class declares an input (``inputs``) its constructor does not take, or
            an IV model without an IV (a programming error, found when the module is imported).
    """
    parameters = inspect.signature(cls).parameters
    inputs = cls.inputs
    for declared, options in _INPUT_OPTIONS.items():
        missing = [o for o in options if o not in parameters]
        if getattr(inputs, declared) and missing:
            raise TypeError(f"{cls.__name__} declares {declared} but does not take {missing}")
    if inputs.iv_model and not inputs.iv:
        raise TypeError(f"{cls.__name__} declares iv_model without iv")
    _PLANNERS[cls.name] = cls
    return cls


def planner_names() -> list[str]:
    """Names of the available planners (built-in ones first)."""
    names = [name for name, module in PLANNER_MODULES.items() if importlib.util.find_spec(module)]
    return names + [name for name in _PLANNERS if name not in names]


def planner_class(name: str) -> type[Planner]:
    """The planner class registered as ``name``."""
    if name not in _PLANNERS and name in planner_names():
        importlib.import_module(PLANNER_MODULES[name])
    try:
        return _PLANNERS[name]
    except KeyError:
        raise PlannerError(
            f"unknown planner {name!r}: choose one of {', '.join(planner_names())}"
        ) from None


def planner_inputs(name: str) -> PlannerInputs:
    """What the planner ``name`` takes besides its options: an IV, an IV model, a scene."""
    return planner_class(name).inputs


def planner_options(name: str) -> list[str]:
    """The options the planner ``name`` takes (its constructor's keyword arguments)."""
    parameters = inspect.signature(planner_class(name)).parameters
    return [p for p in parameters if p != "robot"]


def make_planner(name: str, robot: Robot, /, **params: Any) -> Planner:
    """A planner ``name`` for ``robot`` configured with ``params``.

    Raises:
        PlannerError: Unknown name, an option the planner does not take, or an invalid value
            (the planner's own validation).
        TypeError: Raised inside the constructor: a bug, not bad input (it propagates).
    """
    cls = planner_class(name)
    try:
        inspect.signature(cls).bind(robot, **params)
    except TypeError:
        options = planner_options(name)
        unknown = sorted(set(params) - set(options))
        raise PlannerError(
            f"planner {name!r} has no option {', '.join(unknown) or '(invalid call)'}; "
            f"its options: {', '.join(options) or '(none)'}"
        ) from None
    return cls(robot, **params)
