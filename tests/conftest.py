"""Shared fixtures, hypothesis strategies and profiles."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest
from hypothesis import settings
from hypothesis import strategies as st

from contiplan.kinematics.robot import BUILTIN_ROBOTS, Robot

# "repeatable" (the default, `make test`, CI): every run draws the same examples, so a commit
# passes or fails the same way on every machine. "explore" (`make explore`): fresh random examples
# each run, to hunt for new failures; a failure it finds becomes an @example of the test.
settings.register_profile("repeatable", derandomize=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "repeatable"))


@pytest.fixture
def sim3() -> Robot:
    """The paper's three-segment simulation robot."""
    return BUILTIN_ROBOTS["sim3"]


@pytest.fixture
def proto2() -> Robot:
    """The paper's two-segment prototype."""
    return BUILTIN_ROBOTS["proto2"]


@st.composite
def configs(draw, n: int | None = None, theta_max: float = math.pi, zero_theta: bool = True):
    """Configurations ``[L.., phi.., theta..]`` of 1-4 segments, some segments exactly straight."""
    n = draw(st.integers(1, 4)) if n is None else n
    lengths = draw(st.lists(st.floats(5.0, 150.0), min_size=n, max_size=n))
    phis = draw(st.lists(st.floats(-math.pi, math.pi), min_size=n, max_size=n))
    theta = st.floats(0.0, theta_max)
    if zero_theta:
        theta = st.one_of(theta, st.just(0.0), st.floats(0.0, 1e-5))
    thetas = draw(st.lists(theta, min_size=n, max_size=n))
    return np.array(lengths + phis + thetas)
