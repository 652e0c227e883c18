"""Fixtures of the timing tests: a tendon-driven sim3 and real PAHF plans on it."""

from __future__ import annotations

import dataclasses
from pathlib import Path as FilePath

import pytest

from contiplan.kinematics.robot import Robot, load_robot
from contiplan.paths.path import Path
from contiplan.planners.pahf import PAHF
from contiplan.scenarios import SIM3_PATHS

EXAMPLES = FilePath(__file__).resolve().parents[2] / "examples" / "robots"


def with_limits(robot: Robot, **changes) -> Robot:
    """``robot`` with every segment's limits changed as given."""
    segments = tuple(
        dataclasses.replace(s, limits=dataclasses.replace(s.limits, **changes))
        for s in robot.segments
    )
    return dataclasses.replace(robot, segments=segments)


@pytest.fixture(scope="session")
def tendon_sim3() -> Robot:
    """sim3 with coupled tendons and extension motors, jerk-limited (examples/robots)."""
    return load_robot(str(EXAMPLES / "sim3_tendons.toml"))


@pytest.fixture(scope="session")
def path3_plan(tendon_sim3) -> dict:
    """PAHF (IV1) on Path3, as a contiplan.track/1 dictionary."""
    path = Path.from_pcc(tendon_sim3, SIM3_PATHS["Path3"], 2.0)
    return PAHF(tendon_sim3, iv=(0.0, 0.0, 0.0)).track(path).to_dict()
