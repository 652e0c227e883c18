"""Online set-points: every cycle within the limits, the target reached; the actuated planner."""

from __future__ import annotations

import numpy as np
import pytest

from contiplan.actuators import ActuatorMap
from contiplan.errors import ActuatorLimitError
from contiplan.paths.path import Path
from contiplan.planners.pahf import PAHF
from contiplan.scenarios import SIM3_PATHS
from contiplan.timing import ActuatedPlanner, OnlineSetpoints

CYCLE_S = 0.001
RELATIVE = 1e-6


def test_streamed_targets_give_set_points_within_the_limits(tendon_sim3, path3_plan):
    """Targets every 20 ms (the plan's positions), set-points every 1 ms: the finite differences
    of positions, velocities and accelerations keep the limits, and the last target is reached."""
    amap = ActuatorMap.from_robot(tendon_sim3)
    targets = amap.positions(np.array(path3_plan["configs"]))
    setpoints = OnlineSetpoints(amap.limits, cycle_s=CYCLE_S, target_period_s=0.02)
    setpoints.reset(targets[0])
    samples = [np.zeros((3, amap.count))]
    for target in targets[1:]:
        setpoints.set_target(target)
        for _ in range(20):
            s = setpoints.update()
            samples.append(np.array([s.positions, s.velocities, s.accelerations]))
    setpoints.set_target(targets[-1])  # the same target again: stop there
    for _ in range(20_000):
        s = setpoints.update()
        samples.append(np.array([s.positions, s.velocities, s.accelerations]))
        if s.reached:
            break
    assert s.reached
    np.testing.assert_allclose(s.positions, targets[-1], atol=1e-9)
    np.testing.assert_allclose(s.velocities, 0.0, atol=1e-9)
    p, v, a = np.array(samples).transpose(1, 0, 2)
    limits = amap.limits
    assert np.all(np.abs(np.diff(p, axis=0)) / CYCLE_S <= limits.max_velocity * (1 + RELATIVE))
    assert np.all(np.abs(v) <= limits.max_velocity * (1 + RELATIVE))
    assert np.all(np.abs(a) <= limits.max_acceleration * (1 + RELATIVE))
    assert np.all(np.abs(np.diff(a, axis=0)) / CYCLE_S <= limits.max_jerk * (1 + RELATIVE))


def test_target_beyond_a_limit_is_refused(tendon_sim3):
    """A target past max_position raises ActuatorLimitError and leaves the set-points alone."""
    amap = ActuatorMap.from_robot(tendon_sim3)
    setpoints = OnlineSetpoints(amap.limits, names=amap.names)
    target = np.zeros(amap.count)
    target[4] = 500.0
    with pytest.raises(ActuatorLimitError, match="seg2_tendon1") as info:
        setpoints.set_target(target)
    assert (info.value.actuator, info.value.value, info.value.limit) == ("seg2_tendon1", 500, 160)
    assert setpoints.update().reached


def test_actuated_planner_reports_the_positions_of_each_step(tendon_sim3):
    """Each step's positions are the map of the planner's configuration; reset starts at 0."""
    actuated = ActuatedPlanner(PAHF(tendon_sim3, iv=(0.0, 0.0, 0.0)))
    np.testing.assert_array_equal(actuated.reset(), 0.0)
    path = Path.from_pcc(tendon_sim3, SIM3_PATHS["Path1"], 2.0)
    for point in path.points[:5]:
        step = actuated.step(point)
        np.testing.assert_allclose(
            step.positions, actuated.actuators.positions(step.result.config), atol=0
        )
        assert step.result.tip_error_mm < 1e-6 and not step.outside_limits.any()
