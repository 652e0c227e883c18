"""A steering session: a robot, a planner and optional obstacles, fed one tip target at a time.

The session is what ``contiplan serve`` keeps per client and what the live viewer drives. Each
step hands one path point ``Q_k`` to the planner and measures the answer: the tip error by
forward kinematics, the deviation ``d_k`` from the track laid so far (:mod:`contiplan.metrics`,
exact, with a growing track so a long session stays fast; taken from the planner's step when it
measured it exactly, as pahf-refine does) and, with a scene, the body's clearance. A stream of
points can also be resampled by arc length at the session's step first, as ``contiplan track``
resamples a CSV path. Whatever the session did since its last reset can be written at any time
as a ``contiplan.track/1`` result (docs/conventions.md), which ``plot``, ``animate``, ``view``
and ``trajectory`` read.
"""

from __future__ import annotations

import math
import os
import time
from pathlib import Path as FilePath
from typing import Any, NamedTuple

import numpy as np

from contiplan.errors import (
    ConfigurationError,
    ContiplanError,
    FileFormatError,
    InvalidInputError,
)
from contiplan.kinematics.pcc import backbone_kernel, forward_kinematics, forward_kinematics_kernel
from contiplan.kinematics.robot import Robot, check_config, load_robot
from contiplan.metrics import SAMPLES_PER_SEGMENT
from contiplan.paths.path import DEFAULT_STEP_MM, check_step, resample_polyline
from contiplan.planners.base import Planner, TrackResult
from contiplan.planners.objective import initial_backbone
from contiplan.planners.outcome import Outcome, SegmentLimit, Stop
from contiplan.planners.registry import make_planner, planner_inputs
from contiplan.safe_io import check_output_file
from contiplan.serving._adapters import actuator_map, setpoint_generator, step_outcome

DEFAULT_PLANNER = "pahf-refine"
# Steps a session keeps since its last reset; beyond, steps are refused until a reset (bounds
# the memory a client can make the server hold).
DEFAULT_MAX_STEPS = 200_000
# The actuator positions of a robot without actuation (shared, read-only).
_NO_POSITIONS = np.empty(0)
_NO_POSITIONS.flags.writeable = False


class SessionStep(NamedTuple):
    """What one step did.

    Attributes:
        step: Steps taken since the reset, this one included (1-based index of ``target``).
        target: The path point ``Q_k`` (3,), mm.
        config: The configuration after the step ``[L.., phi.., theta..]`` (3n,).
        actuators: Actuator positions (a,), mm from ``C_init`` (names: ``Session.actuator_names``).
        tip_error_mm: ``|P_n - Q_k|`` by forward kinematics, mm.
        deviation_mm: ``d_k``: the body's largest distance from the track laid so far, mm.
        clearance_mm: Smallest body clearance to the scene, mm (None without a scene).
        outcome: OK, LIMIT, NOT_CONVERGED, or BLOCKED (the point lies in an obstacle: the step
            was not taken, ``step`` did not advance and the configuration is unchanged; the
            recording keeps the refused target, see :meth:`Session.result`).
        limits: The limits that kept the tip off the point, ``(segment, limit)`` with a 1-based
            segment and ``length_min``, ``length_max`` or ``theta_max``; empty unless LIMIT.
        outside_limits: Names of the actuators ``actuators`` puts beyond their position limits
            (the set-point generator then keeps its previous target).
    """

    step: int
    target: np.ndarray
    config: np.ndarray
    actuators: np.ndarray
    tip_error_mm: float
    deviation_mm: float
    clearance_mm: float | None
    outcome: Outcome
    limits: tuple[SegmentLimit, ...]
    outside_limits: tuple[str, ...] = ()


def _tip(config: np.ndarray) -> np.ndarray:
    return forward_kinematics(config)[0][-1]


