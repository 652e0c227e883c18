"""PSO: a particle swarm minimising ``d_k`` with the tip on ``Q_k`` (docs/conventions.md#baselines).

A particle is the first n-1 segments of a configuration in curvature coordinates
``(L, theta cos phi, theta sin phi)`` (smooth through straight segments); the last segment is
not searched but projected: it is the arc from the end of segment n-1 to ``Q_k``
(:func:`contiplan.planners.objective.project_tip_kernel`), so every particle whose projected arc
is within the limits meets the tip constraint exactly. A particle whose arc had to be clamped is
infeasible and scores ``1e12`` plus its tip error (mm), so any feasible particle beats it.

The swarm is warm-started around the previous configuration: particle 0 is the previous
configuration, the others are Gaussian perturbations of it (``spread_mm`` on lengths,
``spread_rad`` on bending components). The update is the standard inertia-weight PSO,

    v <- w v + c1 r1 (p_best - x) + c2 r2 (g_best - x),   x <- x + v,

with ``r1, r2`` uniform in [0, 1) per component (drawn from ``seed``), velocities capped at four
times the spread, lengths clipped to their limits and bending vectors to ``theta_max``. The
default ``w = 0.7298, c1 = c2 = 1.49618`` are Clerc's constriction coefficients. One whole step
(all iterations) runs in one compiled kernel.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from numba import njit

from contiplan.errors import PlannerError
from contiplan.kinematics.curvature import curvature_from_config
from contiplan.kinematics.limits import Limits
from contiplan.kinematics.pcc import backbone_kernel
from contiplan.kinematics.robot import Robot
from contiplan.metrics import SAMPLES_PER_SEGMENT
from contiplan.paths.polyline import Polyline, bounded_max_kernel
from contiplan.planners.base import Planner, StepResult
from contiplan.planners.objective import (
    initial_backbone,
    project_tip_kernel,
    step_reference,
)
from contiplan.planners.options import MAX_SEED, check_integer, missed_step_result
from contiplan.planners.outcome import Outcome
from contiplan.planners.registry import register

DEFAULT_PARTICLES = 30
DEFAULT_ITERATIONS = 60
DEFAULT_INERTIA = 0.7298
DEFAULT_C1 = 1.49618
DEFAULT_C2 = 1.49618
DEFAULT_SPREAD_MM = 1.0
DEFAULT_SPREAD_RAD = 0.03
# Most memory the random numbers of one step may take, bytes.
MAX_STEP_BYTES = 1 << 30

# Score of a particle whose projected last segment had to be clamped (plus its tip error).
_INFEASIBLE = 1e12


@njit(cache=True)
def _particle_config(x, previous, n, config):
    """Paper coordinates (3n,) from a particle ``x`` (3(n-1),); the last segment from previous."""
    for i in range(n - 1):
        kx, ky = x[(n - 1) + i], x[2 * (n - 1) + i]
        theta = np.sqrt(kx * kx + ky * ky)
        config[i] = x[i]
        config[n + i] = np.arctan2(ky, kx) if theta > 0.0 else previous[n + i]
        config[2 * n + i] = theta
    config[n - 1] = previous[n - 1]
    config[2 * n - 1] = previous[2 * n - 1]
    config[3 * n - 1] = previous[3 * n - 1]


class Swarm(NamedTuple):
    """One step's swarm, P particles of ``d = 3(n-1)`` coordinates, ``I`` iterations.

    Attributes:
        positions: Initial particles (P, d); updated in place.
        velocities: Initial velocities (P, d); updated in place.
        random1, random2: Uniform [0, 1) numbers (I, P, d) of the two attraction terms.
    """

    positions: np.ndarray
    velocities: np.ndarray
    random1: np.ndarray
    random2: np.ndarray


class SwarmCoefficients(NamedTuple):
    """The update's coefficients: ``inertia``, ``c1``, ``c2`` and the per-component velocity
    cap ``velocity_max`` (d,)."""

    inertia: float
    c1: float
    c2: float
    velocity_max: np.ndarray


class ScoreScratch(NamedTuple):
    """Scratch of :func:`_score`: a configuration (3n,), backbone samples (n m, 3) and the
    frame ``(rotation (3, 3), origin (3,))`` of :func:`project_tip_kernel`."""

    config: np.ndarray
    samples: np.ndarray
    rotation: np.ndarray
    origin: np.ndarray


@njit(cache=True)
def _score(x, previous, target, limits, reference, m, bound, scratch):
    """Squared deviation of particle ``x`` from ``reference`` (``Gamma_k``) or a value above
    ``bound``; fills ``scratch.config``."""
    n = previous.shape[0] // 3
    config = scratch.config
    _particle_config(x, previous, n, config)
    miss = project_tip_kernel(config, target, limits.length_min, limits.length_max,
                              limits.theta_max, scratch.rotation, scratch.origin)  # fmt: skip
    if miss > 1e-9:
        return _INFEASIBLE + miss
    backbone_kernel(config, m, scratch.samples)
    line = Polyline(reference.vertices, reference.centers, reference.radii)
    return bounded_max_kernel(scratch.samples, line, reference.count, bound * bound)


@njit(cache=True)
def _clip_particle(x, n, limits):
    """Clip particle ``x`` (3(n-1),) to the ``limits`` in place (lengths, then bending)."""
    length_min, length_max, theta_max = limits
    k = n - 1
    for i in range(k):
        x[i] = min(max(x[i], length_min[i]), length_max[i])
        kx, ky = x[k + i], x[2 * k + i]
        theta = np.sqrt(kx * kx + ky * ky)
        if theta > theta_max[i]:
            x[k + i] = kx * theta_max[i] / theta
            x[2 * k + i] = ky * theta_max[i] / theta


@njit(cache=True)
def pso_step_kernel(swarm, coefficients, limits, reference, previous, target, m, history,
                    best_config):  # fmt: skip
    """One PSO step; returns the best score (``d_k^2``, or above 1e12 if nothing is feasible).

    Args:
        swarm: The :class:`Swarm` (its particles and velocities are updated in place).
        coefficients: The :class:`SwarmCoefficients`.
        limits: The robot's :class:`~contiplan.kinematics.limits.Limits`.
        reference: ``Gamma_k`` (:class:`~contiplan.planners.objective.StepReference`).
        previous: The previous configuration (3n,).
        target: ``Q_k`` (3,).
        m: Backbone samples per segment.
        history: Out, best score after each iteration (iterations + 1,); entry 0 is the start.
        best_config: Out, the best configuration (3n,).
    """
    positions, velocities, random1, random2 = swarm
    inertia, c1, c2, velocity_max = coefficients
    n = previous.shape[0] // 3
    particles, dims = positions.shape
    iterations = random1.shape[0]
    scratch = ScoreScratch(np.empty(3 * n), np.empty((n * m, 3)), np.empty((3, 3)), np.empty(3))
    personal = positions.copy()
    personal_score = np.empty(particles)
    best_index = 0
    for p in range(particles):
        _clip_particle(positions[p], n, limits)
        personal[p] = positions[p]
        personal_score[p] = _score(positions[p], previous, target, limits, reference, m, np.inf,
                                   scratch)  # fmt: skip
        if personal_score[p] < personal_score[best_index]:
            best_index = p
    best = personal[best_index].copy()
    best_score = personal_score[best_index]
    history[0] = best_score
    for it in range(iterations):
        for p in range(particles):
            for d in range(dims):
                v = (inertia * velocities[p, d]
                     + c1 * random1[it, p, d] * (personal[p, d] - positions[p, d])
                     + c2 * random2[it, p, d] * (best[d] - positions[p, d]))  # fmt: skip
                v = min(max(v, -velocity_max[d]), velocity_max[d])
                velocities[p, d] = v
                positions[p, d] += v
            _clip_particle(positions[p], n, limits)
            # Only whether the particle beats its own best matters: stop scoring above it.
            bound = np.sqrt(personal_score[p]) if personal_score[p] < _INFEASIBLE else np.inf
            score = _score(positions[p], previous, target, limits, reference, m, bound, scratch)
            if score < personal_score[p]:
                personal_score[p] = score
                personal[p] = positions[p]
                if score < best_score:
                    best_score = score
                    best[:] = positions[p]
        history[it + 1] = best_score
    _particle_config(best, previous, n, best_config)
    project_tip_kernel(best_config, target, limits.length_min, limits.length_max,
                       limits.theta_max, scratch.rotation, scratch.origin)  # fmt: skip
    return best_score


def _check_real(value: object, name: str, *, positive: bool = False) -> float:
    try:
        number = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise PlannerError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(number) or number < 0 or (positive and number == 0):
        kind = "positive" if positive else "non-negative"
        raise PlannerError(f"{name} must be a finite {kind} number, got {value!r}")
    return number


@register
class PSO(Planner):
    """Particle swarm optimisation of ``d_k`` per step, tip held on ``Q_k`` by projection.

    Args:
        robot: The robot.
        particles: Swarm size (>= 1). Default 30.
        iterations: Swarm updates per step (>= 0; 0 keeps the best initial particle). Default 60.
        seed: Seed of the swarm's random numbers (the run is deterministic for a seed). Default 0.
        inertia: Inertia weight w (>= 0). Default 0.7298.
        c1: Cognitive coefficient (>= 0). Default 1.49618.
        c2: Social coefficient (>= 0). Default 1.49618.
        spread_mm: Std dev of the initial perturbation of lengths, mm (> 0). Default 1.
        spread_rad: Std dev of the initial perturbation of bending components, rad (> 0).
            Default 0.03.
        samples_per_segment: Backbone samples per segment for ``d_k`` (>= 2). Default 20.

    Attributes:
        history_: Best ``d_k`` (mm) after each iteration of the last step, shape (iterations+1,).
    """

    name = "pso"
    tip_tolerance_mm = 1e-6

    def __init__(
        self,
        robot: Robot,
        particles: int = DEFAULT_PARTICLES,
        iterations: int = DEFAULT_ITERATIONS,
        seed: int = 0,
        inertia: float = DEFAULT_INERTIA,
        c1: float = DEFAULT_C1,
        c2: float = DEFAULT_C2,
        spread_mm: float = DEFAULT_SPREAD_MM,
        spread_rad: float = DEFAULT_SPREAD_RAD,
        samples_per_segment: int = SAMPLES_PER_SEGMENT,
    ) -> None:
        self.particles = check_integer(particles, "particles", 1)
        self.iterations = check_integer(iterations, "iterations", 0)
        self.seed = check_integer(seed, "seed", 0, MAX_SEED)
        self.inertia = _check_real(inertia, "inertia")
        self.c1 = _check_real(c1, "c1")
        self.c2 = _check_real(c2, "c2")
        self.spread_mm = _check_real(spread_mm, "spread_mm", positive=True)
        self.spread_rad = _check_real(spread_rad, "spread_rad", positive=True)
        self.samples_per_segment = check_integer(samples_per_segment, "samples_per_segment", 2)
        # the random numbers of one step: 2 x iterations x particles x 3(n-1) floats
        random_bytes = 16 * self.iterations * self.particles * 3 * (robot.n - 1)
        if random_bytes > MAX_STEP_BYTES:
            raise PlannerError(
                f"particles x iterations = {self.particles * self.iterations} needs "
                f"{random_bytes / 2**30:.1f} GiB of random numbers per step, at most "
                f"{MAX_STEP_BYTES / 2**30:g} GiB"
            )
        self._length_min = robot.length_min
        self._length_max = robot.length_max
        self._theta_max = robot.theta_max
        dims = 3 * (robot.n - 1)
        self._spread = np.concatenate(
            [np.full(robot.n - 1, self.spread_mm), np.full(2 * (robot.n - 1), self.spread_rad)]
        )
        self._coefficients = SwarmCoefficients(self.inertia, self.c1, self.c2, 4.0 * self._spread)
        self._limits_record = Limits(self._length_min, self._length_max, self._theta_max)
        self._dims = dims
        self._work_r = np.empty((3, 3))
        self._work_o = np.empty(3)
        super().__init__(robot)

    @property
    def params(self) -> dict[str, Any]:
        return {
            "particles": self.particles,
            "iterations": self.iterations,
            "seed": self.seed,
            "inertia": self.inertia,
            "c1": self.c1,
            "c2": self.c2,
            "spread_mm": self.spread_mm,
            "spread_rad": self.spread_rad,
            "samples_per_segment": self.samples_per_segment,
        }

    def reset(self, config: np.ndarray | None = None) -> None:
        super().reset(config)
        self._rng = np.random.default_rng(self.seed)
        self._initial_backbone = initial_backbone(self.initial_config_, self.samples_per_segment)
        self.history_ = np.empty(0)

    def _step(self, target: np.ndarray) -> StepResult:
        self.track_points_.append(target)  # the objective is the deviation from the whole track
        n = self.robot.n
        previous = self.config_
        ref = step_reference(self._initial_backbone, self.track_points_)
        best_config = previous.copy()
        if n == 1:
            # Nothing to search: the single segment is the arc to Q_k.
            miss = project_tip_kernel(best_config, target, self._length_min, self._length_max,
                                      self._theta_max, self._work_r, self._work_o)  # fmt: skip
            self.history_ = np.empty(0)
        else:
            q = curvature_from_config(previous)
            keep = np.r_[0 : n - 1, n : 2 * n - 1, 2 * n : 3 * n - 1]
            rng = self._rng
            shape = (self.particles, self._dims)
            positions = q[keep] + rng.normal(0.0, 1.0, shape) * self._spread
            positions[0] = q[keep]
            velocities = rng.normal(0.0, 0.5, shape) * self._spread
            random1 = rng.random((self.iterations, *shape))
            random2 = rng.random((self.iterations, *shape))
            history = np.empty(self.iterations + 1)
            pso_step_kernel(
                Swarm(positions, velocities, random1, random2), self._coefficients,
                self._limits_record, ref, previous, target, self.samples_per_segment, history,
                best_config,
            )  # fmt: skip
            self.history_ = np.sqrt(np.where(history < _INFEASIBLE, history, np.inf))
            miss = float(np.linalg.norm(_tip(best_config) - target))
        if miss <= self.tip_tolerance_mm:
            return StepResult(best_config, float(miss), Outcome.OK, np.zeros(n, dtype=np.int64))
        return missed_step_result(self, best_config, miss)


def _tip(config: np.ndarray) -> np.ndarray:
    from contiplan.kinematics.pcc import joint_points

    return joint_points(config)[-1]
