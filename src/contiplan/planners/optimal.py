"""``optimal``: the offline reference planner (SPEC 4 and 7), per-step constrained minimisation.

At step k it solves

    minimise  d_k(C) = max_s dist(R_s(C), Gamma_k)
    subject to  P_n(C) = Q_k,  L_min <= L <= L_max,  theta <= theta_max,

with the backbone samples ``R_s`` of :mod:`contiplan.metrics` (20 a segment). The maximum is not
smooth, so it is solved in epigraph form over ``(q, t)``:

    minimise t  subject to  t - dist(R_s(q), Gamma_k)^2 >= 0  for every sample s,

(squared distances, so every constraint is smooth wherever the nearest edge of ``Gamma_k`` does
not switch), with SLSQP (scipy) and analytic gradients: the Jacobian of the samples in
curvature coordinates ``q = [L.., theta cos phi.., theta sin phi..]``
(:mod:`contiplan.kinematics.curvature`, smooth through straight segments, where phi is
undefined) times the residual to the nearest point. Each step starts from the previous
configuration, from it with the last segment refitted to ``Q_k``, and from ``starts - 2``
random perturbations of it (seeded), and keeps the best answer that meets the tip constraint.
A few Newton steps on the tip constraint after SLSQP put the tip on ``Q_k`` to round-off.

This is slow (milliseconds a step) and is the yardstick the real-time planners are measured
against. Subclasses add inequality constraints through :meth:`Optimal._extra_constraints`.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from scipy.optimize import minimize

from contiplan.kinematics.curvature import (
    backbone_jacobian_kernel,
    config_from_curvature,
    curvature_from_config,
)
from contiplan.kinematics.robot import Robot
from contiplan.metrics import SAMPLES_PER_SEGMENT
from contiplan.paths.polyline import nearest_points_chunked_kernel
from contiplan.planners.base import Planner, StepResult
from contiplan.planners.objective import (
    BEND_LEVER_MM,
    StepReference,
    initial_backbone,
    project_tip_kernel,
    step_reference,
)
from contiplan.planners.options import check_integer
from contiplan.planners.registry import register

DEFAULT_STARTS = 4
DEFAULT_MAX_ITERATIONS = 100

# Random starts: the previous configuration moved by this much (std dev), then projected onto
# the tip constraint. Lengths in mm, bending components in rad.
_PERTURB_LENGTH_MM = 3.0
_PERTURB_BEND_RAD = 0.08

# An extra constraint counts as met down to this value (its own units, e.g. mm or mm^2).
_CONSTRAINT_SLACK = 1e-6

# A sample's constraint function maps (samples (S, 3), jacobian (S, 3, 3n)) to
# (values (c,), jacobian (c, 3n)); values >= 0 are feasible.
SampleConstraint = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]


class _StepProblem:
    """The epigraph problem of one step in scaled variables ``z = [q / scale, t]``.

    Every function of ``z`` is served from one cached evaluation of samples, Jacobian, squared
    distances and residuals, since SLSQP asks for objective, constraints and their gradients
    separately at the same point.
    """

    def __init__(
        self,
        planner: Optimal,
        reference: StepReference,
        target: np.ndarray,
    ) -> None:
        robot = planner.robot
        self.n = n = robot.n
        self.m = planner.samples_per_segment
        self.reference = reference
        self.target = target
        # SLSQP works on scaled variables: bending components as mm of body displacement.
        self.scale = np.concatenate([np.ones(n), np.full(2 * n, 1.0 / BEND_LEVER_MM)])
        samples = n * (self.m - 1)
        self.samples = np.empty((samples, 3))
        self.jacobian = np.empty((samples, 3, 3 * n))
        self.dist2 = np.empty(samples)
        self.residuals = np.empty((samples, 3))
        self._key: bytes | None = None
        self.theta_max2 = robot.theta_max**2
        self.extra = planner._extra_constraints()

    def evaluate(self, z: np.ndarray) -> None:
        key = z[:-1].tobytes()
        if key == self._key:
            return
        q = np.ascontiguousarray(z[:-1] * self.scale)
        backbone_jacobian_kernel(q, self.m, self.samples, self.jacobian)
        ref = self.reference
        nearest_points_chunked_kernel(self.samples, ref.line, ref.count, self.dist2, self.residuals)
        self._key = key

    # --- functions of z for SLSQP -------------------------------------------------------------
    def objective(self, z: np.ndarray) -> float:
        return float(z[-1])

    def objective_gradient(self, z: np.ndarray) -> np.ndarray:
        grad = np.zeros_like(z)
        grad[-1] = 1.0
        return grad

    def deviation(self, z: np.ndarray) -> np.ndarray:
        self.evaluate(z)
        return z[-1] - self.dist2

    def deviation_jacobian(self, z: np.ndarray) -> np.ndarray:
        self.evaluate(z)
        # d dist^2 / dq = 2 r^T dR/dq (the nearest point's own motion is orthogonal to r).
        grad_q = 2.0 * np.einsum("sr,srj->sj", self.residuals, self.jacobian)
        out = np.empty((len(self.dist2), len(z)))
        out[:, :-1] = -grad_q * self.scale
        out[:, -1] = 1.0
        return out

    def tip(self, z: np.ndarray) -> np.ndarray:
        self.evaluate(z)
        return self.samples[-1] - self.target

    def tip_jacobian(self, z: np.ndarray) -> np.ndarray:
        self.evaluate(z)
        out = np.zeros((3, len(z)))
        out[:, :-1] = self.jacobian[-1] * self.scale
        return out

    def bending(self, z: np.ndarray) -> np.ndarray:
        q = z[:-1] * self.scale
        n = self.n
        return self.theta_max2 - q[n : 2 * n] ** 2 - q[2 * n :] ** 2

    def bending_jacobian(self, z: np.ndarray) -> np.ndarray:
        q = z[:-1] * self.scale
        n = self.n
        out = np.zeros((n, len(z)))
        rows = np.arange(n)
        out[rows, n + rows] = -2.0 * q[n : 2 * n] * self.scale[n : 2 * n]
        out[rows, 2 * n + rows] = -2.0 * q[2 * n :] * self.scale[2 * n :]
        return out

    def feasible(self, q: np.ndarray) -> bool:
        """Whether ``q`` (3n,) meets the bending limits and the extra constraints; evaluates q."""
        z = np.append(q / self.scale, 0.0)
        if np.any(self.bending(z) < -1e-9 * self.theta_max2):
            return False
        self.evaluate(z)
        return all(
            np.all(np.asarray(c(self.samples, self.jacobian)[0]) >= -_CONSTRAINT_SLACK)
            for c in self.extra
        )

    def extra_function(self, constraint: SampleConstraint) -> tuple[Callable, Callable]:
        def values(z: np.ndarray) -> np.ndarray:
            self.evaluate(z)
            return np.asarray(constraint(self.samples, self.jacobian)[0], dtype=float)

        def jacobian(z: np.ndarray) -> np.ndarray:
            self.evaluate(z)
            jac_q = np.atleast_2d(constraint(self.samples, self.jacobian)[1])
            out = np.zeros((jac_q.shape[0], len(z)))
            out[:, :-1] = jac_q * self.scale
            return out

        return values, jacobian

    def constraints(self) -> list[dict[str, Any]]:
        cons = [
            {"type": "eq", "fun": self.tip, "jac": self.tip_jacobian},
            {"type": "ineq", "fun": self.deviation, "jac": self.deviation_jacobian},
            {"type": "ineq", "fun": self.bending, "jac": self.bending_jacobian},
        ]
        for constraint in self.extra:
            values, jacobian = self.extra_function(constraint)
            cons.append({"type": "ineq", "fun": values, "jac": jacobian})
        return cons


@register
class Optimal(Planner):
    """Offline reference: per-step multi-start SLSQP minimisation of ``d_k``, tip on ``Q_k``.

    Args:
        robot: The robot.
        starts: Starts per step (>= 1): the previous configuration, then (from 2) the previous
            one with its last segment refitted to ``Q_k``, then random perturbations of it.
            Default 4.
        seed: Seed of the perturbations (the run is deterministic for a seed). Default 0.
        max_iterations: SLSQP iterations per start (>= 1). Default 100.
        samples_per_segment: Backbone samples per segment for ``d_k`` (>= 2). Default 20, as in
            :mod:`contiplan.metrics`.
        scene: Obstacles (:class:`contiplan.obstacles.Scene`); when given, every backbone
            sample must keep clearance >= 0 (no contact; not ``safe_distance``, so that a run
            that fails it shows that no collision-free head-following motion was found).
    """

    name = "optimal"
    tip_tolerance_mm = 1e-6

    def __init__(
        self,
        robot: Robot,
        starts: int = DEFAULT_STARTS,
        seed: int = 0,
        max_iterations: int = DEFAULT_MAX_ITERATIONS,
        samples_per_segment: int = SAMPLES_PER_SEGMENT,
        scene: object = None,
    ) -> None:
        self.starts = check_integer(starts, "starts", 1)
        self.seed = check_integer(seed, "seed", 0)
        self.max_iterations = check_integer(max_iterations, "max_iterations", 1)
        self.samples_per_segment = check_integer(samples_per_segment, "samples_per_segment", 2)
        self._work_r = np.empty((3, 3))
        self._work_o = np.empty(3)
        self.scene = scene
        self._clearance: tuple[SampleConstraint, ...] = ()
        if scene is not None:
            from contiplan.obstacles.constraints import clearance_constraint
            from contiplan.obstacles.loading import check_scene

            self.scene = scene = check_scene(scene)
            self._clearance = (clearance_constraint(scene, robot, self.samples_per_segment),)
        super().__init__(robot)

    @property
    def params(self) -> dict[str, Any]:
        return {
            "starts": self.starts,
            "seed": self.seed,
            "max_iterations": self.max_iterations,
            "samples_per_segment": self.samples_per_segment,
            **({} if self.scene is None else {"scene": self.scene.name}),
        }

    def reset(self, config: np.ndarray | None = None) -> None:
        super().reset(config)
        self._rng = np.random.default_rng(self.seed)
        self._initial_backbone = initial_backbone(self.initial_config_, self.samples_per_segment)

    def _extra_constraints(self) -> Sequence[SampleConstraint]:
        """Further inequality constraints of the step problem (none here).

        Each is a function of the backbone samples (S, 3), S = n (m-1) (per segment the samples
        at arc fractions j/(m-1), j = 1..m-1; sample s lies on segment ``s // (m-1)``), and of
        their Jacobian (S, 3, 3n) with respect to the optimiser's coordinates; it returns
        ``(values (c,), jacobian (c, 3n))``, feasible where ``values >= 0``. Use the chain rule
        ``d value / d q = d value / d sample . jacobian[s]``.
        """
        return self._clearance

    # --- one step ---------------------------------------------------------------------------
    def _starts(self, target: np.ndarray) -> list[np.ndarray]:
        robot = self.robot
        previous = self.config_
        starts = [previous.copy()]
        if self.starts >= 2:
            projected = previous.copy()
            self._project(projected, target)
            starts.append(projected)
        n = robot.n
        for _ in range(self.starts - 2):
            q = curvature_from_config(previous)
            q[:n] += self._rng.normal(0.0, _PERTURB_LENGTH_MM, n)
            q[n:] += self._rng.normal(0.0, _PERTURB_BEND_RAD, 2 * n)
            config = config_from_curvature(q, previous)
            config[:n] = np.clip(config[:n], robot.length_min, robot.length_max)
            config[2 * n :] = np.minimum(config[2 * n :], robot.theta_max)
            self._project(config, target)
            starts.append(config)
        return starts

    def _project(self, config: np.ndarray, target: np.ndarray) -> float:
        robot = self.robot
        return project_tip_kernel(config, target, robot.length_min, robot.length_max,
                                  robot.theta_max, self._work_r, self._work_o)  # fmt: skip

    def _solve(self, problem: _StepProblem, start: np.ndarray) -> np.ndarray:
        """One SLSQP run from ``start`` (3n, paper coordinates); returns q (3n,)."""
        robot = self.robot
        n = robot.n
        q0 = curvature_from_config(start)
        z0 = np.append(q0 / problem.scale, 0.0)
        problem.evaluate(z0)
        z0[-1] = float(problem.dist2.max())
        lower = np.concatenate([robot.length_min, np.full(2 * n, -np.inf), [0.0]])
        upper = np.concatenate([robot.length_max, np.full(2 * n, np.inf), [np.inf]])
        bounds = list(zip(lower, upper, strict=True))
        with warnings.catch_warnings():
            # SLSQP warns when a start lies outside the bounds by round-off; it clips it.
            warnings.simplefilter("ignore", RuntimeWarning)
            solution = minimize(
                problem.objective,
                z0,
                jac=problem.objective_gradient,
                method="SLSQP",
                bounds=bounds,
                constraints=problem.constraints(),
                options={"maxiter": self.max_iterations, "ftol": 1e-8},
            )
        return np.asarray(solution.x[:-1] * problem.scale)

    def _polish_tip(self, problem: _StepProblem, q: np.ndarray) -> tuple[np.ndarray, float]:
        """Newton steps (minimum norm, lengths kept in bounds) putting the tip on ``Q_k``."""
        robot = self.robot
        n = robot.n
        q = q.copy()
        q[:n] = np.clip(q[:n], robot.length_min, robot.length_max)
        z = np.append(q / problem.scale, 0.0)
        error = math.inf
        for _ in range(8):
            residual = problem.tip(z)
            error = float(np.linalg.norm(residual))
            if error < 1e-10:
                break
            jac = problem.jacobian[-1].copy()
            # Lengths at a bound stay there; the others and the bending components move.
            free = np.ones(3 * n, dtype=bool)
            free[:n] = (q[:n] > robot.length_min + 1e-12) & (q[:n] < robot.length_max - 1e-12)
            delta = np.zeros(3 * n)
            delta[free] = -np.linalg.lstsq(jac[:, free], residual, rcond=None)[0]
            q = q + delta
            q[:n] = np.clip(q[:n], robot.length_min, robot.length_max)
            z = np.append(q / problem.scale, 0.0)
        problem.tip(z)
        error = float(np.linalg.norm(problem.samples[-1] - problem.target))
        return q, error

    def _step(self, target: np.ndarray) -> StepResult:
        robot = self.robot
        n = robot.n
        reference = step_reference(self._initial_backbone, self.track_points_)
        problem = _StepProblem(self, reference, target)
        candidates: list[tuple[np.ndarray, bool]] = []
        for start in self._starts(target):
            # A start is itself a candidate, so a step is never worse than its feasible starts.
            candidates.append((curvature_from_config(start), False))
            candidates.append((self._solve(problem, start), True))
        best = (math.inf, math.inf, candidates[0][0])
        for q, polish in candidates:
            if polish:
                q, tip_error = self._polish_tip(problem, q)
            else:
                problem.evaluate(np.append(q / problem.scale, 0.0))
                tip_error = float(np.linalg.norm(problem.samples[-1] - target))
            feasible = tip_error <= self.tip_tolerance_mm and problem.feasible(q)
            deviation = float(np.sqrt(problem.dist2.max()))
            # Feasible answers first, then the lowest deviation (or tip error when none is).
            score = (0.0, deviation) if feasible else (1.0, tip_error)
            if score < best[:2]:
                best = (*score, q)
        config = config_from_curvature(best[2], self.config_)
        config[2 * n :] = np.minimum(config[2 * n :], robot.theta_max)
        tip_error = float(np.linalg.norm(_tip(config) - target))
        limit = "" if best[0] == 0.0 else "no start met the tip constraint (point out of reach?)"
        return StepResult(config, tip_error, limit)


def _tip(config: np.ndarray) -> np.ndarray:
    from contiplan.kinematics.pcc import joint_points

    return joint_points(config)[-1]
