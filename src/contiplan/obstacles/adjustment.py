"""Local posture adjustment (paper 2.3, docs/conventions.md#posture-adjustment), base and tip fixed.

Each segment carries m (even) control points at arc fractions ``u_j = (j-1)/(m-1)``. A control
point whose clearance is below ``safe_distance`` gets the correction
``N_ij = (safe_distance - clearance) n``, ``n`` the outward normal of its nearest obstacle.
Corrections go to joint points (Eqs. 13-17): a point in a segment's base-side half (j <= m/2)
moves the segment's base-side joint, weighted ``1/(1 - u_j)``; one in its tip-side half moves
the tip-side joint, weighted ``1/u_j``; each half is averaged with the factor 2/m. The base
``P_0`` and the tip ``P_n`` never move, so the whole first segment goes to ``P_1`` and the whole
last segment to ``P_{n-1}``, with the factor 1/m. The point shared by two segments counts once
(as the first control point of the later segment), and a point on a fixed end is left out.
Then ``P'_i = P_i + N_i`` and the arcs are refitted as in PAHF; repeated while a control point
is inside ``safe_distance``, at most ``max_iterations`` times.

A refit that would move the tip (a length or bending limit bound it) is not taken: the
correction is halved up to :data:`HALVINGS` times, then retried without the parts that move a
joint towards a neighbouring joint (which shorten a segment already at ``length_min``), halved
again, and if that fails too the adjustment stops for this step. A
one-segment robot cannot be adjusted (both ends of its only segment are fixed).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit

from contiplan.errors import PlannerError, SceneError
from contiplan.kinematics.arcfit import fit_configuration_kernel
from contiplan.kinematics.limits import robot_limits
from contiplan.kinematics.pcc import backbone_kernel
from contiplan.kinematics.robot import Robot
from contiplan.obstacles.clearance import body_clearances, point_distance_kernel
from contiplan.obstacles.scene import Scene

DEFAULT_CONTROL_POINTS = 20
DEFAULT_MAX_ITERATIONS = 50
HALVINGS = 4
# A refit whose tip moved by more than this (mm) is rejected.
TIP_TOLERANCE_MM = 1e-7
# A control point counts as inside safe_distance when it is closer by more than this (mm);
# without it the geometric convergence towards safe_distance would never end.
INSIDE_TOLERANCE_MM = 1e-3

# Outcome codes of one adjustment (the kernel's second return value).
ADJUST_CLEAR, ADJUST_LIMIT, ADJUST_BOUND = 0, 1, 2


class AdjustOptions(NamedTuple):
    """Options of :func:`adjust_posture_kernel`: ``control_points`` (m a segment),
    ``safe_distance`` (mm), ``max_iterations`` (corrections a step) and ``max_gain`` (the
    largest over-relaxation of a correction)."""

    control_points: int
    safe_distance: float
    max_iterations: int
    max_gain: float


class AdjustScratch(NamedTuple):
    """Scratch of :func:`adjust_posture_kernel`: ``controls`` (n m, 3), ``corrections`` and
    ``targets`` (n+1, 3), a trial state ``trial_config`` (3n,), ``trial_joints`` (n+1, 3),
    ``trial_frames`` (n+1, 3, 3) and the arc fit's ``limit_codes`` (n,) int64."""

    controls: np.ndarray
    corrections: np.ndarray
    targets: np.ndarray
    trial_config: np.ndarray
    trial_joints: np.ndarray
    trial_frames: np.ndarray
    limit_codes: np.ndarray


@njit(cache=True)
def joint_corrections_kernel(controls, segment_radii, m, safe, scene, corrections):
    """Joint corrections ``N_0..N_n`` (n+1, 3) from the control points (n*m, 3) (Eqs. 13-17).

    ``scene``: the :class:`~contiplan.obstacles.scene.SceneArrays`. Returns the number of
    control points (fixed ends excluded) inside ``safe``.
    """
    primitives, radii, triangles, meshes = scene
    n = corrections.shape[0] - 1
    corrections[:, :] = 0.0
    normal = np.empty(3)
    half = m // 2
    violations = 0
    for s in range(n):
        bound = safe + segment_radii[s]
        first, last = s == 0, s == n - 1
        for j in range(m):
            if (first and j == 0) or (last and j == m - 1):
                continue  # on the fixed base or tip
            p = controls[s * m + j]
            d, k = point_distance_kernel(p[0], p[1], p[2], primitives, radii, triangles,
                                         meshes, bound, normal)  # fmt: skip
            if k < 0:
                continue
            clearance = d - segment_radii[s]
            if clearance >= safe - INSIDE_TOLERANCE_MM:
                continue
            violations += 1
            if j == m - 1:
                continue  # the joint shared with the next segment counts there, as its j = 1
            u = j / (m - 1)
            push = safe - clearance
            if first and not last:
                joint, weight = s + 1, push / (m * u)
            elif last and not first:
                joint, weight = s, push / (m * (1.0 - u))
            elif j < half:
                joint, weight = s, 2.0 * push / (m * (1.0 - u))
            else:
                joint, weight = s + 1, 2.0 * push / (m * u)
            for c in range(3):
                corrections[joint, c] += weight * normal[c]
    corrections[0, :] = 0.0
    corrections[n, :] = 0.0
    return violations


