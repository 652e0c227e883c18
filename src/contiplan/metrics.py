"""The tracking metric of head-following (paper Eqs. 10-12; docs/conventions.md#tracking-metric).

At step k the reference curve ``Gamma_k`` is the initial backbone followed by the polyline
``initial tip -> Q_1 -> ... -> Q_k``: the track the head has laid. The deviation ``d_k`` is the
largest distance from a backbone sample to ``Gamma_k``; ``Error_path = max_k d_k``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from contiplan.kinematics.pcc import backbone_kernel, backbone_points, joint_points
from contiplan.paths.polyline import max_distance_kernel

SAMPLES_PER_SEGMENT = 20


@njit(cache=True)
def run_deviations_kernel(configs, track, initial_count, samples_per_segment, out):
    """Deviation of every step: ``configs`` (k+1, 3n), track vertices (initial_count + k, 3)."""
    n = configs.shape[1] // 3
    samples = np.empty((n * samples_per_segment, 3))
    for k in range(1, configs.shape[0]):
        backbone_kernel(configs[k], samples_per_segment, samples)
        out[k - 1] = max_distance_kernel(samples, track, initial_count + k)


def reference_track(
    initial_config: np.ndarray,
    path_points: np.ndarray,
    samples_per_segment: int = SAMPLES_PER_SEGMENT,
) -> tuple[np.ndarray, int]:
    """Vertices of ``Gamma_p``: the initial backbone (r0, 3) then ``Q_1..Q_p``.

    Returns:
        ``(vertices, r0)``: shape (r0 + p, 3); ``Gamma_k`` is ``vertices[: r0 + k]``.
    """
    initial = backbone_points(initial_config, samples_per_segment)
    # Consecutive duplicates (shared joint points) are harmless zero-length edges.
    return np.vstack([initial, np.asarray(path_points, dtype=float)]), len(initial)


def deviations(
    configs: np.ndarray,
    path_points: np.ndarray,
    samples_per_segment: int = SAMPLES_PER_SEGMENT,
) -> np.ndarray:
    """Per-step deviation ``d_k`` (k,), mm.

    Args:
        configs: Row 0 the initial configuration, row k the configuration after ``Q_k``;
            shape (k+1, 3n).
        path_points: ``Q_1..Q_p`` (p, 3) with p >= k, mm.
        samples_per_segment: Backbone samples per segment (both ends included).
    """
    configs = np.ascontiguousarray(configs, dtype=float)
    track, initial_count = reference_track(configs[0], path_points, samples_per_segment)
    out = np.empty(len(configs) - 1)
    run_deviations_kernel(configs, track, initial_count, samples_per_segment, out)
    return out


def step_deviation(
    config: np.ndarray,
    initial_config: np.ndarray,
    track_points: np.ndarray,
    samples_per_segment: int = SAMPLES_PER_SEGMENT,
) -> float:
    """Deviation ``d_k`` (mm) of one configuration (3n,) from ``Gamma_k`` given ``Q_1..Q_k``."""
    track, _ = reference_track(initial_config, track_points, samples_per_segment)
    samples = backbone_points(config, samples_per_segment)
    return float(max_distance_kernel(samples, track, len(track)))


def tip_errors(configs: np.ndarray, path_points: np.ndarray) -> np.ndarray:
    """Tip error ``|P_n - Q_k|`` (k,), mm, for configs (k+1, 3n) (row 0 is skipped)."""
    configs = np.asarray(configs, dtype=float)
    tips = np.array([joint_points(c)[-1] for c in configs[1:]]).reshape(-1, 3)
    return np.linalg.norm(tips - np.asarray(path_points, dtype=float)[: len(tips)], axis=1)


def timing_summary(step_times_s: np.ndarray) -> dict[str, float]:
    """Median, 99th percentile and maximum of single-step times, s."""
    times = np.asarray(step_times_s, dtype=float)
    if times.size == 0:
        return {"median": float("nan"), "p99": float("nan"), "max": float("nan")}
    return {
        "median": float(np.median(times)),
        "p99": float(np.percentile(times, 99)),
        "max": float(times.max()),
    }
