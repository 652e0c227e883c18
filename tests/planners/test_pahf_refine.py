"""Tests of the ``pahf-refine`` planner and its compiled pieces (nearest search, Jacobian)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from contiplan.errors import PlannerError
from contiplan.kinematics.curvature import backbone_jacobian
from contiplan.kinematics.robot import Robot, Segment
from contiplan.metrics import deviations, step_deviation
from contiplan.obstacles.clearance import body_clearance
from contiplan.obstacles.scene import Scene, Sphere
from contiplan.paths.path import Path
from contiplan.paths.polyline import nearest_points_kernel
from contiplan.planners._refine_kernels import (
    Iterate,
    chain_iterate_kernel,
    inverse_spd_kernel,
    max_kernel,
    new_minimax_scratch,
    positions_kernel,
    sample_jacobian_kernel,
)
from contiplan.planners._refine_track import (
    GrowingTrack,
    exact_max_kernel,
    local_nearest_kernel,
)
from contiplan.planners.pahf import PAHF
from contiplan.planners.pahf_refine import PAHFRefine
from contiplan.planners.registry import make_planner
from contiplan.scenarios import SIM3_PATHS


@pytest.fixture(scope="module")
def sim3_runs():
    """PAHF and pahf-refine (default options) along Paths 1-3 on sim3."""
    from contiplan.kinematics.robot import BUILTIN_ROBOTS

    robot = BUILTIN_ROBOTS["sim3"]
    runs = {}
    for name in ("Path1", "Path2", "Path3"):
        path = Path.from_pcc(robot, SIM3_PATHS[name])
        planner = PAHFRefine(robot)
        runs[name] = (path, PAHF(robot).track(path), planner.track(path), planner)
    return runs


def five_segments() -> Robot:
    """A five-segment robot (lengths 40-80 mm each)."""
    return Robot(tuple(Segment(40.0, 80.0) for _ in range(5)), name="five")


# --- the planner ------------------------------------------------------------------------------


def test_zero_iterations_is_pahf(sim3):
    """With a budget of zero iterations the planner returns exactly PAHF's configurations."""
    path = Path.from_pcc(sim3, SIM3_PATHS["Path2"])
    refined = PAHFRefine(sim3, iterations=0).track(path)
    plain = PAHF(sim3).track(path)
    np.testing.assert_array_equal(refined.configs, plain.configs)


def test_never_worse_than_its_warm_start(sim3):
    """Every step's d_k is at most that of PAHF's update from the same previous configuration.

    The warm start is recomputed by a separate PAHF planner put at the refine's previous
    configuration, and both deviations are measured by :func:`contiplan.metrics.step_deviation`.
    """
    path = Path.from_pcc(sim3, SIM3_PATHS["Path3"])
    planner = PAHFRefine(sim3)
    pahf = PAHF(sim3)
    planner.reset()
    initial = planner.initial_config_.copy()
    gains = []
    for k, point in enumerate(path.points):
        pahf.reset(planner.config_)
        warm = pahf.step(point).config
        refined = planner.step(point).config
        track = path.points[: k + 1]
        d_warm = step_deviation(warm, initial, track)
        d_refined = step_deviation(refined, initial, track)
        assert d_refined <= d_warm + 1e-12
        gains.append(d_warm - d_refined)
    assert max(gains) > 0.1  # the refine does act


def test_reported_deviation_is_exact(sim3_runs):
    """The planner's own exact d_k (pruned nearest search) equals the metric's brute force."""
    for _, _, result, planner in sim3_runs.values():
        np.testing.assert_allclose(planner.deviation_, result.deviation_mm, rtol=0, atol=1e-9)
        assert np.all(np.array(planner.deviation_) <= np.array(planner.warm_deviation_))


def test_tip_on_every_point_and_limits_kept(sim3_runs):
    """The tip is on every path point (< 1e-6 mm) and every configuration is within limits."""
    for path, _, result, planner in sim3_runs.values():
        assert result.completed, result.status
        assert len(result.configs) == len(path) + 1
        assert result.tip_error_mm.max() < 1e-6
        lower, upper = planner.robot.config_bounds
        assert np.all(result.configs >= lower - 1e-9)
        assert np.all(result.configs <= upper + 1e-9)


