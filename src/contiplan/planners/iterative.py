"""The iterative tip planners' common part: FABRIKc and CRRIK (not a planner itself).

Both iterate a forward pass (tip to base: joint points pulled towards ``Q_k``, each planner its
own) and the same backward pass (base pinned, arcs fitted through the pulled points within the
limits), keep the best iterate and stop once the tip is within ``tolerance_mm`` or after
``max_iterations``. This module has the backward pass, the best-iterate bookkeeping and
:class:`IterativeTipPlanner`, the planner body that runs a subclass's compiled step kernel.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from numba import njit

from contiplan.kinematics.arcfit import fit_configuration_kernel
from contiplan.kinematics.pcc import forward_kinematics_kernel
from contiplan.kinematics.robot import Robot
from contiplan.planners.base import JointStatePlanner, StepResult
from contiplan.planners.options import check_count, check_positive, iterative_step_result

DEFAULT_TOLERANCE_MM = 1e-3
# Away from the limits a step takes one iteration. Near the workspace boundary convergence is
# linear: the last points of proto2's P7P8 need up to about 600 (CRRIK about 220), so 1000
# keeps the baseline complete there while bounding the worst step below a millisecond.
DEFAULT_MAX_ITERATIONS = 1000


@njit(cache=True)
def tip_error_kernel(joints, target):
    """``|P_n - target|`` (mm) of the joint points ``joints`` (n+1, 3)."""
    n = joints.shape[0] - 1
    ex = joints[n, 0] - target[0]
    ey = joints[n, 1] - target[1]
    ez = joints[n, 2] - target[2]
    return np.sqrt(ex * ex + ey * ey + ez * ez)


@njit(cache=True)
def backward_fit_kernel(forward, target, length_min, length_max, theta_max, config, joints,
                        frames, limits, best, best_config):  # fmt: skip
    """The backward half of a FABRIK-type iteration, shared by FABRIKc and CRRIK.

    Pins the base of the forward pass's joint points ``forward`` (n+1, 3), fits the
    configuration to them within the limits (updating ``config``, ``joints``, ``frames``,
    ``limits``) and keeps the best iterate in ``best_config``. Returns ``(tip_error_mm,
    best_tip_error_mm)``.
    """
    for k in range(3):
        forward[0, k] = 0.0  # the base is fixed
    fit_configuration_kernel(forward, length_min, length_max, theta_max, config, joints, frames,
                             limits)  # fmt: skip
    error = tip_error_kernel(joints, target)
    if error < best:
        best = error
        best_config[:] = config
    return error, best


@njit(cache=True)
def restore_best_kernel(error, best, config, best_config, joints, frames):
    """Put the best iterate back into ``config``, ``joints``, ``frames`` when the last one
    (tip error ``error``) is not it (or is NaN)."""
    if error != best:
        config[:] = best_config
        forward_kinematics_kernel(config, joints, frames)


def check_iterative_options(tolerance_mm: object, max_iterations: object) -> tuple[float, int]:
    """Validate ``tolerance_mm`` (> 0) and ``max_iterations`` (>= 1)."""
    return check_positive(tolerance_mm, "tolerance_mm"), check_count(
        max_iterations, "max_iterations"
    )


class IterativeTipPlanner(JointStatePlanner):
    """Shared body of the planners that iterate a compiled forward-and-backward kernel.

    Each update runs ``_step_kernel`` (a subclass's, with the signature of
    :func:`contiplan.planners.fabrik.fabrik_step_kernel`: its ``reached`` argument is the
    forward pass's work array) from the previous configuration until the tip is within
    ``tolerance_mm`` or ``max_iterations`` is spent.

    Args:
        robot: The robot.
        tolerance_mm: Tip tolerance (mm, > 0) at which an update stops iterating; also the
            tolerance ``track()`` judges reach by. Default 1e-3.
        max_iterations: Forward-and-backward iterations allowed per update (>= 1); default
            1000.

    Attributes:
        iterations_: Iterations the last update ran.
    """

    _step_kernel: ClassVar[Any]

    def __init__(
        self,
        robot: Robot,
        tolerance_mm: float = DEFAULT_TOLERANCE_MM,
        max_iterations: int = DEFAULT_MAX_ITERATIONS,
    ) -> None:
        self.tolerance_mm, self.max_iterations = check_iterative_options(
            tolerance_mm, max_iterations
        )
        self.tip_tolerance_mm = self.tolerance_mm
        n = robot.n
        self._forward = np.empty((n + 1, 3))
        self._best = np.empty(3 * n)
        self.iterations_ = 0
        super().__init__(robot)

    @property
    def params(self) -> dict[str, Any]:
        return {"tolerance_mm": self.tolerance_mm, "max_iterations": self.max_iterations}

    def _step(self, target: np.ndarray) -> StepResult:
        tip_error, self.iterations_ = self._step_kernel(
            self._joints, self._frames, self._config, target, self._length_min,
            self._length_max, self._theta_max, self.tolerance_mm, self.max_iterations,
            self._forward, self._best, self._limits,
        )  # fmt: skip
        return iterative_step_result(self, tip_error, self.iterations_, self.tolerance_mm)