@njit(cache=True)
def adjust_posture_kernel(joints, frames, config, segment_radii, limits, scene, options,
                          scratch):  # fmt: skip
    """Adjust ``joints`` (n+1, 3), ``frames`` (n+1, 3, 3) and ``config`` (3n,) in place.

    ``segment_radii`` (n,) mm; ``limits``: :class:`~contiplan.kinematics.limits.Limits`;
    ``scene``: :class:`~contiplan.obstacles.scene.SceneArrays`; ``options``:
    :class:`AdjustOptions`; ``scratch``: :class:`AdjustScratch`.

    Returns:
        ``(iterations, outcome)``: corrections applied, and ``ADJUST_CLEAR`` (no control point
        inside ``safe``), ``ADJUST_LIMIT`` (a limit kept the tip from staying), or
        ``ADJUST_BOUND`` (still inside after ``max_iterations``).
    """
    m, safe, max_iterations, max_gain = options
    length_min, length_max, theta_max = limits
    controls, corrections, targets = scratch.controls, scratch.corrections, scratch.targets
    trial_config, trial_joints = scratch.trial_config, scratch.trial_joints
    trial_frames, codes = scratch.trial_frames, scratch.limit_codes
    n = config.shape[0] // 3
    if n < 2:
        backbone_kernel(config, m, controls)
        inside = joint_corrections_kernel(controls, segment_radii, m, safe, scene, corrections)
        return 0, ADJUST_CLEAR if inside == 0 else ADJUST_LIMIT
    iterations = 0
    # The tip is compared with where it was on entry, so that accepted refits cannot drift.
    tip_x, tip_y, tip_z = joints[n, 0], joints[n, 1], joints[n, 2]
    # The paper's averages dilute the push of a few points inside over all m/2 (or m) control
    # points, so plain repetition converges slowly; the step is therefore over-relaxed: its
    # scale doubles after every accepted correction that left a point inside (up to m, the
    # scale at which a lone point inside an end segment moves its joint by push / u) and
    # halves when a refit would move the tip.
    gain = 1.0
    while True:
        backbone_kernel(config, m, controls)
        inside = joint_corrections_kernel(controls, segment_radii, m, safe, scene, corrections)
        if inside == 0:
            return iterations, ADJUST_CLEAR
        if iterations >= max_iterations:
            return iterations, ADJUST_BOUND
        if iterations > 0:
            gain = min(2.0 * gain, max_gain)
        accepted = False
        for attempt in range(2):
            if attempt == 1:
                # A limit bound the refit (typically a segment at length_min that the push
                # would shorten): retry without the parts of the corrections that shorten a
                # chord, i.e. that move a joint towards its neighbours.
                for i in range(1, n):
                    for side in range(2):
                        neighbour = i - 1 if side == 0 else i + 1
                        ux = joints[i, 0] - joints[neighbour, 0]
                        uy = joints[i, 1] - joints[neighbour, 1]
                        uz = joints[i, 2] - joints[neighbour, 2]
                        norm = np.sqrt(ux * ux + uy * uy + uz * uz)
                        if norm < 1e-12:
                            continue
                        along = (corrections[i, 0] * ux + corrections[i, 1] * uy
                                 + corrections[i, 2] * uz) / norm  # fmt: skip
                        if along < 0.0:
                            corrections[i, 0] -= along * ux / norm
                            corrections[i, 1] -= along * uy / norm
                            corrections[i, 2] -= along * uz / norm
            scale = gain
            for _ in range(HALVINGS + 1):
                for i in range(n + 1):
                    for c in range(3):
                        targets[i, c] = joints[i, c] + scale * corrections[i, c]
                trial_config[:] = config
                fit_configuration_kernel(targets, length_min, length_max, theta_max,
                                         trial_config, trial_joints, trial_frames,
                                         codes)  # fmt: skip
                ex = trial_joints[n, 0] - tip_x
                ey = trial_joints[n, 1] - tip_y
                ez = trial_joints[n, 2] - tip_z
                if ex * ex + ey * ey + ez * ez <= TIP_TOLERANCE_MM * TIP_TOLERANCE_MM:
                    accepted = True
                    break
                scale *= 0.5
            if accepted:
                break
        if not accepted:
            return iterations, ADJUST_LIMIT
        gain = scale
        config[:] = trial_config
        joints[:, :] = trial_joints
        frames[:, :, :] = trial_frames
        iterations += 1


