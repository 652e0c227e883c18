"""Head-following planners behind one interface, selectable by name."""

from contiplan.planners.base import Planner, PlannerInputs, StepResult, TrackResult, track
from contiplan.planners.outcome import Outcome, SegmentLimit, Stop
from contiplan.planners.pahf import DEFAULT_IV, PAHF
from contiplan.planners.registry import make_planner, planner_class, planner_names, register

__all__ = [
    "DEFAULT_IV",
    "PAHF",
    "Outcome",
    "Planner",
    "PlannerInputs",
    "SegmentLimit",
    "StepResult",
    "Stop",
    "TrackResult",
    "make_planner",
    "planner_class",
    "planner_names",
    "register",
    "track",
]
