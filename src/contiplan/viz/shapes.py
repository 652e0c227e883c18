"""Obstacle primitives for the drawings, read from the ``scene`` entry of a result file.

The viewer and the figures draw a plain tuple of the obstacle layer's own primitives
(:class:`contiplan.obstacles.scene.Sphere`, ``Capsule``, ``Box``: one model, one set of
validators); :func:`shapes_from_scene` builds it from the ``scene`` entry a result file may
carry (SPEC 8's scene layout: ``[[sphere]]`` with ``center``, ``radius``; ``[[capsule]]`` with
``a``, ``b``, ``radius``; ``[[box]]`` with ``center``, ``size``), so hooking up another source
of obstacles means producing that list (``Scene.obstacles`` less its meshes). Lengths in mm.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from contiplan.errors import FileFormatError, SceneError
from contiplan.obstacles.scene import Box, Capsule, Primitive, Sphere

Shape = Primitive

_BUILDERS = {
    "sphere": lambda t: Sphere(t["center"], t["radius"], str(t.get("name", "sphere"))),
    "capsule": lambda t: Capsule(t["a"], t["b"], t["radius"], str(t.get("name", "capsule"))),
    "box": lambda t: Box(t["center"], t["size"], str(t.get("name", "box"))),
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
    except SceneError as exc:  # in a result file, a bad obstacle is a malformed file
        raise FileFormatError(f"scene {kind} entry: {exc}") from None


def shapes_from_scene(scene: object) -> tuple[Shape, ...]:
    """Obstacle primitives from a scene description.

    Accepted layouts: SPEC 8's tables, ``{"sphere": [...], "capsule": [...], "box": [...]}``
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