def check_control_points(m: object) -> int:
    """Validate the number of control points a segment: an even integer >= 2."""
    if isinstance(m, bool) or not isinstance(m, int | np.integer) or m < 2 or m % 2:
        raise PlannerError(f"control_points must be an even integer >= 2, got {m!r}")
    return int(m)


def check_max_iterations(count: object) -> int:
    """Validate the bound on adjustment iterations: an integer >= 0."""
    if isinstance(count, bool) or not isinstance(count, int | np.integer) or count < 0:
        raise PlannerError(f"max_adjust_iterations must be an integer >= 0, got {count!r}")
    return int(count)


def check_start_clearance(robot: Robot, config: np.ndarray, scene: Scene) -> None:
    """Raise SceneError when an obstacle already touches the body at ``config`` (3n,).

    This covers the path's start, which is the initial tip.
    """
    clearances = body_clearances(robot, config, scene)
    worst = int(np.argmin(clearances))
    if clearances[worst] < 0:
        from contiplan.kinematics.pcc import backbone_points
        from contiplan.obstacles.clearance import point_distances

        samples = backbone_points(config, len(clearances) // robot.n)
        _, _, index = point_distances(scene, samples[worst : worst + 1])
        point = ", ".join(f"{v:.1f}" for v in samples[worst])
        raise SceneError(
            f"{scene.describe(int(index[0]))} overlaps the robot's starting body at "
            f"({point}) mm by {-clearances[worst]:.3g} mm"
        )


@dataclass
class PostureAdjuster:
    """The posture adjustment of one planner: scene, options, scratch space and a step log.

    Args:
        robot: The robot.
        scene: The obstacles and ``safe_distance``.
        control_points: m, control points a segment (even, >= 2).
        max_iterations: Bound on corrections a step.

    Attributes:
        iterations_: Corrections applied at each step since the last reset.
        outcomes_: ``ADJUST_*`` code of each step since the last reset.
    """

    robot: Robot
    scene: Scene
    control_points: int = DEFAULT_CONTROL_POINTS
    max_iterations: int = DEFAULT_MAX_ITERATIONS
    max_gain: float = -1.0

    def __post_init__(self) -> None:
        from contiplan.obstacles.loading import check_scene

        self.scene = check_scene(self.scene)
        self.control_points = check_control_points(self.control_points)
        self.max_iterations = check_max_iterations(self.max_iterations)
        n, m = self.robot.n, self.control_points
        self.max_gain = float(m) if self.max_gain < 0 else max(1.0, float(self.max_gain))
        self._radii = self.robot.radius
        self._limits = robot_limits(self.robot)
        self._options = AdjustOptions(
            m, float(self.scene.safe_distance), self.max_iterations, self.max_gain
        )
        self._scratch = AdjustScratch(
            np.empty((n * m, 3)), np.empty((n + 1, 3)), np.empty((n + 1, 3)), np.empty(3 * n),
            np.empty((n + 1, 3)), np.empty((n + 1, 3, 3)), np.zeros(n, dtype=np.int64),
        )  # fmt: skip
        self.iterations_: list[int] = []
        self.outcomes_: list[int] = []

    @property
    def params(self) -> dict:
        """JSON-ready options (the scene by name; the result file has the whole scene)."""
        return {
            "scene": self.scene.name,
            "control_points": self.control_points,
            "max_adjust_iterations": self.max_iterations,
        }

    def reset(self, config: np.ndarray) -> None:
        """Forget the step log; raise SceneError when ``config``'s body touches an obstacle."""
        check_start_clearance(self.robot, config, self.scene)
        self.iterations_ = []
        self.outcomes_ = []

    def adjust(self, joints: np.ndarray, frames: np.ndarray, config: np.ndarray) -> int:
        """Adjust a planner's state in place (see :func:`adjust_posture_kernel`).

        Returns:
            The number of corrections applied.
        """
        iterations, outcome = adjust_posture_kernel(
            joints,
            frames,
            config,
            self._radii,
            self._limits,
            self.scene.arrays,
            self._options,
            self._scratch,
        )
        self.iterations_.append(int(iterations))
        self.outcomes_.append(int(outcome))
        return int(iterations)
