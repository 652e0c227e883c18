"""The IV grid and the offset parametrisation of the auxiliary point."""

from __future__ import annotations

import math

import numpy as np
import pytest

from contiplan.errors import InvalidInputError
from contiplan.learning.grid import IVGrid, iv_from_offset, mirror_permutation, offset_from_iv
from tests.plain_trig import auxiliary_direction


def test_offset_is_the_auxiliary_vector_in_the_step_frame():
    """k_L F G n, written in the frame (e1, e2, n), is offset_from_iv(IV) (spherical angles)."""
    rng = np.random.default_rng(0)
    for _ in range(20):
        n = rng.normal(size=3)
        n /= np.linalg.norm(n)
        e1 = auxiliary_direction(n, 0.0, math.pi / 2)  # the tilt direction in plane alpha
        frame = np.column_stack([e1, np.cross(n, e1), n])
        iv = np.array([rng.uniform(0, 30), rng.uniform(0, 2 * np.pi), rng.uniform(0, np.pi)])
        aux = iv[0] * auxiliary_direction(n, iv[1], iv[2])
        np.testing.assert_allclose(frame.T @ aux, offset_from_iv(iv), atol=1e-9)


def test_iv_from_offset_inverts_offset_from_iv():
    """Offsets of IVs off the poles map back to the same IV, theta_rot in [0, 2 pi)."""
    rng = np.random.default_rng(1)
    ivs = np.column_stack(
        [rng.uniform(0.1, 50, 50), rng.uniform(0, 2 * np.pi, 50), rng.uniform(0.01, 3.13, 50)]
    )
    np.testing.assert_allclose(iv_from_offset(offset_from_iv(ivs)), ivs, atol=1e-9)


def test_grid_ivs_are_distinct_auxiliary_points(small_grid):
    """No two grid IVs give the same auxiliary offset (k_L = 0 and the poles appear once)."""
    offsets = offset_from_iv(small_grid.ivs())
    distances = np.linalg.norm(offsets[:, None] - offsets[None], axis=2)
    assert len(offsets) == 13
    assert np.all(distances[~np.eye(len(offsets), dtype=bool)] > 1e-6)


def test_default_grid_scales_k_l_with_the_robot(sim3, proto2):
    """The sim3 grid is the default; proto2's k_L grows with its mean segment length."""
    assert IVGrid.for_robot(sim3).ivs().shape == IVGrid().ivs().shape
    np.testing.assert_allclose(IVGrid.for_robot(sim3).k_l, IVGrid().k_l, atol=0.01)
    ratio = proto2.length_min.mean() / sim3.length_min.mean()
    assert IVGrid.for_robot(proto2).k_l[-1] == pytest.approx(IVGrid().k_l[-1] * ratio, abs=0.01)


def test_mirror_permutation_is_an_involution_mapping_theta_rot_to_minus_theta_rot():
    """perm maps each IV to [k, -rot mod 2pi, y] and applying it twice is the identity."""
    ivs = IVGrid().ivs()
    perm = mirror_permutation(ivs)
    np.testing.assert_array_equal(perm[perm], np.arange(len(ivs)))
    expected = np.mod(-ivs[:, 1], 2 * np.pi)
    got = ivs[perm, 1]
    assert np.allclose(np.cos(got), np.cos(expected)) and np.allclose(np.sin(got), np.sin(expected))


@pytest.mark.parametrize(
    "kwargs",
    [{"k_l": (-1.0, 2.0)}, {"theta_rot": (0.0, 7.0)}, {"theta_y": (0.0, 4.0)}, {"k_l": ()}],
)
def test_bad_grids_are_rejected(kwargs):
    """Negative k_L, angles out of range and empty axes raise InvalidInputError."""
    with pytest.raises(InvalidInputError):
        IVGrid(**kwargs)