class _Track:
    """``Gamma_k`` with the exact deviation of a body from it; it takes the session's path
    points when a deviation is asked for (a planner that measures ``d_k`` itself, as
    pahf-refine does, never has the session grow a track of its own)."""

    def __init__(self, initial_config: np.ndarray, samples_per_segment: int) -> None:
        from contiplan.planners._refine_track import GrowingTrack

        self.track = GrowingTrack(initial_backbone(initial_config, samples_per_segment))
        n = initial_config.shape[0] // 3
        count = n * samples_per_segment
        self.samples_per_segment = samples_per_segment
        self.taken = 0  # path points in the track
        self.samples = np.empty((count, 3))
        self.hints = np.zeros(count, dtype=np.int64)
        self.dist2 = np.empty(count)
        self.residuals = np.empty((count, 3))

    def deviation(self, config: np.ndarray, points: list[np.ndarray]) -> float:
        """``d_k`` (mm) of ``config`` (3n,) from the track through ``points``, the path points
        (3,) so far, mm (exact, as the metric)."""
        from contiplan.planners._refine_track import exact_max_kernel, local_nearest_kernel

        track = self.track
        for point in points[self.taken :]:
            track.append(point)
        self.taken = len(points)
        backbone_kernel(config, self.samples_per_segment, self.samples)
        local_nearest_kernel(self.samples, track.vertices, track.count, self.hints, self.dist2,
                             self.residuals)  # fmt: skip
        worst = exact_max_kernel(self.samples, track.line, track.count, self.hints, self.dist2,
                                 self.residuals)  # fmt: skip
        return math.sqrt(worst)


