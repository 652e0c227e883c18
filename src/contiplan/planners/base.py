"""The planner interface (streaming and batch) and the result of a tracking run.

Every planner is a stateful object configured in its constructor (scikit-learn style):
``reset(config)`` puts it at a configuration, ``step(Q_k)`` returns the next configuration, as a
robot controller would call it every cycle. ``track(path)`` runs a whole path in batch, times
each step and measures the result with :mod:`contiplan.metrics`, independently of the planner.
"""

from __future__ import annotations

import abc
import math
import time
from dataclasses import dataclass, field
from typing import Any, ClassVar, NamedTuple

import numpy as np
from numba import njit

from contiplan.errors import ConfigurationError, PlannerError
from contiplan.kinematics.pcc import forward_kinematics_kernel
from contiplan.kinematics.robot import Robot, check_config, wrap_angle
from contiplan.metrics import deviations, timing_summary, tip_errors
from contiplan.paths.path import Path
from contiplan.planners.outcome import Outcome, Stop, describe_limits, segment_limits

RESULT_FORMAT = "contiplan.track/1"

_FLOAT = np.dtype(np.float64)  # converting dtype=float on every step costs 30-50 ns


class StepResult(NamedTuple):
    """Outcome of one planner update.

    Attributes:
        config: The new configuration ``[L.., phi.., theta..]``, shape (3n,).
        tip_error_mm: ``|P_n - Q_k|`` as the planner computed it, mm.
        outcome: :attr:`Outcome.OK` when the tip is within the planner's ``tip_tolerance_mm``
            of ``Q_k``; else :attr:`Outcome.LIMIT` or :attr:`Outcome.NOT_CONVERGED`.
        limit_flags: Per-segment ``LIMIT_*`` bit masks (n,) int64 of the limits the answer
            sits on (:mod:`contiplan.kinematics.arcfit`); zeros when none (then possibly one
            read-only array shared by several results).
        deviation_mm: ``d_k`` of the answer, mm, when the planner measured it exactly as
            :mod:`contiplan.metrics` does (``SAMPLES_PER_SEGMENT`` samples a segment, the track
            since its reset), so that a caller need not measure it again; NaN when it did not.
        step: The 1-based index ``k`` of this step among the planner's steps since its reset
            (the path point ``Q_k`` it was for, as :attr:`Stop.step`); 0 only on a result built
            outside :meth:`Planner.step`.
    """

    config: np.ndarray
    tip_error_mm: float
    outcome: Outcome
    limit_flags: np.ndarray
    deviation_mm: float = math.nan
    step: int = 0

    @property
    def limit(self) -> str:
        """Prose for people: which limits the answer sits on (empty when none)."""
        return describe_limits(self.limit_flags)


# StepResult(...) without the Python-level __new__ of a NamedTuple (0.1-0.2 us a step)
new_tuple = tuple.__new__


def numbered(result: StepResult, step: int) -> StepResult:
    """``result`` with its :attr:`StepResult.step` set to ``step``."""
    return new_tuple(StepResult, (*result[:5], step))


class PlannerInputs(NamedTuple):
    """What a planner class takes besides the robot and its own options (its declaration).

    Callers (the command line, the experiments) read it instead of testing planner names.

    Attributes:
        iv: The constructor takes ``iv`` (PAHF's ``[k_L, theta_rot, theta_y]``) and
            ``iv_source``, so an IV can be given, or predicted by an IV model.
        iv_model: Without a given IV, a run on a known path takes the IV network's prediction
            for it (:func:`contiplan.learning.planner_iv`); else the constructor's default IV.
        scene: The constructor takes ``scene`` (obstacles) and acts on it.
    """

    iv: bool = False
    iv_model: bool = False
    scene: bool = False


def checked_target(target: object) -> tuple[np.ndarray, list[float]]:
    """A target point (3,) as an array and as three Python floats ``[x, y, z]`` (mm).

    Raises:
        ConfigurationError: Any other shape, or a value that is not a finite number.
    """
    try:
        point = np.asarray(target, _FLOAT)
        # Python floats are cheaper to check than numpy scalars; any shape but (3,) fails here
        # too (unpacking, or adding lists and checking a list).
        coordinates = point.tolist()
        x, y, z = coordinates
        if math.isfinite(x + y + z):
            return point, coordinates
    except (TypeError, ValueError):
        pass
    raise ConfigurationError(f"a target point is three finite numbers, got {target!r}")


