"""Clearance bookkeeping of a tracking run: blocked paths and the result's clearance fields.

:func:`contiplan.planners.base.track` calls these when a run has a scene: before the run
(:func:`path_blockage`) and after the timed loop (:func:`clearance_report`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from contiplan.kinematics.robot import Robot
from contiplan.obstacles.adjustment import check_start_clearance
from contiplan.obstacles.clearance import CLEARANCE_SAMPLES, clearance_profile, point_distances
from contiplan.obstacles.loading import check_scene
from contiplan.obstacles.scene import Scene


def path_blockage(
    scene: Scene, robot: Robot, start_config: np.ndarray, path_points: np.ndarray
) -> tuple[int, str] | None:
    """Where a path runs into an obstacle, if it does.

    A path point is blocked when the tip's body there would touch an obstacle: its signed
    distance is below the last segment's radius.

    Args:
        scene: The obstacles.
        robot: The robot (the tip segment's radius).
        start_config: The configuration the run starts from (3n,).
        path_points: ``Q_1..Q_p`` (p, 3), mm.

    Returns:
        ``(k, status)`` with k the 0-based index of the first blocked point and the run's
        status text, or None when the whole path is clear.

    Raises:
        SceneError: An obstacle already touches the starting body (which holds the path's
            start, the initial tip).
    """
    scene = check_scene(scene)
    check_start_clearance(robot, start_config, scene)
    distance, _, index = point_distances(scene, path_points)
    clearance = distance - robot.radius[-1]
    blocked = np.flatnonzero(clearance < 0)
    if blocked.size == 0:
        return None
    k = int(blocked[0])
    point = ", ".join(f"{v:.1f}" for v in path_points[k])
    return k, (
        f"blocked: path point {k + 1} of {len(path_points)} at ({point}) mm is "
        f"{-clearance[k]:.3g} mm inside {scene.describe(int(index[k]))} "
        f"(tip radius {robot.radius[-1]:g} mm included)"
    )


def clearance_report(scene: Scene, planner: Any, configs: np.ndarray) -> dict[str, Any]:
    """The result fields of a run with a scene.

    Args:
        scene: The obstacles.
        planner: The planner after the run (its ``adjust_iterations_``, when it has one, gives
            the posture-adjustment log).
        configs: Row 0 the start, row k after ``Q_k``; shape (k+1, 3n).

    Returns:
        ``min_clearance_mm`` (over steps 1..k), ``clearance_mm`` (k,), ``adjusted_steps``
        (steps with at least one correction), ``adjust_iterations`` (k,), ``safe_distance_mm``,
        ``clearance_samples_per_segment`` and ``scene`` (the scene as a table).
    """
    scene = check_scene(scene)
    per_step = clearance_profile(planner.robot, configs[1:], scene, CLEARANCE_SAMPLES)
    iterations = list(getattr(planner, "adjust_iterations_", []))[: len(per_step)]
    return {
        "min_clearance_mm": float(per_step.min()) if per_step.size else float("nan"),
        "clearance_mm": per_step.tolist(),
        "adjusted_steps": int(sum(1 for i in iterations if i > 0)),
        "adjust_iterations": iterations,
        "safe_distance_mm": scene.safe_distance,
        "clearance_samples_per_segment": CLEARANCE_SAMPLES,
        "scene": scene.to_dict(),
    }


def clearance_summary(result: Any) -> str:
    """``, min clearance x mm, k adjusted steps`` for the command line's one-line report."""
    extra = result.extra
    return (
        f", min clearance {extra['min_clearance_mm']:.2f} mm "
        f"(safe distance {extra['safe_distance_mm']:g}), {extra['adjusted_steps']} adjusted steps"
    )
