"""Tests of contiplan.obstacles.adjustment: the transfer of Eqs. 13-17 and the adjustment loop."""

from __future__ import annotations

import numpy as np
import pytest

from contiplan.errors import PlannerError, SceneError
from contiplan.kinematics.pcc import backbone_points, forward_kinematics
from contiplan.kinematics.robot import Robot, Segment
from contiplan.obstacles.adjustment import (
    INSIDE_TOLERANCE_MM,
    PostureAdjuster,
    joint_corrections_kernel,
)
from contiplan.obstacles.clearance import body_clearances, point_distances
from contiplan.obstacles.scene import Scene, Sphere


def paper_transfer(pushes: np.ndarray, m: int) -> np.ndarray:
    """Joint corrections N_0..N_n from control-point corrections N_{i,j} (n, m, 3), written
    straight from the paper's Eqs. 13-17 with its 1-based indices; for n = 2 the base rule
    (Eq. 15, first sum) and the end rule (Eq. 17, second sum) both go to P_1."""
    n = pushes.shape[0]
    N = lambda i, j: pushes[i - 1, j - 1]  # noqa: E731
    out = np.zeros((n + 1, 3))
    for i in range(1, n):
        total = np.zeros(3)
        if i == 1:  # Eq. 15, first sum: all of segment 1 (j = 1 sits on the base: left out)
            total += sum(((m - 1) / (j - 1)) * N(1, j) for j in range(2, m)) / m
        else:  # Eq. 13 / 17, first sum: tip-side half of segment i
            total += 2 / m * sum(((m - 1) / (j - 1)) * N(i, j) for j in range(m // 2 + 1, m))
        if i == n - 1:  # Eq. 17, second sum: all of segment n
            total += sum(((m - 1) / (m - j)) * N(n, j) for j in range(1, m)) / m
        else:  # Eq. 13 / 15, second sum: base-side half of segment i + 1
            total += 2 / m * sum(((m - 1) / (m - j)) * N(i + 1, j) for j in range(1, m // 2 + 1))
        out[i] = total
    return out


def robot_of(n: int) -> Robot:
    return Robot(tuple(Segment(40.0, 90.0, radius=3.0) for _ in range(n)), name=f"r{n}")


@pytest.mark.parametrize(("n", "m"), [(2, 4), (3, 6), (4, 8), (5, 10)])
def test_transfer_matches_the_paper(n, m):
    """Joint corrections equal an independent transcription of Eqs. 13-17."""
    rng = np.random.default_rng(n * 10 + m)
    robot = robot_of(n)
    config = np.concatenate([rng.uniform(40, 90, n), rng.uniform(-3, 3, n), rng.uniform(0, 1, n)])
    controls = backbone_points(config, m)
    # Obstacles near random control points, so that many are inside the safe distance.
    centers = controls[rng.choice(len(controls), 6, replace=False)] + rng.normal(0, 4, (6, 3))
    scene = Scene(tuple(Sphere(c, 2.0) for c in centers), safe_distance=6.0)
    d, normals, _ = point_distances(scene, controls)
    clearance = d - 3.0
    pushes = np.where((clearance < scene.safe_distance - INSIDE_TOLERANCE_MM)[:, None],
                      (scene.safe_distance - clearance)[:, None] * normals, 0.0)  # fmt: skip
    pushes = pushes.reshape(n, m, 3)
    pushes[0, 0] = 0.0  # base and tip are fixed: their control points are left out
    pushes[-1, -1] = 0.0
    expected = paper_transfer(pushes, m)
    got = np.empty((n + 1, 3))
    inside = joint_corrections_kernel(controls, robot.radius, m, scene.safe_distance,
                                      scene.arrays, got)  # fmt: skip
    assert inside > 0
    np.testing.assert_allclose(got, expected, atol=1e-9)
    assert np.all(got[0] == 0) and np.all(got[n] == 0)


def adjust(robot, config, scene, **options):
    adjuster = PostureAdjuster(robot, scene, **options)
    config = np.array(config, dtype=float)
    joints, frames = forward_kinematics(config)
    iterations = adjuster.adjust(joints, frames, config)
    return adjuster, config, joints, iterations


def test_sphere_beside_one_segment_pushes_it_away(sim3):
    """A sphere next to segment 2 pushes that segment away; base and tip stay where they were."""
    start = np.array([70.0, 80.0, 80.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])  # straight, extended
    joints0, _ = forward_kinematics(start)
    scene = Scene((Sphere([12.0, 0.0, 100.0], 5.0),), safe_distance=5.0)
    before = body_clearances(sim3, start, scene, 20).reshape(3, 20).min(axis=1)
    assert before[1] < 2.1 and before[0] > 20 and before[2] > 40  # only segment 2 is close
    adjuster, config, joints, iterations = adjust(sim3, start, scene)
    assert iterations > 0 and adjuster.outcomes_ == [0]
    np.testing.assert_array_equal(joints[0], joints0[0])
    assert np.linalg.norm(joints[-1] - joints0[-1]) < 1e-7
    after = body_clearances(sim3, config, scene, 20)
    assert after.min() >= scene.safe_distance - 2 * INSIDE_TOLERANCE_MM
    # segment 2 moved away from the sphere (to -x), where it was nearest most of all
    samples = backbone_points(config, 21).reshape(3, 21, 3)
    assert np.all(samples[1, 1:-1, 0] < 0)
    assert samples[1, :, 0].min() < -2.0
    np.testing.assert_allclose(forward_kinematics(config)[0], joints, atol=1e-9)


def test_at_length_min_the_tip_still_stays(sim3):
    """From the initial posture (all at length_min) the adjustment may stall on the limits,
    but it never moves the tip and never reduces the clearance."""
    start = sim3.initial_config()
    joints0, _ = forward_kinematics(start)
    scene = Scene((Sphere([12.0, 0.0, 80.0], 5.0),), safe_distance=5.0)
    before = body_clearances(sim3, start, scene, 20).min()
    _, config, joints, _ = adjust(sim3, start, scene)
    assert np.linalg.norm(joints[-1] - joints0[-1]) < 1e-7
    assert body_clearances(sim3, config, scene, 20).min() >= before


def test_clear_body_is_untouched(sim3):
    """Without a control point inside safe_distance nothing moves and no correction is made."""
    start = sim3.initial_config()
    scene = Scene((Sphere([40.0, 0.0, 80.0], 5.0),), safe_distance=5.0)
    _, config, _, iterations = adjust(sim3, start, scene)
    assert iterations == 0
    np.testing.assert_array_equal(config, start)


def test_one_segment_robot_cannot_adjust():
    """A one-segment robot has both ends fixed: the adjustment leaves it and says so."""
    robot = Robot((Segment(50.0, 100.0),))
    scene = Scene((Sphere([9.0, 0.0, 25.0], 2.0),), safe_distance=5.0)
    adjuster, config, _, iterations = adjust(robot, robot.initial_config(), scene)
    assert iterations == 0 and adjuster.outcomes_ == [1]
    np.testing.assert_array_equal(config, robot.initial_config())


def test_iteration_bound(sim3):
    """max_iterations bounds the corrections; 0 disables them."""
    scene = Scene((Sphere([12.0, 0.0, 80.0], 5.0),), safe_distance=5.0)
    adjuster, _, _, iterations = adjust(sim3, sim3.initial_config(), scene, max_iterations=0)
    assert iterations == 0 and adjuster.outcomes_ == [2]
    adjuster, _, _, iterations = adjust(sim3, sim3.initial_config(), scene, max_iterations=1)
    assert iterations == 1


@pytest.mark.parametrize("m", [0, 3, 7, -2, 2.0, True])
def test_control_points_must_be_even(sim3, m):
    """control_points must be an even integer >= 2."""
    with pytest.raises(PlannerError):
        PostureAdjuster(sim3, Scene(()), control_points=m)


def test_reset_rejects_overlap_with_start(sim3):
    """An obstacle touching the starting body raises SceneError on reset."""
    scene = Scene((Sphere([7.0, 0.0, 100.0], 3.0),), safe_distance=5.0)
    adjuster = PostureAdjuster(sim3, scene)
    with pytest.raises(SceneError, match="overlaps the robot's starting body"):
        adjuster.reset(sim3.initial_config())