class Session:
    """A robot steered one tip target at a time.

    Args:
        robot: A :class:`~contiplan.kinematics.robot.Robot`, or what ``load_robot`` takes
            (``sim3``, ``proto2``, a TOML file).
        planner: A planner name (default ``pahf-refine``) or a :class:`Planner` for ``robot``.
        scene: Obstacles (:class:`contiplan.obstacles.Scene`), or None. A planner that takes a
            scene gets it; every step then reports the body's clearance, and a target inside an
            obstacle is refused with the outcome BLOCKED.
        params: Planner options when ``planner`` is a name (as ``--param``).
        step_mm: Arc-length step (mm) at which :meth:`follow` resamples a stream and
            :meth:`toward` advances; default 2.
        max_steps: Most steps and refused targets kept between resets (bounds memory);
            default 200,000.
        cycle_s: Controller cycle of the online set-points, s (robots whose actuators all have
            velocity and acceleration limits); default 0.001.
        target_period_s: Time between steps for the set-points (their target velocity is the
            change over it), s, or None to approach each step's positions to rest.

    Attributes:
        robot: The robot.
        planner: The planner.
        scene: The scene, or None.
        step_mm: The resampling step, mm.
        actuator_names: Names of the actuator positions each step reports (empty when the robot
            has no actuation).
    """

    def __init__(
        self,
        robot: Robot | str,
        planner: str | Planner = DEFAULT_PLANNER,
        scene: Any = None,
        params: dict[str, Any] | None = None,
        step_mm: float = DEFAULT_STEP_MM,
        max_steps: int = DEFAULT_MAX_STEPS,
        cycle_s: float = 0.001,
        target_period_s: float | None = None,
    ) -> None:
        self.robot = robot if isinstance(robot, Robot) else load_robot(robot)
        if scene is not None:
            from contiplan.obstacles.loading import check_scene

            scene = check_scene(scene)
        self.scene = scene
        if isinstance(planner, Planner):
            if params:
                raise InvalidInputError("params apply to a planner given by name")
            if planner.robot != self.robot:
                raise InvalidInputError("the planner is for another robot than the session's")
            self.planner = planner
        else:
            options = dict(params or {})
            if scene is not None and planner_inputs(planner).scene:
                options["scene"] = scene
            self.planner = make_planner(planner, self.robot, **options)
        self.step_mm = check_step(step_mm)
        if isinstance(max_steps, bool) or not isinstance(max_steps, int) or max_steps < 1:
            raise InvalidInputError(f"max_steps must be a positive integer, got {max_steps!r}")
        self.max_steps = max_steps
        for name, value in (("cycle_s", cycle_s), ("target_period_s", target_period_s)):
            if not (value is None and name == "target_period_s") and not (
                isinstance(value, int | float) and 0 < value < math.inf
            ):
                raise InvalidInputError(f"{name} must be a positive number of s, got {value!r}")
        self._actuators = actuator_map(self.robot)
        self.actuator_names: tuple[str, ...] = tuple(self._actuators.names)
        self._setpoints = setpoint_generator(self._actuators, cycle_s, target_period_s)
        self._joints = np.empty((self.robot.n + 1, 3))
        self._frames = np.empty((self.robot.n + 1, 3, 3))
        self._warm_up()
        self.reset()

    # -- state ------------------------------------------------------------------------------

    def _warm_up(self) -> None:
        """One step and a deviation straight ahead of the tip, so no real step compiles."""
        self.reset()
        joints, frames = forward_kinematics(self.planner.config_)
        step = self.step(joints[-1] + self.step_mm * frames[-1][:, 2])
        self._track.deviation(step.config, self._points)  # also when the planner gave it

    def reset(self, config: object = None) -> None:
        """Start again from ``config`` (3n,), default ``C_init``; forgets every step.

        Raises:
            ConfigurationError: ``config`` does not fit the robot.
            SceneError: An obstacle touches the starting body.
        """
        start = self.robot.initial_config() if config is None else _check_start(self.robot, config)
        if self.scene is not None:
            from contiplan.obstacles.adjustment import check_start_clearance

            check_start_clearance(self.robot, start, self.scene)
        self.planner.reset(start)
        self._start = self.planner.config_
        if self._setpoints is not None:
            self._setpoints.reset(self.actuators(self._start))
        self._track = _Track(self._start, SAMPLES_PER_SEGMENT)
        self._last_point = _tip(self._start)
        self._points: list[np.ndarray] = []
        self._configs: list[np.ndarray] = [self._start.copy()]
        self._tip_errors: list[float] = []
        self._deviations: list[float] = []
        self._times: list[float] = []
        self._outcomes: list[tuple[Outcome, tuple[SegmentLimit, ...]]] = []
        self._refused: list[dict[str, Any]] = []

    @property
    def steps(self) -> int:
        """Steps taken since the reset."""
        return len(self._points)

    @property
    def config(self) -> np.ndarray:
        """The current configuration (3n,)."""
        return self._configs[-1].copy()

    @property
    def start_point(self) -> np.ndarray:
        """The start configuration's tip, where the track of path points begins, (3,) mm."""
        return _tip(self._start)

    @property
    def path_points(self) -> np.ndarray:
        """The path points ``Q_1..Q_k`` taken since the reset, shape (k, 3), mm."""
        return np.array(self._points).reshape(-1, 3)

    @property
    def last_point(self) -> np.ndarray:
        """The last path point (the start configuration's tip before any step), (3,) mm."""
        return self._last_point.copy()

    @property
    def error_mm(self) -> float:
        """``Error_path`` so far: the largest ``d_k`` since the reset, mm (NaN before a step)."""
        return max(self._deviations) if self._deviations else math.nan

    def actuators(self, config: np.ndarray) -> np.ndarray:
        """Actuator positions (a,) of ``config`` (3n,), mm from ``C_init``."""
        if not self.actuator_names:
            return _NO_POSITIONS
        return np.asarray(self._actuators.positions(config), dtype=float).reshape(-1)

    # -- steps ------------------------------------------------------------------------------

    def step(self, target: object) -> SessionStep:
        """Take ``target`` (3,), mm, as the next path point ``Q_k``.

        Raises:
            ConfigurationError: ``target`` is not three finite numbers.
            InvalidInputError: ``max_steps`` steps were taken (or targets refused) since the
                reset.
        """
        point = _check_point(target)
        if len(self._points) + len(self._refused) >= self.max_steps:
            raise InvalidInputError(
                f"the session holds its most steps ({self.max_steps}); reset to go on"
            )
        if self.scene is not None:
            refused = self._blockage(point)
            if refused is not None:
                self._refused.append(refused)
                return self._step_record(point, None, Outcome.BLOCKED, ())
        clock = time.perf_counter
        began = clock()
        result = self.planner.step(point)
        elapsed = clock() - began
        config = np.asarray(result.config, dtype=float)  # the caller's (Planner.step)
        outcome, limits = step_outcome(result)
        self._points.append(point)
        forward_kinematics_kernel(config, self._joints, self._frames)
        tip = self._joints[-1]
        tip_error = math.hypot(tip[0] - point[0], tip[1] - point[1], tip[2] - point[2])
        # the planner's exact d_k, when it measured one (pahf-refine), is the metric's already
        deviation = result.deviation_mm
        if not math.isfinite(deviation):
            deviation = self._track.deviation(config, self._points)
        self._configs.append(config)
        self._tip_errors.append(tip_error)
        self._deviations.append(deviation)
        self._times.append(elapsed)
        self._outcomes.append((outcome, limits))
        self._last_point = point
        # the recording keeps ``config``; the step returned gets its own
        return self._step_record(point, (config.copy(), tip_error, deviation), outcome, limits)

    def _step_record(
        self,
        point: np.ndarray,
        measured: tuple[np.ndarray, float, float] | None,
        outcome: Outcome,
        limits: tuple[SegmentLimit, ...],
    ) -> SessionStep:
        if measured is None:  # not taken: the current state, measured against the point
            config = self._configs[-1].copy()
            tip_error = float(np.linalg.norm(_tip(config) - point))
            deviation = self._deviations[-1] if self._deviations else 0.0
        else:
            config, tip_error, deviation = measured
        positions = self.actuators(config)
        outside: tuple[str, ...] = ()
        if positions.size:
            bounds = self._actuators.limits
            beyond = (positions < bounds.min_position) | (positions > bounds.max_position)
            outside = tuple(name for name, o in zip(self.actuator_names, beyond, strict=True) if o)
            if self._setpoints is not None and measured is not None and not outside:
                self._setpoints.set_target(positions)
        clearance = None
        if self.scene is not None:
            from contiplan.obstacles.clearance import body_clearance

            clearance = float(body_clearance(self.robot, config, self.scene))
        return SessionStep(len(self._points), point, config, positions, tip_error, deviation,
                           clearance, outcome, limits, outside)  # fmt: skip

    def _blockage(self, point: np.ndarray) -> dict[str, Any] | None:
        """The record of ``point`` refused, if the tip's body there would touch an obstacle (as
        ``track`` checks: its clearance less the tip radius is negative); else None."""
        from contiplan.obstacles.clearance import point_distances

        distance, _, index = point_distances(self.scene, point.reshape(1, 3))
        clearance = float(distance[0]) - float(self.robot.radius[-1])
        if clearance >= 0:
            return None
        return {
            "after_step": len(self._points), "target": point.tolist(), "reason": "blocked",
            "clearance_mm": clearance, "obstacle": self.scene.describe(int(index[0])),
        }  # fmt: skip

    def step_many(self, targets: object) -> list[SessionStep]:
        """Take each of ``targets`` (m, 3), mm, as the next path point, in order.

        Every target is checked before the first step is taken.
        """
        return [self.step(point) for point in check_targets(targets)]

    def resampled(self, points: object) -> np.ndarray:
        """The polyline from the last path point through ``points`` (m, 3), mm, resampled every
        ``step_mm`` of arc length, its last point kept (as ``contiplan track`` resamples a CSV
        path); shape (p, 3), empty for a polyline of zero length."""
        vertices = np.vstack([self._last_point, check_targets(points)])
        return resample_polyline(vertices, self.step_mm)

    def follow(self, points: object) -> list[SessionStep]:
        """Take the points of :meth:`resampled` as path points; returns their steps."""
        return [self.step(point) for point in self.resampled(points)]

    def toward(self, target: object) -> SessionStep | None:
        """One path point ``step_mm`` from the last one toward ``target`` (3,), mm (the target
        itself when nearer); None when the last path point is already there."""
        goal = _check_point(target)
        offset = goal - self._last_point
        distance = float(np.linalg.norm(offset))
        if distance <= 1e-9:
            return None
        return self.step(goal if distance <= self.step_mm else
                         self._last_point + offset * (self.step_mm / distance))  # fmt: skip

    def setpoints(self, cycles: int = 1) -> list[Any]:
        """The next ``cycles`` controller cycles' actuator set-points, jerk-limited (ruckig),
        toward the last step's positions (:class:`contiplan.timing.online.Setpoint`: positions,
        velocities, accelerations, each (a,), mm, mm/s, mm/s^2, and whether it is there).

        Raises:
            InvalidInputError: The robot's actuators lack velocity or acceleration limits, or
                ``cycles`` is not in 1..10,000.
        """
        if self._setpoints is None:
            raise InvalidInputError(
                "set-points need actuators with max_velocity and max_acceleration "
                "([segment.actuation] and [segment.limits] tables in the robot)"
            )
        if isinstance(cycles, bool) or not isinstance(cycles, int) or not 1 <= cycles <= 10_000:
            raise InvalidInputError(f"cycles is an integer in 1..10000, got {cycles!r:.40}")
        return [self._setpoints.update() for _ in range(cycles)]

    # -- results ----------------------------------------------------------------------------

    def result(self) -> TrackResult:
        """The steps since the reset as a run (as ``track`` returns it).

        A session goes on after a miss, so ``status`` counts the steps that missed their point
        and the targets refused as blocked, and ``stop`` names the first of them (for a refused
        target, the step it would have been). The refused targets, which have no configuration,
        are kept in the result's ``refused_targets``: ``{"after_step", "target", "reason",
        "clearance_mm", "obstacle"}`` each (``after_step``: the steps taken before it;
        ``target`` (3,) and ``clearance_mm`` in mm, the latter negative: how deep the tip's body
        would be inside ``obstacle``, named as ``Scene.describe`` names it).
        """
        configs = np.array(self._configs)
        points = self.path_points
        missed = [(k, o) for k, o in enumerate(self._outcomes, start=1) if o[0] != Outcome.OK]
        notes, stop = [], None
        if missed:
            k, (outcome, limits) = missed[0]
            reason = ", ".join(
                f"segment {i} at {name}" for i, name in limits
            ) or outcome.name.lower().replace("_", " ")
            notes.append(
                f"{len(missed)} of {len(points)} steps missed their point; the first, step {k}: "
                f"tip {self._tip_errors[k - 1]:.3g} mm from the path point ({reason})"
            )
            stop = Stop(k, outcome, limits)
        if self._refused:
            first = self._refused[0]
            where = ", ".join(f"{v:.1f}" for v in first["target"])
            notes.append(
                f"{len(self._refused)} target(s) refused as blocked; the first, after step "
                f"{first['after_step']}: ({where}) mm is {-first['clearance_mm']:.3g} mm inside "
                f"{first['obstacle']} (tip radius {self.robot.radius[-1]:g} mm included)"
            )
            if stop is None or first["after_step"] < stop.step:
                stop = Stop(first["after_step"] + 1, Outcome.BLOCKED)
        extra: dict[str, Any] = {}
        if self.scene is not None:
            from contiplan.obstacles.report import clearance_report

            extra = clearance_report(self.scene, self.planner, configs)
            extra["refused_targets"] = [dict(entry) for entry in self._refused]
        return TrackResult(
            robot=self.robot,
            planner=self.planner.name,
            params=self.planner.params,
            step_mm=self.step_mm,
            path_points=points,
            configs=configs,
            tip_error_mm=np.array(self._tip_errors),
            deviation_mm=np.array(self._deviations),
            step_time_s=np.array(self._times),
            status="; ".join(notes) or "ok",
            stop=stop,
            extra=extra,
        )

    def record(self, out: str | os.PathLike) -> FilePath:
        """Write :meth:`result` to ``out`` atomically (see :func:`check_record_path`)."""
        from contiplan.io import write_result

        path = check_record_path(out)
        write_result(path, self.result())
        return path


