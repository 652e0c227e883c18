"""The grid of auxiliary-point parameters ``IV = [k_L, theta_rot, theta_y]`` searched per path.

Geometry (docs/conventions.md#eqs-3-5-auxiliary-point): the offset ``F(theta_rot) G(theta_y) n`` is
``cos(theta_y) n + sin(theta_y) (cos(theta_rot) e1 + sin(theta_rot) e2)`` in the frame
``(e1, e2, n)`` with ``n`` the step direction and ``e1`` the tilt direction in plane alpha. So
``(theta_y, theta_rot)`` are spherical angles of a direction around ``n`` and
``w = k_L (sin theta_y cos theta_rot, sin theta_y sin theta_rot, cos theta_y)`` is the offset
vector itself. ``theta_y`` in [0, pi] and ``theta_rot`` in [0, 2 pi) cover every direction
once; only ``k_L`` has an edge of choice (its largest value). At ``k_L = 0`` and at the poles
``theta_y in {0, pi}`` several grid triples are the same IV, so the grid keeps one of each.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from contiplan.errors import InvalidInputError
from contiplan.kinematics.robot import Robot

# k_L roughly geometric. On sim3 the best k_L of random paths lies mostly between 2 and 25;
# longer segments want a proportionally larger k_L (the offset k_L |step| competes with the
# segment's chord), so :meth:`IVGrid.for_robot` scales these by the mean shortest segment length
# over sim3's. Past ~100 (sim3) the direction of the update no longer changes: k_L -> inf.
DEFAULT_K_L = (0.0, 2.0, 3.0, 4.5, 6.5, 9.0, 12.5, 17.0, 23.0, 31.0, 42.0, 60.0, 90.0, 150.0)
SIM3_MEAN_LENGTH_MIN_MM = 170.0 / 3.0
DEFAULT_THETA_ROT_COUNT = 12
DEFAULT_THETA_Y_COUNT = 9


# Most IVs a grid may span (the default has 1119); bounds every per-IV array.
MAX_GRID_IVS = 100_000


def _sorted_unique(values: object, what: str) -> tuple[float, ...]:
    try:
        array = np.array(values, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise InvalidInputError(f"{what} must be numbers, got {values!r}") from None
    if array.size == 0 or not np.all(np.isfinite(array)):
        raise InvalidInputError(f"{what} must be a non-empty list of finite numbers")
    return tuple(float(v) for v in np.unique(array))


@dataclass(frozen=True)
class IVGrid:
    """A product grid over ``k_L``, ``theta_rot``, ``theta_y`` without duplicate IVs.

    Attributes:
        k_l: Values of ``k_L`` (>= 0), sorted.
        theta_rot: Values of ``theta_rot`` in [0, 2 pi), rad, sorted.
        theta_y: Values of ``theta_y`` in [0, pi], rad, sorted.
    """

    k_l: tuple[float, ...] = DEFAULT_K_L
    theta_rot: tuple[float, ...] = tuple(
        2 * math.pi * i / DEFAULT_THETA_ROT_COUNT for i in range(DEFAULT_THETA_ROT_COUNT)
    )
    theta_y: tuple[float, ...] = tuple(
        math.pi * i / (DEFAULT_THETA_Y_COUNT - 1) for i in range(DEFAULT_THETA_Y_COUNT)
    )

    def __post_init__(self) -> None:
        k_l = _sorted_unique(self.k_l, "k_L values")
        theta_rot = _sorted_unique(self.theta_rot, "theta_rot values")
        theta_y = _sorted_unique(self.theta_y, "theta_y values")
        if k_l[0] < 0:
            raise InvalidInputError("k_L values must be non-negative")
        if theta_rot[0] < 0 or theta_rot[-1] >= 2 * math.pi:
            raise InvalidInputError("theta_rot values must lie in [0, 2*pi)")
        if theta_y[0] < 0 or theta_y[-1] > math.pi + 1e-12:
            raise InvalidInputError("theta_y values must lie in [0, pi]")
        if len(k_l) * len(theta_rot) * len(theta_y) > MAX_GRID_IVS:
            raise InvalidInputError(f"an IV grid has at most {MAX_GRID_IVS} IVs")
        object.__setattr__(self, "k_l", k_l)
        object.__setattr__(self, "theta_rot", theta_rot)
        object.__setattr__(self, "theta_y", theta_y)

    def ivs(self) -> np.ndarray:
        """Every distinct IV of the grid, rows ``[k_L, theta_rot, theta_y]``, shape (g, 3).

        Order: by ``k_L``, then ``theta_y``, then ``theta_rot``; ``k_L = 0`` appears once
        (as ``[0, 0, 0]``) and each pole ``theta_y in {0, pi}`` once per ``k_L`` (rot 0).
        """
        rows = []
        for k in self.k_l:
            if k == 0.0:
                rows.append((0.0, 0.0, 0.0))
                continue
            for y in self.theta_y:
                pole = y == 0.0 or abs(y - math.pi) < 1e-12
                for r in self.theta_rot[:1] if pole else self.theta_rot:
                    rows.append((k, r, y))
        return np.array(rows)

    @classmethod
    def for_robot(cls, robot: Robot) -> IVGrid:
        """The default grid with ``k_L`` scaled to ``robot`` (identical to the default on sim3)."""
        scale = float(robot.length_min.mean()) / SIM3_MEAN_LENGTH_MIN_MM
        return cls(k_l=tuple(round(k * scale, 2) for k in DEFAULT_K_L))

    @property
    def size(self) -> int:
        """Number of distinct IVs."""
        return len(self.ivs())

    def to_dict(self) -> dict[str, list[float]]:
        """JSON-ready axes."""
        return {"k_l": list(self.k_l), "theta_rot": list(self.theta_rot),
                "theta_y": list(self.theta_y)}  # fmt: skip

    @classmethod
    def from_dict(cls, data: dict) -> IVGrid:
        """The grid from :meth:`to_dict` output."""
        try:
            return cls(tuple(data["k_l"]), tuple(data["theta_rot"]), tuple(data["theta_y"]))
        except (KeyError, TypeError):
            raise InvalidInputError(f"not an IV grid description: {data!r}") from None

    def on_edge(self, iv: np.ndarray) -> np.ndarray:
        """Whether IV rows (..., 3) sit on the grid's only true edge, the largest ``k_L``."""
        iv = np.asarray(iv, dtype=float)
        return iv[..., 0] >= self.k_l[-1]