def test_refine_lowers_the_error_well_below_pahf(sim3_runs):
    """On Paths 1-3 the refined Error_path is under 70 % of PAHF's (default IV)."""
    for _, plain, refined, _ in sim3_runs.values():
        assert refined.error_mm < 0.7 * plain.error_mm


def test_streaming_equals_batch(sim3):
    """Feeding the points one by one through step() gives the configurations of track()."""
    path = Path.from_pcc(sim3, SIM3_PATHS["Path1"])
    batch = PAHFRefine(sim3).track(path)
    planner = PAHFRefine(sim3)
    planner.reset()
    streamed = [planner.step(point).config for point in path.points]
    np.testing.assert_array_equal(np.array(streamed), batch.configs[1:])


def test_near_the_optimum_where_the_last_segment_rests_on_a_bound(sim3):
    """A random-set path whose optimum grows segment 1 while the others rest on length_min:
    with or without growth starts, every per-step guarantee holds and Error_path is within
    1.25x of the (independent, SLSQP) ``optimal`` planner's."""
    from contiplan.learning.sampling import EVALUATION_STREAM, sample_paths

    params = sample_paths(sim3, 0, np.arange(38), EVALUATION_STREAM)[37]
    path = Path.from_pcc(sim3, params, 2.0)
    optimum = make_planner("optimal", sim3).track(path).error_mm
    for growth in (0.0, 2.0):
        planner = PAHFRefine(sim3, growth_starts=growth)
        result = planner.track(path)
        assert result.completed, result.status
        assert result.tip_error_mm.max() < 1e-6
        assert np.all(np.array(planner.deviation_) <= np.array(planner.warm_deviation_))
        assert result.error_mm < 1.25 * optimum