def _check_point(value: object) -> np.ndarray:
    """Three finite numbers (not booleans) as an array (3,)."""
    if type(value) is list and len(value) == 3:  # the fast path: floats, as JSON decodes them
        x, y, z = value
        if type(x) is float and type(y) is float and type(z) is float and math.isfinite(x + y + z):
            return np.array(value)
    if (
        not isinstance(value, list | tuple | np.ndarray)
        or len(value) != 3
        or any(isinstance(v, bool | np.bool_) for v in value)
    ):
        raise ConfigurationError(f"a target is three numbers [x, y, z] in mm, got {value!r:.80}")
    try:
        point = np.array(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise ConfigurationError(
            f"a target is three numbers [x, y, z] in mm, got {value!r:.80}"
        ) from None
    if point.shape != (3,) or not np.all(np.isfinite(point)):
        raise ConfigurationError(f"a target is three finite numbers, got {value!r:.80}")
    return point


def _check_start(robot: Robot, config: object) -> np.ndarray:
    """``check_config``, with anything that is not numbers (text, nesting, huge integers) a
    ConfigurationError too."""
    try:
        return check_config(robot, config)
    except ContiplanError:
        raise
    except (TypeError, ValueError, OverflowError):
        raise ConfigurationError(
            f"a configuration is {3 * robot.n} numbers [L.., phi.., theta..], got {config!r:.80}"
        ) from None


def check_targets(values: object) -> np.ndarray:
    """A non-empty sequence of targets as an array (m, 3)."""
    if not isinstance(values, list | tuple | np.ndarray) or len(values) == 0:
        raise ConfigurationError("targets is a non-empty list of [x, y, z] points")
    return np.array([_check_point(v) for v in values]).reshape(-1, 3)


def check_record_path(out: object) -> FilePath:
    """A path a recording may be written to: the output rule of :func:`check_output_file` (a
    regular file, replaced, or a new name; never a folder, link, device, FIFO or socket), in a
    folder that exists already (a client does not create folders on the server).

    Raises:
        FileFormatError: With one line saying why.
    """
    if not isinstance(out, str | os.PathLike):
        raise FileFormatError("out must be a file name")
    path = check_output_file(out, "recording")
    if not path.parent.is_dir():
        raise FileFormatError(f"cannot write {path}: folder {path.parent} does not exist")
    return path
