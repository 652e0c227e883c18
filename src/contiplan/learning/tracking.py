"""Whole PAHF runs with their tracking error in one compiled call (the dataset's inner loop).

:func:`path_error` runs PAHF along a path for one IV and returns ``Error_path`` (Eq. 11), the
same number as ``PAHF(robot, iv).track(path).error_mm``, but without building a result: the
deviation is folded into the run and only its running maximum ``w`` is kept. That allows exact
shortcuts, none of which changes a bit of the result (it is the largest of the squared distances
that exceed ``w``, each computed exactly as :mod:`contiplan.metrics` does):

- a backbone sample nearer than ``w`` to some edge of ``Gamma_k`` cannot raise the maximum, so
  its search stops at that edge (:func:`contiplan.paths.polyline.nearest_within_kernel`: the
  previous sample's edge first, then chunks whose bounding sphere is near enough);
- the body is a curve parametrised by arc length, so two samples ``a`` mm apart along it are at
  most ``a`` mm apart in space: a sample at distance ``d < w`` of ``Gamma_k`` proves that every
  sample within ``w - d`` of it along the body is nearer than ``w`` too, and those samples are
  never computed (less a margin of :data:`COVER_MARGIN_MM`, far above the round-off of the
  positions, so a skipped sample is one the exact metric would not count either);
- PAHF's step leaves the frames at the joints, which are the ones the backbone is built from.

A run whose tip misses a path point (a length or bending limit) has infinite error.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from contiplan.kinematics.pcc import arc_coefficients_kernel, forward_kinematics_kernel
from contiplan.kinematics.robot import Robot
from contiplan.metrics import SAMPLES_PER_SEGMENT, reference_track
from contiplan.paths.path import Path
from contiplan.paths.polyline import (
    Polyline,
    edge_table,
    edge_window_kernel,
    nearest_in_chunks_kernel,
    polyline,
    window_nearest_kernel,
)
from contiplan.planners.base import Planner
from contiplan.planners.pahf import check_iv, pahf_step_kernel

TIP_TOLERANCE_MM = Planner.tip_tolerance_mm

# A sample is skipped only when the bound leaves this much room (mm): positions are exact to
# ~1e-12 mm on bodies of a few hundred mm, so the exact metric would not count it either.
COVER_MARGIN_MM = 1e-9


class PathTrack(NamedTuple):
    """A path and the track ``Gamma_p`` its runs are measured against.

    Attributes:
        points: ``Q_1..Q_p`` (p, 3), mm.
        line: ``Gamma_p`` with its chunk spheres; ``Gamma_k`` is its first
            ``initial_count + k`` vertices.
        edges: Its :func:`contiplan.paths.polyline.edge_table` (for the cheap bounds).
        initial_count: Vertices of the initial backbone part.
    """

    points: np.ndarray
    line: Polyline
    edges: np.ndarray
    initial_count: int


class Limits(NamedTuple):
    """Segment limits (n,) each: ``length_min``, ``length_max`` (mm), ``theta_max`` (rad)."""

    length_min: np.ndarray
    length_max: np.ndarray
    theta_max: np.ndarray


class RunState(NamedTuple):
    """Work arrays of one run (n segments, m samples a segment): PAHF's state, the metric's."""

    config: np.ndarray  # (3n,)
    joints: np.ndarray  # (n + 1, 3)
    frames: np.ndarray  # (n + 1, 3, 3)
    targets: np.ndarray  # (n + 1, 3)
    limit_flags: np.ndarray  # (n,) int64
    candidates: np.ndarray  # (n m, 4): samples [x, y, z, upper bound of dist^2] the bound
    # leaves above the running maximum
    candidate_edges: np.ndarray  # (n m,) int64: the edges of those bounds


@njit(cache=True)
def body_running_max_kernel(state, m, track, count, worst2):
    """``max(worst2, d^2)``, ``d`` the deviation (mm) of the body in ``state`` from ``Gamma_k``.

    ``Gamma_k`` is ``line.vertices[:count]``; the body is sampled as
    :func:`contiplan.kinematics.pcc.backbone_kernel` does (``m`` samples a segment, the same
    arithmetic on the frames PAHF left in ``state``), skipping the samples the arc-length bound
    settles (module docstring). The base sample lies on ``Gamma_k`` and is skipped too.
    """
    config, joints, frames = state.config, state.joints, state.frames
    candidates, candidate_edges = state.candidates, state.candidate_edges
    line = track.line
    n = config.shape[0] // 3
    worst = np.sqrt(worst2)
    reach = worst - COVER_MARGIN_MM  # arc length (mm) up to which samples are settled
    arc0 = 0.0  # arc length at the segment's base, mm
    edge = 0  # the nearest edge of the last sample bounded
    found = 0
    for i in range(n):
        length, phi, theta = config[i], config[n + i], config[2 * n + i]
        cp, sp = np.cos(phi), np.sin(phi)
        origin, rotation = joints[i], frames[i]
        # Cheap positions by angle addition (1 - cos and sin of j alpha), for the bound only.
        alpha = theta / (m - 1)
        radius = length / theta if theta > 0.0 else 0.0
        half = np.sin(0.5 * alpha)
        v1, s1 = 2.0 * half * half, np.sin(alpha)
        vj, sj = 0.0, 0.0
        for j in range(1, m):
            vj, sj = vj + v1 - vj * v1 + sj * s1, sj + s1 - sj * v1 - vj * s1
            u = j / (m - 1)
            arc = arc0 + length * u
            if arc <= reach:
                continue
            if theta > 0.0:
                lx, ly, lz = radius * cp * vj, radius * sp * vj, radius * sj
                px = origin[0] + rotation[0, 0] * lx + rotation[0, 1] * ly + rotation[0, 2] * lz
                py = origin[1] + rotation[1, 0] * lx + rotation[1, 1] * ly + rotation[1, 2] * lz
                pz = origin[2] + rotation[2, 0] * lx + rotation[2, 1] * ly + rotation[2, 2] * lz
                rough2, edge = edge_window_kernel(px, py, pz, track.edges, count, edge)
                slack = worst - np.sqrt(rough2) - COVER_MARGIN_MM
                if slack >= 0.0:
                    reach = arc + slack
                    continue
            # the sample exactly, as segment_local_kernel and backbone_kernel compute it
            length_u, theta_u = length * u, theta * u
            sinc, cosc = arc_coefficients_kernel(theta_u)
            lx, ly, lz = length_u * cp * cosc, length_u * sp * cosc, length_u * sinc
            px = origin[0] + rotation[0, 0] * lx + rotation[0, 1] * ly + rotation[0, 2] * lz
            py = origin[1] + rotation[1, 0] * lx + rotation[1, 1] * ly + rotation[1, 2] * lz
            pz = origin[2] + rotation[2, 0] * lx + rotation[2, 1] * ly + rotation[2, 2] * lz
            upper, edge = window_nearest_kernel(px, py, pz, line.vertices, count, edge)
            if upper <= worst2:
                reach = arc + worst - np.sqrt(upper) - COVER_MARGIN_MM
            else:
                candidates[found, 0], candidates[found, 1], candidates[found, 2] = px, py, pz
                candidates[found, 3] = upper
                candidate_edges[found] = edge
                found += 1
        arc0 += length
    # The candidates exactly, largest bound first, until no bound exceeds the maximum.
    for _ in range(found):
        top = 0
        for c in range(1, found):
            if candidates[c, 3] > candidates[top, 3]:
                top = c
        upper = candidates[top, 3]
        if upper <= worst2:
            break
        candidates[top, 3] = -1.0
        exact = nearest_in_chunks_kernel(candidates[top, 0], candidates[top, 1],
                                         candidates[top, 2], line, count, upper,
                                         candidate_edges[top], worst2)[0]  # fmt: skip
        worst2 = max(worst2, exact)
    return worst2


@njit(cache=True)
def path_error_kernel(track, initial_config, limits, iv, m, tip_tolerance, state):
    """``Error_path`` (mm) of one PAHF run with ``iv`` (3,) along ``track``; inf on a miss."""
    config, joints, frames = state.config, state.joints, state.frames
    config[:] = initial_config
    forward_kinematics_kernel(config, joints, frames)
    worst2 = 0.0
    for k in range(track.points.shape[0]):
        tip_error = pahf_step_kernel(
            joints, frames, config, track.points[k], iv[0], iv[1], iv[2], limits.length_min,
            limits.length_max, limits.theta_max, state.targets, state.limit_flags,
        )  # fmt: skip
        if not tip_error <= tip_tolerance:
            return np.inf
        worst2 = body_running_max_kernel(state, m, track, track.initial_count + k + 1,
                                         worst2)  # fmt: skip
    return np.sqrt(worst2)


@njit(cache=True)
def grid_errors_kernel(track, initial_config, limits, ivs, m, tip_tolerance, out):
    """``Error_path`` of every IV row of ``ivs`` (g, 3) into ``out`` (g,)."""
    n = initial_config.shape[0] // 3
    state = RunState(np.empty(3 * n), np.empty((n + 1, 3)), np.empty((n + 1, 3, 3)),
                     np.empty((n + 1, 3)), np.zeros(n, dtype=np.int64), np.empty((n * m, 4)),
                     np.empty(n * m, dtype=np.int64))  # fmt: skip
    for g in range(ivs.shape[0]):
        out[g] = path_error_kernel(track, initial_config, limits, ivs[g], m, tip_tolerance, state)


def grid_errors(
    robot: Robot,
    path: Path,
    ivs: np.ndarray,
    samples_per_segment: int = SAMPLES_PER_SEGMENT,
) -> np.ndarray:
    """``Error_path`` (mm) of PAHF along ``path`` for every IV.

    Args:
        robot: The robot, starting from its initial configuration.
        path: The path.
        ivs: IV rows ``[k_L, theta_rot, theta_y]``, shape (g, 3).
        samples_per_segment: Backbone samples per segment for the metric.

    Returns:
        Errors, shape (g,), mm; inf where the run stopped at a limit.
    """
    ivs = np.ascontiguousarray(ivs, dtype=float).reshape(-1, 3)
    for row in ivs:
        check_iv(row)
    initial = robot.initial_config()
    points = np.ascontiguousarray(path.points, dtype=float)
    vertices, initial_count = reference_track(initial, points, samples_per_segment)
    track = PathTrack(points, polyline(vertices), edge_table(vertices), initial_count)
    limits = Limits(robot.length_min, robot.length_max, robot.theta_max)
    out = np.empty(len(ivs))
    grid_errors_kernel(track, initial, limits, ivs, samples_per_segment, TIP_TOLERANCE_MM, out)
    return out


def path_error(robot: Robot, path: Path, iv: object) -> float:
    """``Error_path`` (mm) of PAHF with ``iv`` along ``path``; inf if it stopped at a limit."""
    return float(grid_errors(robot, path, np.array([check_iv(iv)]))[0])
