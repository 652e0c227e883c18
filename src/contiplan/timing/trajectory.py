"""Time-optimal trajectories through planned configurations, within actuator limits.

The planned configurations ``C_0..C_p`` become actuator positions ``P_0..P_p``
(:class:`~contiplan.actuators.ActuatorMap`). A monotone (PCHIP) cubic through them is the
geometric path, so every actuator moves monotonically from one planned position to the next; its
parameter ``s`` is the chord length in time units (per step, the largest ``|dP| / max_velocity``
over the actuators). toppra finds the fastest ``s(t)`` from rest to rest under every actuator's
velocity and acceleration limits. toppra keeps the limits at its grid points only, so the whole
motion is then slowed uniformly by the (small) factor that keeps them everywhere in between.

Where a segment gives ``max_jerk``, ruckig times each step instead: from the state at ``P_k`` to
``P_{k+1}`` arriving with toppra's velocity there (scaled by the best of a few factors) and zero
acceleration, time-optimally under velocity, acceleration and jerk limits; every planned
configuration is still reached, in order, and the motion starts and ends at rest.

Samples are taken at ``rate_hz`` from 0 and at the instants each planned configuration is
reached, so the samples pass through every one of them. Units: mm, s.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any, NamedTuple

import numpy as np

from contiplan.actuators import ActuatorMap, LimitArrays
from contiplan.errors import ActuatorLimitError, ConfigurationError, TrajectoryError
from contiplan.kinematics.pcc import joint_points
from contiplan.kinematics.robot import Robot, check_config
from contiplan.timing._deps import require_ruckig, require_toppra

DEFAULT_RATE_HZ = 100.0
MAX_SAMPLES = 10_000_000
_GRID_PER_STEP = 16  # toppra grid points per planned step, at least
_GRID_POINTS = 1000  # toppra grid points in all, at least (a coarse grid is slower than needed)
_CHECK_PER_GRID = 8  # limit checks per toppra grid interval
_LIMIT_MARGIN = 1e-4  # relative slack left below the limits by the uniform slow-down
_SPEED_SCALES = (1.0, 0.9, 0.8, 0.7, 0.6, 0.5)  # ruckig: fractions of toppra's waypoint speeds
_SAME_TIME_S = 1e-9
_POSITION_TOLERANCE_MM = 1e-9
_GEOMETRY_KEYS = ("length_min", "length_max", "theta_max")


class Trajectory(NamedTuple):
    """A timed motion through planned configurations, sampled; ``s`` samples, ``a`` actuators.

    Attributes:
        joint_names: Actuator names, shape (a,).
        time_s: Sample times from the start, s, increasing, shape (s,).
        positions_mm: Actuator positions from ``C_init``, mm, shape (s, a).
        velocities_mm_s: mm/s, shape (s, a).
        accelerations_mm_s2: mm/s^2, shape (s, a).
        configs: Configuration at each sample ``[L.., phi.., theta..]``, shape (s, 3n).
        tips_mm: Tip position at each sample, mm, shape (s, 3).
        step: Index of the planned configuration each sample is at or after, shape (s,).
        step_times_s: When each planned configuration ``C_0..C_p`` is reached, s, shape (p+1,).
        limits: The actuators' limits (each (a,)).
        travel_bound_s: A lower bound on the duration: the largest over the actuators of
            (total travel through the planned positions) / ``max_velocity``, s.
        step_bound_s: A tighter lower bound for a motion through the planned configurations in
            order: the sum over the steps of the largest ``|change| / max_velocity``, s.
        jerk_limited: Whether ruckig timed it under jerk limits (else toppra alone).
        completed: Whether the plan reached the end of its path.
        status: ``"ok"``, or how the plan stopped early (it is timed to its last step).
    """

    joint_names: tuple[str, ...]
    time_s: np.ndarray
    positions_mm: np.ndarray
    velocities_mm_s: np.ndarray
    accelerations_mm_s2: np.ndarray
    configs: np.ndarray
    tips_mm: np.ndarray
    step: np.ndarray
    step_times_s: np.ndarray
    limits: LimitArrays
    travel_bound_s: float
    step_bound_s: float
    jerk_limited: bool
    completed: bool
    status: str

    @property
    def duration_s(self) -> float:
        """Time from the start to the last planned configuration, s."""
        return float(self.time_s[-1])

    @property
    def peak_velocity_fraction(self) -> np.ndarray:
        """Largest sampled ``|velocity| / max_velocity`` per actuator, shape (a,)."""
        return np.abs(self.velocities_mm_s).max(axis=0) / self.limits.max_velocity

    @property
    def peak_acceleration_fraction(self) -> np.ndarray:
        """Largest sampled ``|acceleration| / max_acceleration`` per actuator, shape (a,)."""
        return np.abs(self.accelerations_mm_s2).max(axis=0) / self.limits.max_acceleration


class _Profile(NamedTuple):
    """A continuous motion: ``evaluate(times (s,))`` gives positions, velocities, accelerations
    (each (s, a)); ``step_times`` (w,) are the instants of the w distinct waypoints."""

    duration: float
    evaluate: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]
    step_times: np.ndarray
    waypoint_velocities: np.ndarray


def _require_limits(amap: ActuatorMap, robot: Robot) -> None:
    finite = np.isfinite(amap.limits.max_velocity) & np.isfinite(amap.limits.max_acceleration)
    if not finite.all():
        i = int(amap.segment[np.argmin(finite)])
        raise TrajectoryError(
            f"segment {i} of robot {robot.name!r} has no [segment.limits] table: a trajectory "
            f"needs max_velocity and max_acceleration for every actuator"
        )


def _check_positions(
    amap: ActuatorMap, positions: np.ndarray, steps: np.ndarray, where: str
) -> None:
    """Raise ActuatorLimitError for the first (in time) position beyond a limit."""
    low, high = amap.limits.min_position, amap.limits.max_position
    bad = (positions < low - _POSITION_TOLERANCE_MM) | (positions > high + _POSITION_TOLERANCE_MM)
    if not bad.any():
        return
    row, column = np.argwhere(bad)[0]
    value = float(positions[row, column])
    limit = float(low[column] if value < low[column] else high[column])
    name = amap.names[column]
    side = "min_position" if value < low[column] else "max_position"
    raise ActuatorLimitError(
        f"actuator {name} needs {value:.4g} mm {where} step {int(steps[row])}, beyond its "
        f"{side} {limit:g} mm",
        actuator=name,
        step=int(steps[row]),
        value=value,
        limit=limit,
    )


def _monotone_path(ta: Any, knots: np.ndarray, points: np.ndarray) -> Any:
    """toppra's geometric path through ``points`` (w, a) at ``knots`` (w,): a PCHIP interpolant,
    so each actuator moves monotonically between consecutive points (a cubic spline overshoots
    them by up to 2.4 mm on Path2) at the price of a second derivative that jumps at the knots."""
    from scipy.interpolate import PchipInterpolator

    spline = PchipInterpolator(knots, points, axis=0)
    derivatives = (spline, spline.derivative(1), spline.derivative(2))

    class MonotonePath(ta.interpolator.AbstractGeometricPath):
        def __call__(self, s: np.ndarray, order: int = 0) -> np.ndarray:
            return derivatives[order](s)

        @property
        def dof(self) -> int:
            return points.shape[1]

        @property
        def path_interval(self) -> np.ndarray:
            return np.array([knots[0], knots[-1]])

        @property
        def waypoints(self) -> tuple[np.ndarray, np.ndarray]:
            return knots, points

    return MonotonePath()


def _toppra_profile(points: np.ndarray, limits: LimitArrays) -> _Profile:
    """Time-optimal rest-to-rest motion along the monotone path through ``points`` (w, a)."""
    ta = require_toppra()
    from toppra import algorithm, constraint

    vmax, amax = limits.max_velocity, limits.max_acceleration
    chords = np.max(np.abs(np.diff(points, axis=0)) / vmax, axis=1)
    knots = np.concatenate([[0.0], np.cumsum(chords)])
    path = _monotone_path(ta, knots, points)
    per_step = max(_GRID_PER_STEP, math.ceil(_GRID_POINTS / len(chords)))
    fractions = np.arange(per_step) / per_step
    grid = np.append((knots[:-1, None] + np.outer(chords, fractions)).ravel(), knots[-1])
    # the path's second derivative jumps at the knots: constrain just before each one too
    grid = np.sort(np.append(grid, knots[1:-1] - 1e-6 * np.minimum(chords[:-1], chords[1:])))
    constraints = [
        constraint.JointVelocityConstraint(np.column_stack([-vmax, vmax])),
        constraint.JointAccelerationConstraint(
            np.column_stack([-amax, amax]),
            discretization_scheme=constraint.DiscretizationType.Interpolation,
        ),
    ]
    solver = algorithm.TOPPRA(constraints, path, gridpoints=grid)
    _, speed, _ = solver.compute_parameterization(0.0, 0.0)
    if speed is None or not np.all(np.isfinite(speed)):
        raise TrajectoryError("toppra found no time parameterisation of the plan")
    # between grid points the path acceleration is constant (as toppra's ParametrizeConstAccel)
    step = np.diff(grid)
    path_acceleration = (speed[1:] ** 2 - speed[:-1] ** 2) / (2 * step)
    grid_times = np.concatenate([[0.0], np.cumsum(2 * step / (speed[:-1] + speed[1:]))])

    def joint_state(s_values, s_speed, interval):
        d1 = path(s_values, 1)
        return (
            path(s_values),
            d1 * s_speed[:, None],
            path(s_values, 2) * s_speed[:, None] ** 2 + d1 * path_acceleration[interval, None],
        )

    # toppra keeps the limits at its grid points: check in between, slow down uniformly to fit
    interval = np.repeat(np.arange(len(step)), _CHECK_PER_GRID)
    offset = np.tile(np.arange(_CHECK_PER_GRID) / _CHECK_PER_GRID, len(step)) * step[interval]
    squared = speed[interval] ** 2 + 2 * path_acceleration[interval] * offset
    _, velocity, acceleration = joint_state(
        grid[interval] + offset, np.sqrt(np.maximum(squared, 0.0)), interval
    )
    over_velocity = np.max(np.abs(velocity) / vmax)
    over_acceleration = np.max(np.abs(acceleration) / amax)
    slow = max(1.0, over_velocity, math.sqrt(over_acceleration)) * (1 + _LIMIT_MARGIN)

    def evaluate(times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        inner = np.clip(np.asarray(times, dtype=float) / slow, 0.0, grid_times[-1])
        i = np.clip(np.searchsorted(grid_times, inner, side="right") - 1, 0, len(step) - 1)
        tau = inner - grid_times[i]
        s_values = np.clip(grid[i] + speed[i] * tau + 0.5 * path_acceleration[i] * tau**2,
                           grid[i], grid[i + 1])  # fmt: skip
        position, velocity, acceleration = joint_state(
            s_values, np.maximum(speed[i] + path_acceleration[i] * tau, 0.0), i
        )
        return position, velocity / slow, acceleration / slow**2

    at_knots = np.searchsorted(grid, knots)
    return _Profile(
        duration=float(grid_times[-1] * slow),
        evaluate=evaluate,
        step_times=grid_times[at_knots] * slow,
        waypoint_velocities=path(knots, 1) * speed[at_knots, None] / slow,
    )


def _ruckig_profile(points: np.ndarray, limits: LimitArrays, velocities: np.ndarray) -> _Profile:
    """Jerk-limited motion through ``points`` (w, a), each step timed by ruckig, arriving at
    ``P_k`` with a fraction of ``velocities`` (w, a) and zero acceleration."""
    rk = require_ruckig()
    dofs = points.shape[1]
    cap = limits.max_velocity * (1 - 1e-9)
    generator = rk.Ruckig(dofs)
    best: list[Any] | None = None
    for scale in _SPEED_SCALES:
        targets = np.clip(velocities * scale, -cap, cap)
        targets[[0, -1]] = 0.0  # rest to rest
        pieces: list[Any] = []
        for k in range(len(points) - 1):
            request = rk.InputParameter(dofs)
            request.current_position = points[k]
            request.current_velocity = targets[k]
            request.current_acceleration = np.zeros(dofs)
            request.target_position = points[k + 1]
            request.target_velocity = targets[k + 1]
            request.target_acceleration = np.zeros(dofs)
            request.max_velocity = limits.max_velocity
            request.max_acceleration = limits.max_acceleration
            request.max_jerk = limits.max_jerk
            piece = rk.Trajectory(dofs)
            try:
                outcome = generator.calculate(request, piece)
            except RuntimeError:
                break
            if outcome not in (rk.Result.Working, rk.Result.Finished):
                break
            pieces.append(piece)
        else:
            if best is None or sum(p.duration for p in pieces) < sum(p.duration for p in best):
                best = pieces
    if best is None:
        raise TrajectoryError("ruckig found no jerk-limited motion through the plan")
    starts = np.concatenate([[0.0], np.cumsum([p.duration for p in best])])

    def evaluate(times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        times = np.asarray(times, dtype=float)
        index = np.clip(np.searchsorted(starts, times, side="right") - 1, 0, len(best) - 1)
        local = np.minimum(times - starts[index], [best[i].duration for i in index])
        states = [best[i].at_time(t) for t, i in zip(local, index, strict=True)]
        columns = zip(*states, strict=True)
        position, velocity, acceleration = (np.array(c, dtype=float) for c in columns)
        return position, velocity, acceleration

    return _Profile(float(starts[-1]), evaluate, starts, velocities)


def _sample_times(duration: float, step_times: np.ndarray, rate_hz: float) -> np.ndarray:
    """Times at ``rate_hz`` from 0 and every step instant, increasing, ``duration`` last.

    A uniform time closer than a quarter period to a step instant is left out (the instant
    replaces it), so no two samples are much closer than the steps themselves.
    """
    if duration * rate_hz > MAX_SAMPLES:
        raise TrajectoryError(
            f"{duration:.4g} s at {rate_hz:g} Hz is more than {MAX_SAMPLES} samples; lower --rate"
        )
    uniform = np.arange(math.floor(duration * rate_hz + 1e-9) + 1) / rate_hz
    nearest = np.searchsorted(step_times, uniform).clip(1, len(step_times) - 1)
    gap = np.minimum(
        np.abs(uniform - step_times[nearest - 1]), np.abs(uniform - step_times[nearest])
    )
    times = np.union1d(uniform[gap > 0.25 / rate_hz], step_times)
    return times[times <= duration + _SAME_TIME_S]


def time_optimal_trajectory(
    robot: Robot,
    configs: np.ndarray,
    rate_hz: float = DEFAULT_RATE_HZ,
    *,
    actuators: ActuatorMap | None = None,
    status: str = "ok",
) -> Trajectory:
    """The fastest rest-to-rest motion through ``configs`` in order, within actuator limits.

    Args:
        robot: The robot, with ``[segment.actuation]`` and ``[segment.limits]`` for every segment.
        configs: Planned configurations ``C_0..C_p`` (``C_0`` the start), shape (p+1, 3n).
        rate_hz: Sampling rate, Hz (> 0).
        actuators: The actuator map; default ``ActuatorMap.from_robot(robot)`` (pass a
            calibrated one to time for it).
        status: ``"ok"`` for a plan that reached its path's end, else how it stopped.

    Returns:
        The sampled trajectory.

    Raises:
        TrajectoryError: Missing limits, a bad rate, or a segment without length actuation
            whose length the plan changes.
        ActuatorLimitError: The plan needs an actuator beyond its position limits.
        ConfigurationError: A configuration does not fit the robot.
    """
    if (
        isinstance(rate_hz, bool)
        or not isinstance(rate_hz, int | float)
        or not 0 < rate_hz < math.inf
    ):
        raise TrajectoryError(f"the sampling rate must be a positive number of Hz, got {rate_hz!r}")
    amap = ActuatorMap.from_robot(robot) if actuators is None else actuators
    _require_limits(amap, robot)
    planned = np.asarray(configs, dtype=float)
    if planned.ndim != 2 or len(planned) == 0:
        raise ConfigurationError(
            f"planned configurations have shape (p+1, 3n), got {planned.shape}"
        )
    for k, config in enumerate(planned):
        try:
            check_config(robot, config, tolerance=1e-6)
        except ConfigurationError as exc:
            raise ConfigurationError(f"planned configuration {k}: {exc}") from None
    lengths = planned[:, : robot.n]
    moved = np.abs(lengths - amap.initial_lengths) > 1e-6
    for k, i in np.argwhere(moved & amap.fixed_length):
        raise TrajectoryError(
            f'segment {i + 1} has no length actuation (extension = "none") but step {k} '
            f"changes its length to {lengths[k, i]:.4g} mm"
        )
    points = amap.positions(planned)
    steps = np.arange(len(points))
    _check_positions(amap, points, steps, "at")
    # a step that moves no actuator adds no waypoint (the spline needs distinct knots)
    kept = [0]
    for k in range(1, len(points)):
        if np.max(np.abs(points[k] - points[kept[-1]]) / amap.limits.max_velocity) > 1e-12:
            kept.append(k)
    jerk_limited = bool(np.isfinite(amap.limits.max_jerk).any())
    if len(kept) == 1:
        profile = _Profile(
            0.0,
            lambda t: (np.repeat(points[:1], len(t), 0),) + (np.zeros((len(t), amap.count)),) * 2,
            np.zeros(1),
            np.zeros((1, amap.count)),
        )
    else:
        profile = _toppra_profile(points[kept], amap.limits)
        if jerk_limited:
            profile = _ruckig_profile(points[kept], amap.limits, profile.waypoint_velocities)
    # every planned step is reached when its last distinct predecessor waypoint is
    step_times = profile.step_times[np.searchsorted(kept, steps, side="right") - 1]
    times = _sample_times(profile.duration, profile.step_times, float(rate_hz))
    positions, velocities, accelerations = profile.evaluate(times)
    sample_steps = np.searchsorted(step_times, times + _SAME_TIME_S, side="right") - 1
    _check_positions(amap, positions, sample_steps, "after")
    sample_configs = amap.configs(positions)
    return Trajectory(
        joint_names=amap.names,
        time_s=times,
        positions_mm=positions,
        velocities_mm_s=velocities,
        accelerations_mm_s2=accelerations,
        configs=sample_configs,
        tips_mm=np.array([joint_points(c)[-1] for c in sample_configs]),
        step=sample_steps,
        step_times_s=step_times,
        limits=amap.limits,
        travel_bound_s=float(
            np.max(np.abs(np.diff(points, axis=0)).sum(axis=0) / amap.limits.max_velocity)
        ),
        step_bound_s=float(
            np.sum(np.max(np.abs(np.diff(points, axis=0)) / amap.limits.max_velocity, axis=1))
        ),
        jerk_limited=jerk_limited,
        completed=status == "ok",
        status=status,
    )


def check_same_robot(robot: Robot, planned_for: Mapping[str, Any], source: str) -> None:
    """Raise TrajectoryError unless ``planned_for`` (a result's ``robot`` object) has
    ``robot``'s segments (count, ``length_min``, ``length_max``, ``theta_max``, to 1e-9)."""
    segments = planned_for.get("segments") if isinstance(planned_for, Mapping) else None
    name = planned_for.get("name", "?") if isinstance(planned_for, Mapping) else "?"
    if not isinstance(segments, list) or len(segments) != robot.n:
        count = len(segments) if isinstance(segments, list) else "no"
        raise TrajectoryError(
            f"{source} was planned for robot {name!r} with {count} segments, not for "
            f"{robot.name!r} with {robot.n}"
        )
    mine_all = robot.to_dict()["segments"]
    for i, (theirs, mine) in enumerate(zip(segments, mine_all, strict=True), start=1):
        for key in _GEOMETRY_KEYS:
            value = theirs.get(key) if isinstance(theirs, Mapping) else None
            if not isinstance(value, int | float) or not math.isclose(
                value, mine[key], rel_tol=0, abs_tol=1e-9
            ):
                raise TrajectoryError(
                    f"{source} was planned for robot {name!r}, not for {robot.name!r}: segment "
                    f"{i} {key} is {value!r} there and {mine[key]:g} here"
                )


def trajectory_from_result(
    result: Mapping[str, Any],
    robot: Robot,
    rate_hz: float = DEFAULT_RATE_HZ,
    *,
    source: str = "the result",
    actuators: ActuatorMap | None = None,
) -> Trajectory:
    """Time the configurations of a ``contiplan.track/1`` result for ``robot``.

    A result that stopped early (``status`` other than ``"ok"``, or a ``stop`` object) is timed
    up to its last configuration and the trajectory's ``status`` says so.

    Raises:
        TrajectoryError: The result was planned for another robot, or see
            :func:`time_optimal_trajectory`.
    """
    check_same_robot(robot, result.get("robot"), source)
    try:
        configs = np.array(result.get("configs"), dtype=float)
    except (TypeError, ValueError):
        raise TrajectoryError(f"{source}: 'configs' is not an array of numbers") from None
    if configs.ndim != 2 or configs.shape[1] != 3 * robot.n or len(configs) == 0:
        raise TrajectoryError(f"{source}: 'configs' must have shape (p+1, {3 * robot.n})")
    status = result.get("status", "ok")
    stop = result.get("stop")
    if status != "ok" or stop:
        status = (
            f"the plan stopped early ({status}); timed up to its last configuration, "
            f"step {len(configs) - 1}"
        )
    return time_optimal_trajectory(robot, configs, rate_hz, actuators=actuators, status=status)