class Planner(abc.ABC):
    """A head-following planner for one robot.

    Subclasses set ``name`` (and ``inputs`` when they take an IV or a scene), implement
    ``params`` and ``_step`` and may extend ``reset``.

    Attributes:
        robot: The robot planned for.
        tip_tolerance_mm: A step whose tip is farther than this from ``Q_k`` did not reach it.
        config_: The current configuration (3n,), a copy of the planner's own (a step's
            ``StepResult.config`` is the caller's too): writing into either moves nothing.
        track_points_: The path points ``Q_1..Q_k`` since the reset, kept by the planners whose
            step needs the whole track ``Gamma_k`` (``pso``, ``optimal``: their ``_step``
            appends its target); empty for the others, whose memory does not grow with the run.
    """

    name: ClassVar[str]
    inputs: ClassVar[PlannerInputs] = PlannerInputs()
    tip_tolerance_mm: float = 1e-6

    def __init__(self, robot: Robot) -> None:
        if not isinstance(robot, Robot):
            raise PlannerError(f"robot must be a Robot, got {type(robot).__name__}")
        self.robot = robot
        self.reset()

    @property
    @abc.abstractmethod
    def params(self) -> dict[str, Any]:
        """The planner's options as JSON-ready values."""

    @property
    def config_(self) -> np.ndarray:
        """The current configuration (3n,), a copy."""
        return self._current.copy()

    @config_.setter
    def config_(self, config: np.ndarray) -> None:
        self._current = np.array(config, dtype=_FLOAT)

    def reset(self, config: np.ndarray | None = None) -> None:
        """Start from ``config`` (3n,), default the robot's initial configuration.

        Also forgets the track: the reference curve restarts from this configuration's body.
        """
        start = self.robot.initial_config() if config is None else check_config(self.robot, config)
        self.initial_config_ = start.copy()
        self.config_ = start
        self._steps = 0
        self.track_points_: list[np.ndarray] = []

    def step(self, target: np.ndarray) -> StepResult:
        """Move the tip to the next path point ``target`` (3,), mm; returns the update."""
        result = self._step(checked_target(target)[0])
        self._current = result[0].copy()  # the result's configuration is the caller's
        self._steps += 1
        return numbered(result, self._steps)

    @abc.abstractmethod
    def _step(self, target: np.ndarray) -> StepResult:
        """One update from ``self.config_`` towards ``target`` (3,)."""

    def track(
        self,
        path: Path,
        config: np.ndarray | None = None,
        progress: bool = False,
        scene: Any = None,
    ) -> TrackResult:
        """Follow a whole path; see :func:`track`."""
        return track(self, path, config, progress=progress, scene=scene)


def chain_size(n: int, parameters: int = 0) -> int:
    """Length of a :class:`JointStatePlanner`'s packed chain (:func:`chain_views`)."""
    return 21 * n + 15 + parameters


# inlined, as fit_configuration_kernel: views made and passed on without reference counts
@njit(cache=True, inline="always")
def chain_views(chain, n):
    """Views of a :class:`JointStatePlanner`'s packed chain ``chain`` for ``n`` segments.

    ``chain`` (:func:`chain_size`,) holds ``config`` (3n,), then ``length_min``,
    ``length_max``, ``theta_max`` (n,) each, the joint points ``P_0..P_n`` and as many scratch
    points ((n+1, 3) each), the frames at the joints (n+1, 3, 3), then the planner's own
    parameters. Returns ``(config, length_min, length_max, theta_max, joints, scratch, frames,
    parameters)``. Slices cost nothing in compiled code, a reshape about 0.03 us: two here.
    """
    points = chain[6 * n : 12 * n + 6].reshape((2 * n + 2, 3))
    return (
        chain[: 3 * n],
        chain[3 * n : 4 * n],
        chain[4 * n : 5 * n],
        chain[5 * n : 6 * n],
        points[: n + 1],
        points[n + 1 :],
        chain[12 * n + 6 : 21 * n + 15].reshape((n + 1, 3, 3)),
        chain[21 * n + 15 :],
    )


