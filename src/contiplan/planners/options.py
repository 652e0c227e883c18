"""Validation of planner options shared by the iterative baselines (FABRIK, CRRIK, Jacobian).

Each validator returns a clean Python number or raises :class:`~contiplan.errors.PlannerError`
naming the option, so a bad option on the command line ends with exit status 2.
"""

from __future__ import annotations

import math
import numbers

import numpy as np

from contiplan.errors import PlannerError
from contiplan.kinematics.arcfit import (
    LIMIT_LENGTH_MAX,
    LIMIT_LENGTH_MIN,
    LIMIT_THETA_MAX,
)
from contiplan.planners.base import JointStatePlanner, Planner, StepResult
from contiplan.planners.outcome import Outcome

# A value this close to a bound counts as sitting on it (mm or rad).
BOUND_SLACK = 1e-9
# Largest count option (particles, iterations, starts, samples...): sizes are bounded before
# anything is allocated. Seeds may be any 63-bit integer.
MAX_COUNT = 1_000_000
MAX_SEED = 2**63 - 1


def check_positive(value: object, name: str) -> float:
    """A finite number > 0 (e.g. ``tolerance_mm``, ``damping``)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise PlannerError(f"{name} must be a number, got {value!r}")
    number = float(value)
    if not math.isfinite(number) or number <= 0:
        raise PlannerError(f"{name} must be a positive finite number, got {value!r}")
    return number


def check_nonnegative(value: object, name: str) -> float:
    """A finite number >= 0 (e.g. ``growth_starts``)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise PlannerError(f"{name} must be a number, got {value!r}")
    number = float(value)
    if not (math.isfinite(number) and number >= 0):
        raise PlannerError(f"{name} must be a non-negative finite number, got {value!r}")
    return number


def check_integer(value: object, name: str, minimum: int, maximum: int = MAX_COUNT) -> int:
    """An integer (not a float, not a bool) in ``[minimum, maximum]`` (e.g. ``particles``)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise PlannerError(f"{name} must be an integer, got {value!r}")
    if value < minimum:
        raise PlannerError(f"{name} must be at least {minimum}, got {value}")
    if value > maximum:
        raise PlannerError(f"{name} must be at most {maximum}, got {value}")
    return int(value)


def check_count(value: object, name: str) -> int:
    """An integer in 1..MAX_COUNT (e.g. ``max_iterations``); integral floats (``50.0``) too."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise PlannerError(f"{name} must be a whole number, got {value!r}")
    if isinstance(value, numbers.Integral):
        count = int(value)
    else:
        number = float(value)
        if not math.isfinite(number) or number != int(number):
            raise PlannerError(f"{name} must be a whole number, got {value!r}")
        count = int(number)
    if count < 1:
        raise PlannerError(f"{name} must be at least 1, got {value!r}")
    if count > MAX_COUNT:
        raise PlannerError(f"{name} must be at most {MAX_COUNT}, got {value!r}")
    return count


def limit_codes(
    config: np.ndarray, length_min: np.ndarray, length_max: np.ndarray, theta_max: np.ndarray
) -> np.ndarray:
    """Per-segment ``LIMIT_*`` bit mask (n,) of the bounds a configuration (3n,) sits on."""
    n = len(length_min)
    lengths, thetas = config[:n], config[2 * n :]
    codes = np.zeros(n, dtype=np.int64)
    codes[thetas >= theta_max - BOUND_SLACK] |= LIMIT_THETA_MAX
    codes[lengths <= length_min + BOUND_SLACK] |= LIMIT_LENGTH_MIN
    codes[lengths >= length_max - BOUND_SLACK] |= LIMIT_LENGTH_MAX
    return codes


def missed_step_result(planner: Planner, config: np.ndarray, tip_error_mm: float) -> StepResult:
    """A step that missed its point (``config`` (3n,), tip error mm): ``LIMIT`` with the bounds
    ``config`` sits on, or ``NOT_CONVERGED`` when it sits on none."""
    robot = planner.robot
    codes = limit_codes(config, robot.length_min, robot.length_max, robot.theta_max)
    outcome = Outcome.LIMIT if codes.any() else Outcome.NOT_CONVERGED
    return StepResult(config, float(tip_error_mm), outcome, codes)


def iterative_step_result(
    planner: JointStatePlanner, tip_error_mm: float, tolerance_mm: float
) -> StepResult:
    """The update of an iterative tip solver: its configuration, tip error and outcome; on a
    miss the limit flags are the bounds the answer sits on (zeros on a reached point)."""
    if tip_error_mm <= tolerance_mm:
        return StepResult(planner._config.copy(), tip_error_mm, Outcome.OK, planner._no_limits)
    return missed_step_result(planner, planner._config.copy(), tip_error_mm)
