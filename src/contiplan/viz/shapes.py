"""Obstacle primitives as the drawing code sees them: spheres, capsules, axis-aligned boxes.

The viewer and the figures draw a plain tuple of these; :func:`shapes_from_scene` builds it from
the ``scene`` entry a result file may carry (docs/conventions.md#scene-file: ``[[sphere]]`` with
``center``, ``radius``; ``[[capsule]]`` with ``a``, ``b``, ``radius``; ``[[box]]`` with
``center``, ``size``), so hooking up another source of obstacles means producing that list.
Lengths in mm.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from contiplan.errors import FileFormatError
from contiplan.paths.path import MAX_COORDINATE_MM


def _vector(value: object, what: str) -> np.ndarray:
    try:
        vector = np.array(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise FileFormatError(f"{what} must be three numbers, got {value!r}") from None
    if vector.shape != (3,) or not np.all(np.abs(vector) <= MAX_COORDINATE_MM):
        raise FileFormatError(
            f"{what} must be three numbers of at most {MAX_COORDINATE_MM:g} mm, got {value!r:.60}"
        )
    vector.setflags(write=False)
    return vector


def _length(value: object, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise FileFormatError(f"{what} must be a number, got {value!r:.60}")
    number = float(value)
    if not 0 <= number <= MAX_COORDINATE_MM:
        raise FileFormatError(f"{what} must be in [0, {MAX_COORDINATE_MM:g}] mm, got {value!r}")
    return number


@dataclass(frozen=True, eq=False)
class Sphere:
    """A sphere: ``center`` (3,) mm, ``radius`` mm."""

    center: np.ndarray
    radius: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _vector(self.center, "sphere center"))
        object.__setattr__(self, "radius", _length(self.radius, "sphere radius"))

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned bounding box ``(lower, upper)``, each (3,), mm."""
        return self.center - self.radius, self.center + self.radius


@dataclass(frozen=True, eq=False)
class Capsule:
    """A capsule: the points within ``radius`` mm of the segment ``a``-``b`` (each (3,), mm)."""

    a: np.ndarray
    b: np.ndarray
    radius: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "a", _vector(self.a, "capsule end a"))
        object.__setattr__(self, "b", _vector(self.b, "capsule end b"))
        object.__setattr__(self, "radius", _length(self.radius, "capsule radius"))

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned bounding box ``(lower, upper)``, each (3,), mm."""
        lower = np.minimum(self.a, self.b) - self.radius
        upper = np.maximum(self.a, self.b) + self.radius
        return lower, upper


@dataclass(frozen=True, eq=False)
class Box:
    """An axis-aligned box: ``center`` (3,) mm and edge lengths ``size`` (3,) mm."""

    center: np.ndarray
    size: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _vector(self.center, "box center"))
        size = _vector(self.size, "box size")
        if np.any(size < 0):
            raise FileFormatError(f"box size must be non-negative, got {size.tolist()}")
        object.__setattr__(self, "size", size)

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned bounding box ``(lower, upper)``, each (3,), mm."""
        return self.center - self.size / 2, self.center + self.size / 2


Shape = Sphere | Capsule | Box

_BUILDERS = {
    "sphere": lambda t: Sphere(t["center"], t["radius"]),
    "capsule": lambda t: Capsule(t["a"], t["b"], t["radius"]),
    "box": lambda t: Box(t["center"], t["size"]),
}
# Plural table names are accepted too, as a JSON writer may name its lists.
_ALIASES = {"sphere": "sphere", "spheres": "sphere", "capsule": "capsule", "capsules": "capsule"}
_ALIASES |= {"box": "box", "boxes": "box"}


def _shape_from_table(kind: str, table: object) -> Shape:
    if not isinstance(table, Mapping):
        raise FileFormatError(f"scene {kind} entry must be a table, got {table!r}")
    try:
        return _BUILDERS[kind](table)
    except KeyError as exc:
        raise FileFormatError(f"scene {kind} entry is missing {exc.args[0]!r}") from None


def shapes_from_scene(scene: object) -> tuple[Shape, ...]:
    """Obstacle primitives from a scene description.

    Accepted layouts: the scene file's tables, ``{"sphere": [...], "capsule": [...], "box": [...]}``
    (plural names too), or a list of entries each with a ``"type"`` (or ``"kind"``) key.
    Unknown top-level keys (``safe_distance``, a name) are ignored.

    Raises:
        FileFormatError: An entry is malformed.
    """
    if scene is None:
        return ()
    shapes: list[Shape] = []
    if isinstance(scene, Mapping):
        if "obstacles" in scene:
            return shapes_from_scene(scene["obstacles"])
        for key, tables in scene.items():
            kind = _ALIASES.get(str(key))
            if kind is None:
                continue
            if isinstance(tables, Mapping):
                tables = [tables]
            if not isinstance(tables, Sequence):
                raise FileFormatError(f"scene {key!r} must be a list of tables")
            shapes.extend(_shape_from_table(kind, t) for t in tables)
        return tuple(shapes)
    if isinstance(scene, Sequence) and not isinstance(scene, str):
        for entry in scene:
            if not isinstance(entry, Mapping):
                raise FileFormatError(f"scene entry must be a table, got {entry!r}")
            kind = _ALIASES.get(str(entry.get("type", entry.get("kind", ""))).lower())
            if kind is None:
                raise FileFormatError(
                    f"scene entry of unknown type {entry.get('type', entry.get('kind'))!r}"
                    " (known: sphere, capsule, box)"
                )
            shapes.append(_shape_from_table(kind, entry))
        return tuple(shapes)
    raise FileFormatError(f"a scene must be a table or a list, got {type(scene).__name__}")


def safe_distance_from_scene(scene: object) -> float | None:
    """The scene's ``safe_distance`` (mm) when it gives one."""
    if isinstance(scene, Mapping) and isinstance(scene.get("safe_distance"), int | float):
        value = float(scene["safe_distance"])
        return value if math.isfinite(value) else None
    return None


def shapes_bounds(shapes: Sequence[Shape]) -> tuple[np.ndarray, np.ndarray] | None:
    """Bounding box ``(lower, upper)`` (each (3,), mm) of all shapes, or None when empty."""
    if not shapes:
        return None
    lowers, uppers = zip(*(s.bounds for s in shapes), strict=True)
    return np.min(lowers, axis=0), np.max(uppers, axis=0)


def shape_to_dict(shape: Shape) -> dict[str, Any]:
    """JSON-ready entry with a ``type`` key (the list layout of :func:`shapes_from_scene`)."""
    if isinstance(shape, Sphere):
        return {"type": "sphere", "center": shape.center.tolist(), "radius": shape.radius}
    if isinstance(shape, Capsule):
        return {
            "type": "capsule",
            "a": shape.a.tolist(),
            "b": shape.b.tolist(),
            "radius": shape.radius,
        }
    return {"type": "box", "center": shape.center.tolist(), "size": shape.size.tolist()}