class JointStatePlanner(Planner):
    """A planner whose compiled kernels update the chain in place, one work array set a robot.

    It keeps the limits and the chain state the kernels work on packed in one array, with a
    named view for each part (:func:`chain_views`): a kernel called from Python pays about 0.1 us
    for every array it takes, so a streaming step's kernel takes the packed one. ``reset`` puts
    the configuration there and computes its joints and frames; ``config_`` copies it when read,
    so a step keeps no copy besides the one it returns.

    Args:
        robot: The robot.
        parameters: Size of the planner's own part of ``_chain`` (``_parameters``).

    Attributes:
        _chain: The packed chain, (:func:`chain_size`,).
        _parameters: The planner's part of ``_chain`` (e.g. PAHF's auxiliary-point terms).
        _length_min, _length_max, _theta_max: The robot's limits (n,), mm and rad.
        _config: Working configuration (3n,), updated in place by the kernels.
        _joints: Joint points ``P_0..P_n`` of ``_config``, shape (n+1, 3), mm.
        _frames: Frames at the joint points, shape (n+1, 3, 3).
        _scratch: Scratch points (n+1, 3), mm (PAHF's moved joints).
        _limits: Per-segment ``LIMIT_*`` bit masks (n,) for the kernels that write them (the
            iterative planners; PAHF keeps its masks as floats in ``_parameters``).
        _no_limits: Read-only zero masks (n,), shared by the results of steps with no limit.
    """

    def __init__(self, robot: Robot, parameters: int = 0) -> None:
        n = robot.n
        self._chain = np.zeros(chain_size(n, parameters))
        self._chain_views(n)
        self._length_min[:] = robot.length_min
        self._length_max[:] = robot.length_max
        self._theta_max[:] = robot.theta_max
        self._limits = np.zeros(n, dtype=np.int64)
        self._no_limits = np.zeros(n, dtype=np.int64)
        self._no_limits.flags.writeable = False
        super().__init__(robot)

    def _chain_views(self, n: int) -> None:
        """Name the parts of ``_chain`` (:func:`chain_views`)."""
        (self._config, self._length_min, self._length_max, self._theta_max, self._joints,
         self._scratch, self._frames, self._parameters) = chain_views(self._chain, n)  # fmt: skip

    def __setstate__(self, state: dict[str, Any]) -> None:
        # copy.deepcopy and pickle copy each view on its own: make them views of _chain again.
        self.__dict__.update(state)
        self._chain_views(self.robot.n)

    @property
    def config_(self) -> np.ndarray:
        """The current configuration (3n,): a copy of the kernels' working one, ``_config``."""
        return self._config.copy()

    @config_.setter
    def config_(self, config: np.ndarray) -> None:
        # Planner.reset's: put the chain at ``config`` (3n,).
        self._config[:] = config
        forward_kinematics_kernel(self._config, self._joints, self._frames)

    def step(self, target: np.ndarray) -> StepResult:
        """Move the tip to the next path point ``target`` (3,), mm; returns the update."""
        # The state is ``_config``, which ``_step`` returns a copy of: nothing to keep.
        result = self._step(checked_target(target)[0])
        self._steps += 1
        return numbered(result, self._steps)

    @property
    def joint_points_(self) -> np.ndarray:
        """Current joint points ``P_0..P_n`` (n+1, 3), mm."""
        return self._joints.copy()


@dataclass(frozen=True)
class TrackResult:
    """A tracking run, as written to ``contiplan.track/1`` files.

    Attributes:
        robot: The robot.
        planner: Planner name.
        params: Planner options.
        step_mm: Path step, mm.
        path_points: ``Q_1..Q_p``, shape (p, 3), mm.
        configs: Row 0 the initial configuration, row k after ``Q_k``; shape (k+1, 3n), k <= p.
        tip_error_mm: ``|P_n - Q_k|`` per step, shape (k,), mm.
        deviation_mm: ``d_k`` per step, shape (k,), mm.
        step_time_s: Wall time of each planner update, shape (k,), s.
        status: ``"ok"``, or why the run stopped early (prose for people).
        stop: Where and why the run stopped early, as data; None when it completed.
        extra: Further JSON-ready fields (e.g. clearance) written at the top level.
    """

    robot: Robot
    planner: str
    params: dict[str, Any]
    step_mm: float
    path_points: np.ndarray
    configs: np.ndarray
    tip_error_mm: np.ndarray
    deviation_mm: np.ndarray
    step_time_s: np.ndarray
    status: str = "ok"
    stop: Stop | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def outcome(self) -> Outcome:
        """:attr:`Outcome.OK` when the run completed, else the stop's reason."""
        return Outcome.OK if self.stop is None else self.stop.reason

    @property
    def error_mm(self) -> float:
        """``Error_path`` (Eq. 11): the largest deviation over the run, mm."""
        return float(self.deviation_mm.max()) if self.deviation_mm.size else float("nan")

    @property
    def mean_deviation_mm(self) -> float:
        """Mean of ``d_k`` over the run, mm."""
        return float(self.deviation_mm.mean()) if self.deviation_mm.size else float("nan")

    @property
    def completed(self) -> bool:
        """Whether the tip reached every path point."""
        return self.stop is None

    @property
    def step_time_summary(self) -> dict[str, float]:
        """Median, p99 and max single-step time, s."""
        return timing_summary(self.step_time_s)

    def to_dict(self) -> dict[str, Any]:
        """The ``contiplan.track/1`` JSON object (docs/conventions.md#result-file)."""
        configs = np.array(self.configs, dtype=float)
        n = self.robot.n
        configs[:, n : 2 * n] = wrap_angle(configs[:, n : 2 * n])
        data: dict[str, Any] = {
            "format": RESULT_FORMAT,
            "robot": {"name": self.robot.name, **self.robot.to_dict()},
            "planner": {"name": self.planner, "params": self.params},
            "step_mm": self.step_mm,
            "path_points": self.path_points.tolist(),
            "configs": configs.tolist(),
            "tip_error_mm": self.tip_error_mm.tolist(),
            "deviation_mm": self.deviation_mm.tolist(),
            "error_mm": self.error_mm,
            "mean_deviation_mm": self.mean_deviation_mm,
            "step_time_s": self.step_time_summary,
            "status": self.status,
            "stop": None if self.stop is None else self.stop.to_dict(),
        }
        data.update(self.extra)
        return data