def test_minimax_step_matches_a_general_solver():
    """The dual active-set minimax step equals SLSQP on the epigraph form of the same model."""
    from scipy.optimize import minimize

    from contiplan.planners._refine_kernels import minimax_step_kernel

    rng = np.random.default_rng(3)
    for count, size in ((1, 3), (4, 6), (12, 6), (9, 12)):
        gradients = rng.normal(size=(count, size))
        values = rng.uniform(0.5, 1.0, count)
        root = rng.normal(size=(size, size))
        curvature = root @ root.T + 0.5 * np.eye(size)
        step, weights = np.empty(size), np.empty(count)
        scratch = new_minimax_scratch(size // 3 + 1, count)  # room for `size` variables
        minimax_step_kernel(gradients, values, count, size, np.linalg.inv(curvature), step,
                            weights, scratch)  # fmt: skip

        def model(s, g=gradients, v=values, c=curvature):
            return np.max(v + g @ s) + 0.5 * s @ c @ s

        def epigraph(z, c=curvature):
            return z[-1] + 0.5 * z[:-1] @ c @ z[:-1]

        def above(z, g=gradients, v=values):
            return z[-1] - v - g @ z[:-1]

        reference = minimize(
            epigraph,
            np.zeros(size + 1),
            constraints=[{"type": "ineq", "fun": above}],
            method="SLSQP",
            options={"ftol": 1e-12, "maxiter": 500},
        )
        assert weights.min() >= 0.0 and abs(weights.sum() - 1.0) < 1e-12
        assert model(step) <= model(reference.x[:-1]) + 1e-7
        np.testing.assert_allclose(step, reference.x[:-1], atol=1e-4)


@pytest.mark.parametrize("robot_name", ["proto2", "five"])
def test_two_and_five_segments(robot_name, proto2):
    """On 2- and 5-segment robots: tip on every point, limits kept, never worse than PAHF."""
    robot = proto2 if robot_name == "proto2" else five_segments()
    params = [100.0, 0.0, 0.0, 0.0, 5 * math.pi / 9, 0.0]
    if robot_name == "five":
        params = [60.0, 60.0, 0.0, math.pi / 2, math.pi / 4, math.pi / 3]
    path = Path.from_pcc(robot, params)
    planner = PAHFRefine(robot)
    result = planner.track(path)
    assert result.completed, result.status
    assert result.tip_error_mm.max() < 1e-6
    lower, upper = robot.config_bounds
    assert np.all(result.configs >= lower - 1e-9) and np.all(result.configs <= upper + 1e-9)
    assert np.all(np.array(planner.deviation_) <= np.array(planner.warm_deviation_))
    assert result.error_mm < PAHF(robot).track(path).error_mm


def test_explore_start_leaves_a_worse_basin(sim3):
    """Path2 near its end: the iterations alone stay in a basin of d_k that the optimum has left
    (it moved length from segment 3 to segment 2); some explore move of the previous shape
    lowers the step's d_k by more than 5 %, and none raises it above PAHF's warm start."""
    import copy

    path = Path.from_pcc(sim3, SIM3_PATHS["Path2"])
    k = 48
    local = PAHFRefine(sim3, explore_fraction=0.0)
    local.reset()
    for point in path.points[:k]:
        local.step(point)
    track = path.points[: k + 1]

    def deviation_after_step(planner):
        config = planner.step(path.points[k]).config
        return step_deviation(config, local.initial_config_, track)

    alone = deviation_after_step(copy.deepcopy(local))
    explored = []
    for move in range(12):  # the 6 directions of a 3-segment robot at 1x and 2x the fraction
        planner = copy.deepcopy(local)
        planner.explore_fraction = 0.25
        planner._explore_next = move
        explored.append(deviation_after_step(planner))
        assert planner.deviation_[-1] <= planner.warm_deviation_[-1]
    assert min(explored) < 0.95 * alone


def test_explore_moves():
    """Each direction moves one length by the fraction of its range, or trades between two
    lengths keeping their sum; the directions are all different and there are 2k + k(k-1)."""
    from contiplan.planners._refine_kernels import explore_direction_count, explore_move_kernel

    length_min = np.array([40.0, 50.0, 60.0, 45.0, 30.0])
    length_max = np.array([80.0, 110.0, 90.0, 85.0, 70.0])
    for n in (2, 3, 5):
        k = n - 1
        count = explore_direction_count(n)
        assert count == 2 * k + k * (k - 1)
        start = np.concatenate([np.full(k, 60.0), np.zeros(2 * k)])
        moves = []
        for direction in range(count):
            x = start.copy()
            explore_move_kernel(x, direction, 0.25, length_min[:n], length_max[:n])
            delta = x - start
            assert np.all(delta[k:] == 0.0)  # bending is left alone
            changed = np.flatnonzero(delta[:k])
            if direction < 2 * k:
                (i,) = changed
                assert abs(delta[i]) == pytest.approx(0.25 * (length_max[i] - length_min[i]))
            else:
                i, j = changed
                assert delta[i] == pytest.approx(-delta[j])
                smaller = min(length_max[i] - length_min[i], length_max[j] - length_min[j])
                assert abs(delta[i]) == pytest.approx(0.25 * smaller)
            moves.append(tuple(delta[:k]))
        assert len(set(moves)) == count


def test_time_budget_bounds_the_iterations(sim3):
    """With a time budget the steps still meet the contract and run at most the iterations
    asked for (main, explore and fine)."""
    path = Path.from_pcc(sim3, SIM3_PATHS["Path1"])
    planner = PAHFRefine(sim3, iterations=6, budget_us=1e5)
    result = planner.track(path)
    assert result.completed and result.tip_error_mm.max() < 1e-6
    assert max(planner.iterations_) <= 6 + planner.explore_iterations + planner.fine_iterations
    assert np.all(np.array(planner.deviation_) <= np.array(planner.warm_deviation_))
    # A budget too small for any iteration leaves PAHF's answer.
    tiny = PAHFRefine(sim3, budget_us=1e-3).track(path)
    np.testing.assert_array_equal(tiny.configs, PAHF(sim3).track(path).configs)


def test_a_budget_that_never_binds_gives_the_untimed_result(sim3):
    """One driver: with a budget far above any step's time, every configuration equals the run
    without a budget (the clock is read but never decides)."""
    path = Path.from_pcc(sim3, SIM3_PATHS["Path2"])
    untimed = PAHFRefine(sim3).track(path)
    planner = PAHFRefine(sim3, budget_us=1e9)
    timed = planner.track(path)
    np.testing.assert_array_equal(timed.configs, untimed.configs)
    assert max(planner.iterations_) > PAHFRefine(sim3).iterations  # explore and fine ran too


def test_time_budget_recovers_from_a_slow_stretch(sim3):
    """After a stretch in which the time outside the compiled driver looked huge (as after a
    pause of the machine), a generous budget lets the iterations run again within a few steps
    (the estimate shrinks on the steps it keeps from iterating)."""
    path = Path.from_pcc(sim3, SIM3_PATHS["Path1"])
    planner = PAHFRefine(sim3, budget_us=1e4)
    planner.track(path)  # compiles the driver
    planner.reset()
    for point in path.points[:5]:
        planner.step(point)
    assert min(planner.iterations_) > 0
    planner._outside_s = 1.0  # what a one-second pause would leave in the estimate
    for point in path.points[5:]:
        result = planner.step(point)
        assert result.tip_error_mm < 1e-6
    after = planner.iterations_[5:]
    assert after[0] == 0 and max(after[:15]) > 0


def test_time_budget_used_up_by_pahf_still_reaches_every_point(sim3):
    """Where a limit keeps PAHF's tip off a point and no time is left for an iteration, the tip
    is still put on the point: PAHF stops on this random-set path, the budgeted run does not."""
    from contiplan.learning.sampling import EVALUATION_STREAM, sample_paths

    path = Path.from_pcc(sim3, sample_paths(sim3, 0, np.arange(7), EVALUATION_STREAM)[6], 2.0)
    assert not PAHF(sim3).track(path).completed
    planner = PAHFRefine(sim3, budget_us=1e-3)
    result = planner.track(path)
    assert result.completed, result.status
    assert result.tip_error_mm.max() < 1e-6
    assert max(planner.iterations_) == 0


def obstacle_beside(path: Path, k: int, gap_mm: float) -> Scene:
    """A 3 mm ball whose surface is ``gap_mm`` from ``Q_k``, off the track's tangent there."""
    tangent = path.points[k + 1] - path.points[k - 1]
    side = np.cross(tangent, [0.0, 0.0, 1.0])
    side /= np.linalg.norm(side)
    return Scene((Sphere(path.points[k] + (gap_mm + 3.0) * side, 3.0),), safe_distance=5.0)


def test_with_obstacles_keeps_the_clearance(sim3):
    """With a scene (posture adjustment on), every step keeps the clearance it must keep.

    A ball 8 mm beside the middle of Path3: a body on the track (radius 5 mm) is inside the
    5 mm safe distance there, so the adjustment must act; a refined shape must not be less
    clear than the smaller of the safe distance and the warm start's clearance.
    """
    path = Path.from_pcc(sim3, SIM3_PATHS["Path3"])
    scene = obstacle_beside(path, 25, 8.0)
    planner = PAHFRefine(sim3, scene=scene)
    pahf = PAHF(sim3, scene=scene)
    planner.reset()
    adjusted = 0
    for point in path.points:
        pahf.reset(planner.config_)
        warm = pahf.step(point).config
        adjusted += pahf.adjust_iterations_[-1]
        result = planner.step(point)
        assert result.tip_error_mm < 1e-6
        needed = min(scene.safe_distance, body_clearance(sim3, warm, scene))
        assert body_clearance(sim3, result.config, scene) >= needed - 1e-9
    assert adjusted > 0, "the adjustment never acted"
    result = planner.track(path)
    assert result.completed, result.status
    assert result.to_dict()["min_clearance_mm"] > 0.0


def test_registered_and_options_checked(sim3):
    """``pahf-refine`` is in the registry; bad options raise PlannerError naming the option."""
    planner = make_planner("pahf-refine", sim3, iterations=3)
    assert isinstance(planner, PAHFRefine) and planner.params["iterations"] == 3
    for options, word in [
        ({"iterations": -1}, "iterations"),
        ({"iterations": 2.5}, "iterations"),
        ({"budget_us": 0}, "budget_us"),
        ({"inner_samples": 2}, "inner_samples"),
        ({"tau_frac": float("nan")}, "tau_frac"),
        ({"second_start": "yes"}, "second_start"),
        ({"growth_starts": -1.0}, "growth_starts"),
        ({"growth_starts": float("inf")}, "growth_starts"),
        ({"explore_fraction": -0.1}, "explore_fraction"),
        ({"explore_iterations": 1.5}, "explore_iterations"),
        ({"explore_starts": -1}, "explore_starts"),
    ]:
        with pytest.raises(PlannerError, match=word):
            PAHFRefine(sim3, **options)


# --- the compiled pieces ----------------------------------------------------------------------


def _random_track(rng: np.random.Generator, count: int) -> GrowingTrack:
    steps = rng.normal(0.0, 1.0, (count, 3)) + np.array([0.0, 0.0, 1.5])
    points = np.cumsum(steps, axis=0)
    track = GrowingTrack(np.array([[0.0, 0.0, -10.0], [0.0, 0.0, 0.0]]))
    for point in points:
        track.append(point)
    return track


def test_nearest_search_matches_brute_force():
    """Local search bounds each distance from above; exact_max equals the brute-force maximum."""
    rng = np.random.default_rng(3)
    track = _random_track(rng, 300)  # grows past the initial capacity
    samples = rng.uniform([-15, -15, -10], [15, 15, 200], (80, 3))
    brute = np.empty(80)
    residuals = np.empty((80, 3))
    nearest_points_kernel(samples, track.vertices, track.count, brute, residuals)
    hints = rng.integers(0, track.count - 1, 80)
    dist2 = np.empty(80)
    local_residuals = np.empty((80, 3))
    local_nearest_kernel(samples, track.vertices, track.count, hints, dist2, local_residuals)
    assert np.all(dist2 >= brute - 1e-9)
    worst = exact_max_kernel(samples, track.line, track.count, hints, dist2, local_residuals)
    assert worst == pytest.approx(brute.max(), abs=1e-9)
    top = int(np.argmax(brute))
    np.testing.assert_allclose(local_residuals[top], residuals[top], atol=1e-9)


def test_bounded_nearest_search_stops_at_the_first_sample_not_below():
    """With a bound the local search says whether every distance is below it, stops at the
    first one that is not, and writes each searched sample's values as without a bound."""
    rng = np.random.default_rng(4)
    track = _random_track(rng, 200)
    samples = rng.uniform([-15, -15, -10], [15, 15, 150], (60, 3))
    start = rng.integers(0, track.count - 1, 60)
    full = start.copy(), np.empty(60), np.empty((60, 3))
    assert local_nearest_kernel(samples, track.vertices, track.count, *full)
    distances = np.sqrt(full[1])
    for bound in (distances.max() * 1.01, distances.max(), np.median(distances), 0.0):
        hints, dist2, residuals = start.copy(), np.full(60, -1.0), np.full((60, 3), np.nan)
        below = local_nearest_kernel(samples, track.vertices, track.count, hints, dist2,
                                     residuals, bound)  # fmt: skip
        assert below == bool(np.all(distances < bound))
        # searched: up to the first sample not below the bound, all of them when below
        searched = 60 if below else int(np.argmax(~(distances < bound))) + 1
        assert np.array_equal(dist2[:searched], full[1][:searched])
        assert np.array_equal(hints[:searched], full[0][:searched])
        assert np.array_equal(residuals[:searched], full[2][:searched])
        assert np.all(dist2[searched:] == -1.0)


def test_exact_max_with_tied_bounds():
    """Every sample twice (their bounds tie): the exact maximum is still the brute-force one."""
    rng = np.random.default_rng(5)
    track = _random_track(rng, 120)
    once = rng.uniform([-15, -15, -10], [15, 15, 120], (30, 3))
    samples = np.vstack([once, once])
    brute = np.empty(60)
    nearest_points_kernel(samples, track.vertices, track.count, brute, np.empty((60, 3)))
    hints = np.tile(rng.integers(0, track.count - 1, 30), 2)
    dist2, residuals = np.empty(60), np.empty((60, 3))
    local_nearest_kernel(samples, track.vertices, track.count, hints, dist2, residuals)
    assert dist2[:30] == pytest.approx(dist2[30:], abs=0.0)
    worst = exact_max_kernel(samples, track.line, track.count, hints, dist2, residuals)
    assert worst == pytest.approx(brute.max(), abs=1e-9)


def test_max_kernel_is_the_array_maximum():
    """``max_kernel`` is numpy's maximum of the first entries, NaN included."""
    values = np.random.default_rng(6).normal(size=17)
    for count in (1, 5, 17):
        assert max_kernel(values, count) == values[:count].max()
    values[3] = np.nan
    assert np.isnan(max_kernel(values, 17))
    assert max_kernel(values, 3) == values[:3].max()


def _iterate(n: int, m: int) -> tuple[Iterate, dict[str, np.ndarray]]:
    """An iterate (n segments, m samples a segment) whose arrays the test holds (the compiled
    record shares them)."""
    total = n * (m - 1)
    arrays = {
        "x": np.zeros(3 * (n - 1)), "config": np.zeros(3 * n), "q": np.zeros(3 * n),
        "local_r": np.zeros((n, 3, 3)), "local_p": np.zeros((n, 3)),
        "local_dr": np.zeros((n, 3, 3, 3)), "local_dp": np.zeros((n, 3, 3)),
        "world_r": np.zeros((n + 1, 3, 3)), "world_o": np.zeros((n + 1, 3)),
        "samples": np.zeros((total, 3)), "dist2": np.zeros(total),
        "residuals": np.zeros((total, 3)), "hints": np.zeros(total, dtype=np.int64),
    }  # fmt: skip
    return Iterate(*arrays.values()), arrays


def test_samples_and_jacobian_match_the_curvature_module():
    """Positions and per-sample Jacobian rows equal those of ``backbone_jacobian``."""
    rng = np.random.default_rng(5)
    for n, m in [(2, 20), (3, 10), (5, 7)]:
        q = np.concatenate([rng.uniform(20, 90, n), rng.uniform(-1.2, 1.2, 2 * n)])
        q[n] = q[2 * n] = 0.0  # one straight segment
        samples, jacobian = backbone_jacobian(q, m)
        it, arrays = _iterate(n, m)
        arrays["q"][:] = q
        chain_iterate_kernel(it)
        got = np.empty_like(samples)
        positions_kernel(q, m, arrays["world_r"], arrays["world_o"], got)
        np.testing.assert_allclose(got, samples, atol=1e-10)
        rows = np.empty((3, 3 * n))
        for s in range(len(samples)):
            sample_jacobian_kernel(it, m, s, rows)
            np.testing.assert_allclose(rows, jacobian[s], atol=1e-9)


def test_small_spd_inverse():
    """The Cholesky inverse agrees with numpy and rejects an indefinite matrix."""
    rng = np.random.default_rng(7)
    a = rng.normal(size=(6, 6))
    matrix = a @ a.T + 0.1 * np.eye(6)
    out, low = np.empty((6, 6)), np.empty((6, 6))
    assert inverse_spd_kernel(matrix, 6, out, low)
    np.testing.assert_allclose(out, np.linalg.inv(matrix), rtol=1e-10)
    assert not inverse_spd_kernel(-matrix, 6, out, low)


def test_deviations_of_a_run_use_the_metric_track(sim3):
    """The refine's growing track gives the same d_k as the metric's reference track."""
    path = Path.from_pcc(sim3, SIM3_PATHS["Path1"])
    planner = PAHFRefine(sim3, iterations=2)
    result = planner.track(path)
    np.testing.assert_allclose(
        deviations(result.configs, path.points), planner.deviation_, atol=1e-9
    )


def test_params_rebuild_the_planner(sim3):
    """The recorded params construct an equal planner (iv_source included)."""
    planner = make_planner("pahf-refine", sim3, iv=(6.0, 3.0, 1.0), iv_source="given")
    again = make_planner("pahf-refine", sim3, **planner.params)
    assert again.params == planner.params
