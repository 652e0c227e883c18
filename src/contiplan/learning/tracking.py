"""Whole PAHF runs with their tracking error in one compiled call (the dataset's inner loop).

:func:`path_error` runs PAHF along a path for one IV and returns ``Error_path`` (Eq. 11), equal to
``PAHF(robot, iv).track(path).error_mm`` to round-off, without building a result: the run's states
are kept, and only once the tip has reached every path point (a run that misses one needs no
metric) are the steps measured, the last first, keeping only the running maximum ``w`` of the
deviation. The maximum does not depend on the order, and the deviation mostly grows along a run, so
the last steps give ``w`` near its final value at once and most samples of the others are settled
by the bounds below (on 8 dataset paths of sim3: a third of the cheap bounds and an eighth of the
exact nearest-edge searches of path order). That allows exact shortcuts, none of which changes a
bit of the result (it is the largest of the squared distances that exceed ``w``, each computed
exactly as :mod:`contiplan.metrics` does):

- a backbone sample nearer than ``w`` to some edge of ``Gamma_k`` cannot raise the maximum;
  bounds come from cheap positions (angle addition; the bending direction from the chord and
  series for the small sample angle, no trigonometry) and cheap edge tests (the edge at the
  sample's expected arc length along the track, else a few edges from the last one), accurate
  to ~1e-13 mm and trusted only with a margin of :data:`COVER_MARGIN_MM`;
- the body is a curve parametrised by arc length, so two samples ``a`` mm apart along it are at
  most ``a`` mm apart in space: a sample at distance ``d < w`` of ``Gamma_k`` proves that every
  sample within ``w - d`` (less the margin) of it along the body is nearer than ``w`` too, and
  those samples are never computed;
- the samples left are taken exactly (backbone_kernel's arithmetic, the exact edge test, the
  exact nearest edge by chunks), largest bound first, until no bound left exceeds the maximum;
- PAHF's step leaves the frames at the joints, which the backbone is built from (they equal
  forward kinematics of the configuration to round-off, ~1e-13 mm: docs/polyline.md).

The argument and the margins: docs/polyline.md.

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
    edge_at_arc_kernel,
    edge_table,
    edge_window_kernel,
    nearest_in_chunks_kernel,
    polyline,
    window_nearest_kernel,
)
from contiplan.planners.base import Planner
from contiplan.planners.pahf import check_iv, fit_tip_error_kernel, joint_targets_kernel

TIP_TOLERANCE_MM = Planner.tip_tolerance_mm

# A sample is skipped only when the bound leaves this much room (mm): positions are exact to
# ~1e-12 mm on bodies of a few hundred mm, so the exact metric would not count it either.
COVER_MARGIN_MM = 1e-9

# A segment with length * theta (mm rad) below this gets straight cheap positions, which are off
# by at most half of it (and its circle's radius could overflow).
STRAIGHT_MM = 1e-12

# Largest sample angle (rad) of the cheap positions' series: theta = pi on 20 samples.
_SERIES_ALPHA = np.pi / 19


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
    # Samples the cheap bound leaves unsettled, (n m,) each: squared distance bound (mm^2),
    # then segment, sample index and nearest edge found.
    candidate_bounds: np.ndarray
    candidate_samples: np.ndarray  # (n m, 3) int64
    # The run's states, step k in row k (p steps): taken by the metric after the run.
    config_history: np.ndarray  # (p, 3n)
    joint_history: np.ndarray  # (p, n + 1, 3)
    frame_history: np.ndarray  # (p, n + 1, 3, 3)


@njit(cache=True)
def _place_kernel(joints, frames, i, lx, ly, lz):
    """Point ``P_i + R_i l`` (mm) of the local offset ``l`` in segment ``i``'s base frame.

    The sum in backbone_kernel's order; scalars, not row views (a view costs reference counts).
    """
    px = joints[i, 0] + frames[i, 0, 0] * lx + frames[i, 0, 1] * ly + frames[i, 0, 2] * lz
    py = joints[i, 1] + frames[i, 1, 0] * lx + frames[i, 1, 1] * ly + frames[i, 1, 2] * lz
    pz = joints[i, 2] + frames[i, 2, 0] * lx + frames[i, 2, 1] * ly + frames[i, 2, 2] * lz
    return px, py, pz


@njit(cache=True)
def _sample_kernel(config, joints, frames, m, i, j, cp, sp):
    """Backbone sample ``j`` of segment ``i`` (mm), with backbone_kernel's arithmetic.

    ``cp``, ``sp`` are ``cos``, ``sin`` of the segment's phi.
    """
    n = config.shape[0] // 3
    u = j / (m - 1)
    length_u, theta_u = config[i] * u, config[2 * n + i] * u
    sinc, cosc = arc_coefficients_kernel(theta_u)
    return _place_kernel(joints, frames, i, length_u * cp * cosc, length_u * sp * cosc,
                         length_u * sinc)  # fmt: skip


@njit(cache=True)
def _small_angle_kernel(alpha):
    """``(1 - cos(alpha), sin(alpha))`` by Taylor series, for ``0 <= alpha <= _SERIES_ALPHA``.

    Six terms each: the first term left out is below 1e-19 of the value there, far below the
    rounding of the sum (a bound's accuracy, not an exact value: docs/polyline.md).
    """
    a2 = alpha * alpha
    cosine = 0.5 * a2 * (1.0 - a2 / 12.0 * (1.0 - a2 / 30.0 * (1.0 - a2 / 56.0 * (
        1.0 - a2 / 90.0 * (1.0 - a2 / 132.0)))))  # fmt: skip
    sine = alpha * (1.0 - a2 / 6.0 * (1.0 - a2 / 20.0 * (1.0 - a2 / 42.0 * (
        1.0 - a2 / 72.0 * (1.0 - a2 / 110.0)))))  # fmt: skip
    return cosine, sine


@njit(cache=True)
def segment_axes_kernel(config, joints, frames, i, m):
    """Axes of segment ``i``'s circle for the cheap positions ``P_i + (1 - cos j alpha) a +
    sin(j alpha) b`` of its samples ``j`` (``alpha = theta / (m - 1)``, mm).

    ``a`` is the radius times the bending direction ``R_i (cos phi, sin phi, 0)``, ``b`` the
    radius times ``R_i z``. Up to ``theta = pi`` the direction is the chord ``P_{i+1} - P_i``
    less its part along ``R_i z`` (beyond, or for a chord of zero, from ``phi``'s cosine and
    sine); up to ``alpha = pi / 19`` (20 samples, ``theta <= pi``) ``1 - cos alpha`` and
    ``sin alpha`` are series: no trigonometry on the dataset's runs (docs/polyline.md bounds the
    error). Only for ``length * theta > STRAIGHT_MM`` (the others are placed straight).

    Returns:
        ``(ax, ay, az, bx, by, bz, v1, s1)``: ``a``, ``b`` (mm) and ``1 - cos alpha``,
        ``sin alpha``.
    """
    n = config.shape[0] // 3
    length, theta = config[i], config[2 * n + i]
    radius = length / theta
    alpha = theta / (m - 1)
    if alpha <= _SERIES_ALPHA:
        v1, s1 = _small_angle_kernel(alpha)
    else:
        half = np.sin(0.5 * alpha)
        v1, s1 = 2.0 * half * half, np.sin(alpha)
    zx, zy, zz = frames[i, 0, 2], frames[i, 1, 2], frames[i, 2, 2]
    bx, by, bz = radius * zx, radius * zy, radius * zz
    ux, uy, uz = 0.0, 0.0, 0.0
    if theta <= np.pi:
        cx = joints[i + 1, 0] - joints[i, 0]
        cy = joints[i + 1, 1] - joints[i, 1]
        cz = joints[i + 1, 2] - joints[i, 2]
        along = cx * zx + cy * zy + cz * zz
        ux, uy, uz = cx - along * zx, cy - along * zy, cz - along * zz
    norm2 = ux * ux + uy * uy + uz * uz
    if norm2 > 0.0:
        scale = radius / np.sqrt(norm2)
        return scale * ux, scale * uy, scale * uz, bx, by, bz, v1, s1
    cp, sp = np.cos(config[n + i]), np.sin(config[n + i])
    ax = radius * (frames[i, 0, 0] * cp + frames[i, 0, 1] * sp)
    ay = radius * (frames[i, 1, 0] * cp + frames[i, 1, 1] * sp)
    az = radius * (frames[i, 2, 0] * cp + frames[i, 2, 1] * sp)
    return ax, ay, az, bx, by, bz, v1, s1


# inlined into its one caller, once a step: a call passes ~20 arrays in its records
@njit(cache=True, inline="always")
def body_running_max_kernel(state, k, m, track, count, worst2):
    """``max(worst2, d^2)``, ``d`` the deviation (mm) of the body of step ``k`` from ``Gamma_k``.

    ``Gamma_k`` is ``track.line.vertices[:count]``; the body is sampled as
    :func:`contiplan.kinematics.pcc.backbone_kernel` does (``m`` samples a segment, the same
    arithmetic on the frames PAHF left in ``state``'s history row ``k``). A first pass bounds
    the samples with cheap positions and edge tests and skips those the arc-length bound
    settles (module docstring; the base sample lies on ``Gamma_k``); the others are then taken
    exactly, largest bound first, until no bound left exceeds the maximum.
    """
    config, joints, frames = state.config_history[k], state.joint_history[k], state.frame_history[k]
    bounds, samples = state.candidate_bounds, state.candidate_samples
    line, edges = track.line, track.edges
    n = config.shape[0] // 3
    worst = np.sqrt(worst2)
    cover = worst - COVER_MARGIN_MM  # a sample whose bound is below this is settled, mm
    cover2 = cover * cover if cover > 0.0 else -1.0
    reach = cover  # arc length (mm) up to which samples are settled
    arc0 = 0.0  # arc length at the segment's base, mm
    edge = 0  # the nearest edge of the last sample bounded
    shift = 0.0  # track arc length of its foot less its body arc length, mm
    found = 0
    for i in range(n):
        length, theta = config[i], config[2 * n + i]
        if arc0 + length <= reach:  # the whole segment is settled
            arc0 += length
            continue
        spacing = length / (m - 1)  # arc length between samples, mm
        per_mm = (m - 1) / length if length > 0.0 else 0.0  # samples a mm: no division a jump
        # Cheap positions by angle addition (1 - cos and sin of j alpha), for the bound only.
        ox, oy, oz = joints[i, 0], joints[i, 1], joints[i, 2]
        curved = length * theta > STRAIGHT_MM
        if curved:
            ax, ay, az, bx, by, bz, v1, s1 = segment_axes_kernel(config, joints, frames, i, m)
        else:  # unit axis for the straight positions; a, v1, s1 unused
            ax, ay, az, v1, s1 = 0.0, 0.0, 0.0, 0.0, 0.0
            bx, by, bz = frames[i, 0, 2], frames[i, 1, 2], frames[i, 2, 2]
        vj, sj = 0.0, 0.0
        # A settled sample nearer than this also settles the next one: worth its square root.
        skip = cover - spacing
        skip2 = skip * skip if skip > 0.0 else -1.0
        done = 0  # the sample (vj, sj) belong to
        j = 0
        while j < m - 1:
            j += 1
            arc_j = spacing * j
            arc = arc0 + arc_j
            if arc <= reach:
                # straight to the first sample past reach (arc lengths are for bounds only)
                j = max(j, min(m - 1, int((reach - arc0) * per_mm)))
                continue
            if curved:
                while done < j:
                    vj, sj = vj + v1 - vj * v1 + sj * s1, sj + s1 - sj * v1 - vj * s1
                    done += 1
                px, py, pz = ox + vj * ax + sj * bx, oy + vj * ay + sj * by, oz + vj * az + sj * bz
            else:  # straight along R_i z
                px, py, pz = ox + arc_j * bx, oy + arc_j * by, oz + arc_j * bz
            # The body lies along the track: its foot is about as far along as the last one's.
            rough2, edge, foot = edge_at_arc_kernel(px, py, pz, edges, count, edge,
                                                    arc + shift)  # fmt: skip
            if rough2 <= cover2:
                shift = foot - arc
            else:
                rough2, edge = edge_window_kernel(px, py, pz, edges, count, edge - 1)
                if not rough2 <= cover2:  # NaN too: taken exactly
                    bounds[found] = np.inf if np.isnan(rough2) else rough2
                    samples[found, 0], samples[found, 1], samples[found, 2] = i, j, edge
                    found += 1
                    continue
            if rough2 < skip2:  # past the samples this one settles, at once
                reach = arc + cover - np.sqrt(rough2)
                j = max(j, min(m - 1, int((reach - arc0) * per_mm)))
        arc0 += length
    # The unsettled samples exactly, largest bound first, until the bounds left are settled by
    # the maximum (with the margin: a cheap bound is exact only to round-off).
    for _ in range(found):
        top = 0
        for c in range(1, found):
            if bounds[c] > bounds[top]:
                top = c
        if np.sqrt(bounds[top]) <= worst - COVER_MARGIN_MM:
            break
        bounds[top] = -1.0
        i, j = samples[top, 0], samples[top, 1]
        cp, sp = np.cos(config[n + i]), np.sin(config[n + i])
        px, py, pz = _sample_kernel(config, joints, frames, m, i, j, cp, sp)
        upper, edge = window_nearest_kernel(px, py, pz, line.vertices, count, samples[top, 2])
        if upper > worst2:
            upper = nearest_in_chunks_kernel(px, py, pz, line, count, upper, edge, worst2)[0]
            if upper > worst2:
                worst2 = upper
                worst = np.sqrt(worst2)
    return worst2


@njit(cache=True)
def path_error_kernel(track, initial_config, limits, iv, m, tip_tolerance, state):
    """``Error_path`` (mm) of one PAHF run with ``iv`` (3,) along ``track``; inf on a miss."""
    config, joints, frames = state.config, state.joints, state.frames
    configs, joint_history, frame_history = (state.config_history, state.joint_history,
                                             state.frame_history)  # fmt: skip
    config[:] = initial_config
    forward_kinematics_kernel(config, joints, frames)
    points, targets, flags = track.points, state.targets, state.limit_flags
    length_min, length_max, theta_max = limits
    steps = points.shape[0]
    # the IV's cosines and sines once a run
    k_l, cos_rot, sin_rot = iv[0], np.cos(iv[1]), np.sin(iv[1])
    cos_y, sin_y = np.cos(iv[2]), np.sin(iv[2])
    for k in range(steps):
        target = points[k]
        joint_targets_kernel(joints, config, target, k_l, cos_rot, sin_rot, cos_y, sin_y, targets)
        tip_error = fit_tip_error_kernel(targets, length_min, length_max, theta_max, config,
                                         joints, frames, flags, target)  # fmt: skip
        if not tip_error <= tip_tolerance:
            return np.inf
        configs[k] = config
        joint_history[k] = joints
        frame_history[k] = frames
    # The maximum over the steps does not depend on their order; the deviation mostly grows
    # along a run, so the last steps first give a large maximum early, which settles most
    # samples of the other steps without an exact search.
    worst2 = 0.0
    for k in range(steps - 1, -1, -1):
        worst2 = body_running_max_kernel(state, k, m, track, track.initial_count + k + 1,
                                         worst2)  # fmt: skip
    return np.sqrt(worst2)


@njit(cache=True)
def grid_errors_kernel(track, initial_config, limits, ivs, m, tip_tolerance, out):
    """``Error_path`` of every IV row of ``ivs`` (g, 3) into ``out`` (g,)."""
    n = initial_config.shape[0] // 3
    p = track.points.shape[0]
    state = RunState(np.empty(3 * n), np.empty((n + 1, 3)), np.empty((n + 1, 3, 3)),
                     np.empty((n + 1, 3)), np.zeros(n, dtype=np.int64), np.empty(n * m),
                     np.empty((n * m, 3), dtype=np.int64), np.empty((p, 3 * n)),
                     np.empty((p, n + 1, 3)), np.empty((p, n + 1, 3, 3)))  # fmt: skip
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
    bad = ~np.isfinite(ivs).all(axis=1) | ~(ivs[:, 0] >= 0.0)
    if bad.any():  # check_iv raises the error of the first bad row (1119 calls cost ~5 ms)
        check_iv(ivs[int(np.argmax(bad))])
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