def track(
    planner: Planner,
    path: Path,
    config: np.ndarray | None = None,
    progress: bool = False,
    scene: Any = None,
) -> TrackResult:
    """Run ``planner`` along ``path`` from ``config`` (default the initial configuration).

    One warm-up step (then a reset) keeps JIT compilation out of the timings. The run stops at
    the first step whose outcome is not :attr:`Outcome.OK` (its tip misses the point by more than
    the planner's tolerance); ``stop`` says where and why, ``status`` in prose. Deviations and
    tip errors are measured here, not taken from the planner.

    Args:
        planner: The planner (its state is reset).
        path: The path; ``path.points`` are the targets.
        config: Start configuration (3n,).
        progress: Show a progress bar.
        scene: Obstacles (:class:`contiplan.obstacles.Scene`) to measure clearance against;
            default the planner's own ``scene``. With a scene the run stops before a path point
            that lies in an obstacle, and the result gets ``min_clearance_mm``, per-step
            ``clearance_mm`` and ``adjusted_steps`` (computed after the timed loop).

    Returns:
        The run, with timings of every step.
    """
    scene = getattr(planner, "scene", None) if scene is None else scene
    blocked = None
    if scene is not None:
        from contiplan.obstacles.report import path_blockage

        planner.reset(config)
        blocked = path_blockage(scene, planner.robot, planner.config_, path.points)
    planner.reset(config)
    planner.step(path.points[0])
    planner.reset(config)
    configs = [planner.config_]
    times = []
    status = "ok"
    stop = None
    points = path.points
    iterator = range(len(points))
    if progress:
        from tqdm import tqdm

        iterator = tqdm(iterator, desc=f"{planner.name}", unit="step", leave=False)
    clock = time.perf_counter
    for k in iterator:
        if blocked is not None and k == blocked[0]:
            status = blocked[1]
            stop = Stop(k + 1, Outcome.BLOCKED)
            break
        start = clock()
        result = planner.step(points[k])
        times.append(clock() - start)
        configs.append(np.array(result.config, dtype=float))
        if result.outcome != Outcome.OK:
            stop = Stop(k + 1, Outcome(result.outcome), segment_limits(result.limit_flags))
            reason = result.limit or "the planner did not converge"
            status = (
                f"stopped at step {k + 1} of {len(points)}: tip {result.tip_error_mm:.3g} mm "
                f"from the path point ({reason})"
            )
            break
    configs_array = np.array(configs)
    extra: dict[str, Any] = {}
    if scene is not None:
        from contiplan.obstacles.report import clearance_report

        extra = clearance_report(scene, planner, configs_array)
    return TrackResult(
        robot=planner.robot,
        planner=planner.name,
        params=planner.params,
        step_mm=path.step_mm,
        path_points=np.asarray(path.points),
        configs=configs_array,
        tip_error_mm=tip_errors(configs_array, points),
        deviation_mm=deviations(configs_array, points),
        step_time_s=np.array(times),
        status=status,
        stop=stop,
        extra=extra,
    )