def offset_from_iv(iv: np.ndarray) -> np.ndarray:
    """The auxiliary offset ``w`` (..., 3) of IV rows (..., 3), see the module docstring."""
    iv = np.asarray(iv, dtype=float)
    k, rot, y = iv[..., 0], iv[..., 1], iv[..., 2]
    return np.stack(
        [k * np.sin(y) * np.cos(rot), k * np.sin(y) * np.sin(rot), k * np.cos(y)], axis=-1
    )


def iv_from_offset(w: np.ndarray) -> np.ndarray:
    """IV rows (..., 3) with ``theta_rot`` in [0, 2 pi) from auxiliary offsets ``w`` (..., 3)."""
    w = np.asarray(w, dtype=float)
    k = np.linalg.norm(w, axis=-1)
    safe = np.where(k > 0, k, 1.0)
    y = np.where(k > 0, np.arccos(np.clip(w[..., 2] / safe, -1.0, 1.0)), 0.0)
    rot = np.mod(np.arctan2(w[..., 1], w[..., 0]), 2 * np.pi)
    return np.stack([k, rot, y], axis=-1)


def mirror_permutation(ivs: np.ndarray) -> np.ndarray:
    """Index (g,) of each grid IV's mirror image ``[k_L, -theta_rot, theta_y]`` in ``ivs`` (g, 3).

    Mirroring a path in a vertical plane maps the error of IV ``j`` to that of IV
    ``perm[j]`` (see :mod:`contiplan.learning.network`). Raises InvalidInputError if the grid's
    ``theta_rot`` values are not symmetric about 0.
    """
    ivs = np.asarray(ivs, dtype=float)
    mirrored = np.mod(-ivs[:, 1], 2 * np.pi)
    mirrored[np.isclose(mirrored, 2 * np.pi)] = 0.0
    key = {(round(k, 9), round(r, 9), round(y, 9)): j for j, (k, r, y) in enumerate(ivs)}
    try:
        return np.array(
            [key[(round(k, 9), round(r, 9), round(y, 9))]
             for k, r, y in zip(ivs[:, 0], mirrored, ivs[:, 2], strict=True)]
        )  # fmt: skip
    except KeyError:
        raise InvalidInputError("the grid's theta_rot values are not symmetric about 0") from None
