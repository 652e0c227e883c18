"""Reading scenes from TOML files, triangle meshes (STL/OBJ/PLY...), point clouds (PLY/XYZ) and
occupancy grids (NumPy, NRRD) (docs/conventions.md#scene-file).

A scene file::

    safe_distance = 5.0                      # mm, required
    name = "confined space"                  # optional

    [[sphere]]
    center = [40.0, 0.0, 150.0]
    radius = 10.0
    name = "post"                            # optional, for messages

    [[capsule]]
    a = [0.0, -50.0, 120.0]
    b = [0.0, 50.0, 120.0]
    radius = 4.0

    [[box]]                                  # axis-aligned
    center = [0.0, 0.0, 300.0]
    size = [200.0, 200.0, 10.0]

    [[mesh]]
    file = "rock.stl"                        # relative to the scene file; STL, OBJ, PLY, ...
    scale = 1.0                              # optional, applied first
    translate = [0.0, 0.0, 0.0]              # optional, mm
    solid = true                             # optional: true requires a closed mesh
    sdf = { spacing = 0.5, band = 10.0 }     # optional: a sampled distance grid, mm

    [[points]]                               # a point cloud: the union of balls
    file = "scan.xyz"                        # PLY (vertices), or text: x y z per line
    radius = 1.0                             # mm, required
    scale = 1.0                              # optional, applied first
    translate = [0.0, 0.0, 0.0]              # optional, mm

    [[voxels]]                               # occupancy: .npy or .nrrd, 3-D, nonzero = occupied
    file = "occupancy.npy"
    spacing = 2.0                            # voxel edge(s), mm: required for .npy; for .nrrd
                                             # from its header, and checked if given too
    origin = [0.0, 0.0, 0.0]                 # optional: corner of voxel [0, 0, 0], mm (.nrrd: from
                                             # its space origin, and checked if given too)

Meshes are read with trimesh (the ``mesh`` extra); the clearance kernels do not need it. A mesh
is a solid when it is closed and a thin shell otherwise; ``solid = true`` makes an open mesh an
error, ``solid = false`` makes a closed one a shell. Its spatial index
(:mod:`contiplan.obstacles.bvh`) is cached next to the file as ``<file>.contiplan-bvh.npz``,
keyed by the SHA-256 of the file's bytes, ``scale`` and ``translate``; a cache that does not
match is rebuilt (and rewritten), one that cannot be written is skipped. Its sampled distance
grid (``sdf``, :mod:`contiplan.obstacles.sdf`) is cached likewise as
``<file>.contiplan-sdf.npz``, keyed by the same and its spacing and band.
"""

from __future__ import annotations

import hashlib
import io
import math
import os
import tomllib
from pathlib import Path

import numpy as np

from contiplan.errors import ContiplanError, FileFormatError, SceneError
from contiplan.obstacles.bvh import (
    INDEX_VERSION,
    LEAF_SIZE,
    MeshIndex,
    build_index,
    cache_path,
    read_cached_index,
    write_cached_index,
)
from contiplan.obstacles.nrrd_grid import check_voxel_count, read_nrrd
from contiplan.obstacles.scene import (
    Box,
    Capsule,
    CloudSource,
    Mesh,
    MeshSource,
    Obstacle,
    PointCloud,
    Scene,
    Sphere,
    check_point,
    check_size,
)
from contiplan.obstacles.sdf import cached_grid, sdf_cache_path
from contiplan.safe_io import read_input_bytes, read_input_text

_TABLE_KEYS: dict[str, set[str]] = {
    "sphere": {"center", "radius", "name"},
    "capsule": {"a", "b", "radius", "name"},
    "box": {"center", "size", "name"},
    "mesh": {"file", "scale", "translate", "name", "solid", "sdf"},
    "points": {"file", "radius", "scale", "translate", "name"},
    "voxels": {"file", "spacing", "origin", "name"},
}
_TOP_KEYS = {"safe_distance", "name"}
_REQUIRED: dict[str, set[str]] = {
    "sphere": {"center", "radius"},
    "capsule": {"a", "b", "radius"},
    "box": {"center", "size"},
    "mesh": {"file"},
    "points": {"file", "radius"},
    "voxels": {"file"},
}


def load_mesh(
    path: str | Path,
    scale: float = 1.0,
    translate: object = (0.0, 0.0, 0.0),
    name: str | None = None,
    solid: bool | None = None,
    cache: bool = True,
    sdf_spacing: float | None = None,
    sdf_band: float | None = None,
) -> Mesh:
    """Read a triangle mesh file (STL, OBJ, PLY, OFF, ...) with trimesh, and index it.

    Args:
        path: The mesh file.
        scale: Factor applied to the vertices first (e.g. 1000 for a file in metres).
        translate: Offset (3,) added after scaling, mm.
        name: Label; default the file name.
        solid: ``True``: the mesh must be closed (a solid); ``False``: a thin shell; ``None``:
            a solid when closed.
        cache: Read and write the index cache next to the file (see the module docstring).
        sdf_spacing: When given, also sample a distance grid of this spacing (mm) that the
            clearance then uses (:mod:`contiplan.obstacles.sdf`; cached like the index).
        sdf_band: The grid's band, mm (distances clamped to it; >= 2 spacings; default
            the larger of 20 mm and 2 spacings).

    Returns:
        A :class:`Mesh` with its index (and grid).

    Raises:
        ContiplanError: trimesh is missing (``pip install 'contiplan[mesh]'``).
        FileFormatError: The file is missing, unreadable or has no triangles.
        SceneError: ``solid`` is true but the mesh is not closed; bad ``scale``/``translate``;
            a bad or too fine ``sdf_spacing`` or ``sdf_band``.
    """
    path = Path(path)
    label = name or path.name
    scale_value, offset = check_transform(f"mesh {label}", scale, translate)
    content = read_input_bytes(path, "mesh file")  # a regular file under the cap, or refused
    triangles = parse_mesh(content, path, scale_value, offset)
    digest = hashlib.sha256(content).hexdigest()
    key = (
        f"sha256={digest} scale={scale_value!r} "
        f"translate={[float(v) for v in offset]!r} version={INDEX_VERSION} leaf={LEAF_SIZE}"
    )
    index = _cached_index(cache_path(path) if cache else None, key, triangles)
    source = MeshSource(str(path.resolve()), scale_value, tuple(float(v) for v in offset), digest)
    if solid and not index.closed:
        raise SceneError(
            f"mesh {label} is not closed ({index.open_edges} edges not shared by exactly two "
            "triangles) but solid = true; repair it, or drop solid to use it as a thin shell"
        )
    solid_value = index.closed if solid is None else bool(solid)
    grid = None
    if sdf_spacing is not None:
        where = sdf_cache_path(path) if cache else None
        grid = cached_grid(index, solid_value, sdf_spacing, sdf_band, f"mesh {label}", where, key)
    return Mesh(triangles, solid=solid_value, name=label, index=index, source=source, sdf=grid)


def parse_mesh(content: bytes, path: Path, scale: float, offset: np.ndarray) -> np.ndarray:
    """The triangles (t, 3, 3), mm, of the mesh file ``path`` whose bytes are ``content``,
    scaled by ``scale`` then moved by ``offset`` (3,) (nothing indexed).

    Raises:
        ContiplanError: trimesh is missing and the file is not binary STL.
        FileFormatError: The bytes are not a mesh, have no triangles or non-finite vertices.
    """
    triangles = _binary_stl(content)
    if triangles is None:
        try:
            import trimesh
        except ImportError:
            raise ContiplanError(
                "reading mesh files needs trimesh: pip install 'contiplan[mesh]'"
            ) from None
        try:
            # unprocessed: the index merges vertices itself, and trimesh's merge is slow
            loaded = trimesh.load(
                io.BytesIO(content), file_type=path.suffix.lstrip("."), force="mesh",
                process=False,
            )  # fmt: skip
        except Exception as exc:  # trimesh raises many kinds of errors for bad files
            raise FileFormatError(f"cannot read mesh file {path}: {exc}") from None
        faces = getattr(loaded, "faces", None)
        if faces is None or len(faces) == 0:
            raise FileFormatError(f"mesh file {path} has no triangles")
        # indexed directly: trimesh's `triangles` property hashes its arrays first (slow)
        triangles = np.asarray(loaded.vertices, dtype=float)[np.asarray(faces)]
    elif len(triangles) == 0:
        raise FileFormatError(f"mesh file {path} has no triangles")
    triangles = triangles * scale + offset
    if not np.all(np.isfinite(triangles)):
        raise FileFormatError(f"mesh file {path} has non-finite vertices")
    return triangles


_STL_RECORD = np.dtype([("normal", "<f4", 3), ("vertices", "<f4", (3, 3)), ("attribute", "<u2")])


def _binary_stl(content: bytes) -> np.ndarray | None:
    """Triangles (t, 3, 3) of a binary STL file's bytes, read directly (what trimesh reads,
    without its overhead); ``None`` when the bytes are not binary STL."""
    if len(content) < 84:
        return None
    count = int(np.frombuffer(content, "<u4", 1, 80)[0])
    if len(content) != 84 + _STL_RECORD.itemsize * count:
        return None
    records = np.frombuffer(content, _STL_RECORD, count, 84)
    return records["vertices"].astype(float)


def _cached_index(where: Path | None, key: str, triangles: np.ndarray) -> MeshIndex:
    """The mesh's index from the cache ``where`` when that was made under ``key`` (the file's
    SHA-256 and the options), else built (and cached there when given and writable)."""
    index = read_cached_index(where, key, triangles) if where is not None else None
    if index is None:
        index = build_index(triangles)
        if where is not None:
            write_cached_index(where, key, index)
    return index


def load_points(
    path: str | Path,
    radius: float,
    scale: float = 1.0,
    translate: object = (0.0, 0.0, 0.0),
    name: str | None = None,
) -> PointCloud:
    """Read a point cloud: a PLY file's vertices (trimesh) or a text file of ``x y z`` rows
    (comma or blank separated, ``#`` comments; extra columns ignored).

    Args:
        path: The file.
        radius: Radius of the ball around every point, mm.
        scale: Factor applied to the points first.
        translate: Offset (3,) added after scaling, mm.
        name: Label; default the file name.

    Raises:
        FileFormatError: The file is missing, unreadable or has no points.
        SceneError: Bad ``radius``, ``scale`` or ``translate``.
    """
    path = Path(path)
    label = name or path.name
    scale_value, offset = check_transform(label, scale, translate)
    content = read_input_bytes(path, "mesh file")  # a regular file under the cap, or refused
    points = parse_points(content, path)
    source = CloudSource(str(path.resolve()), hashlib.sha256(content).hexdigest(), "points",
                         {"scale": scale_value, "translate": offset.tolist()})  # fmt: skip
    return PointCloud(points * scale_value + offset, radius, label, source)


def parse_points(content: bytes, path: Path) -> np.ndarray:
    """The points (p, 3) of the point file ``path`` whose bytes are ``content`` (PLY vertices,
    or text ``x y z`` rows).

    Raises:
        ContiplanError: trimesh is missing for a PLY file.
        FileFormatError: Not a point file, no points, non-finite coordinates.
    """
    try:
        if path.suffix.lower() == ".ply":
            import trimesh

            loaded = trimesh.load(io.BytesIO(content), file_type="ply", process=False)
            points = np.asarray(loaded.vertices, dtype=float)
        else:
            text = content.decode("utf-8").replace(",", " ")
            points = np.loadtxt(text.splitlines(), comments="#", ndmin=2)[:, :3]
    except ImportError:
        raise ContiplanError(
            "reading PLY files needs trimesh: pip install 'contiplan[mesh]'"
        ) from None
    except Exception as exc:  # numpy and trimesh raise many kinds of errors for bad files
        raise FileFormatError(f"cannot read point file {path}: {exc}") from None
    if points.ndim != 2 or points.shape[1] != 3 or len(points) == 0:
        raise FileFormatError(f"point file {path} has no x y z points")
    if not np.all(np.isfinite(points)):
        raise FileFormatError(f"point file {path} has non-finite coordinates")
    return points


def voxel_cloud(
    occupancy: np.ndarray, spacing: object, origin: object = (0.0, 0.0, 0.0), name: str = "voxels"
) -> PointCloud:
    """An occupancy grid as obstacle: balls circumscribing the occupied voxels.

    The union covers every occupied voxel and reaches at most ``(|s| - min(s)) / 2`` beyond it
    (``s`` the voxel's edges; ``(sqrt(3) - 1) / 2 * spacing``, 0.37 voxel, for a cube):
    clearances are conservative by at most that.

    Args:
        occupancy: 3-D array, nonzero where occupied; index ``[i, j, k]`` is the voxel whose
            centre is ``origin + (i + 0.5, j + 0.5, k + 0.5) * spacing``.
        spacing: Voxel edge, mm (> 0): one number, or one an axis (3,).
        origin: Corner of voxel ``[0, 0, 0]`` (3,), mm.
        name: Label.

    Raises:
        SceneError: Not a 3-D grid, nothing occupied, bad spacing or origin.
    """
    return PointCloud(*voxel_balls(occupancy, spacing, origin, name), name)


def voxel_balls(
    occupancy: np.ndarray, spacing: object, origin: object, name: str
) -> tuple[np.ndarray, float]:
    """Centres (p, 3) of the occupied voxels and the radius of the balls circumscribing them
    (mm); arguments and errors as :func:`voxel_cloud`'s."""
    grid = np.asarray(occupancy)
    if grid.ndim != 3:
        raise SceneError(f"{name}: an occupancy grid is 3-D, got shape {grid.shape}")
    steps = _voxel_spacing(spacing, name)
    corner = check_point(origin, f"{name}: origin")
    occupied = np.argwhere(grid != 0)
    if len(occupied) == 0:
        raise SceneError(f"{name}: no voxel is occupied")
    return corner + (occupied + 0.5) * steps, float(np.linalg.norm(steps)) / 2.0


def _voxel_spacing(spacing: object, name: str) -> np.ndarray:
    """Voxel edges (3,), mm, each positive, from one number or three."""
    values = np.atleast_1d(np.asarray(spacing, dtype=object))
    if values.shape not in ((1,), (3,)):
        raise SceneError(f"{name}: spacing must be one number or three, got {spacing!r}")
    steps = np.array([check_size(v, f"{name}: spacing") for v in values]) * np.ones(3)
    if np.any(steps <= 0):
        raise SceneError(f"{name}: spacing must be positive, got {spacing!r}")
    return steps


def load_voxels(
    path: str | Path,
    spacing: object = None,
    origin: object = None,
    name: str | None = None,
) -> PointCloud:
    """Read an occupancy grid from a ``.npy`` or ``.nrrd`` file (see :func:`voxel_cloud`).

    Args:
        path: The file.
        spacing: Voxel edge(s), mm: required for ``.npy``; for ``.nrrd`` taken from its header
            (``space directions`` or ``spacings``) when it has them, and then, if given too,
            checked against it.
        origin: Corner of voxel ``[0, 0, 0]`` (3,), mm: default 0, or for ``.nrrd`` with a
            ``space origin`` (the centre of that voxel) that centre minus half a voxel; if
            given too, checked against it.
        name: Label; default the file name.

    Raises:
        FileFormatError: The file is missing, not a NumPy array or NRRD file, over
            :data:`~contiplan.obstacles.nrrd_grid.MAX_GRID_VOXELS` voxels, or (NRRD) of an
            unsupported kind (see :func:`contiplan.obstacles.nrrd_grid.read_nrrd`).
        SceneError: See :func:`voxel_cloud`; no spacing; a spacing or origin that differs
            from the file's.
    """
    path = Path(path)
    label = name or path.name
    content = read_input_bytes(path, "mesh file")  # a regular file under the cap, or refused
    centres, radius, steps, corner = parse_voxels(content, path, spacing, origin, label)
    source = CloudSource(str(path.resolve()), hashlib.sha256(content).hexdigest(), "voxels",
                         {"spacing": steps.tolist(), "origin": corner.tolist()})  # fmt: skip
    return PointCloud(centres, radius, label, source)


def parse_voxels(
    content: bytes, path: Path, spacing: object, origin: object, label: str
) -> tuple[np.ndarray, float, np.ndarray, np.ndarray]:
    """The occupied voxels of the occupancy file ``path`` whose bytes are ``content``: their
    centres (p, 3) and balls' radius (:func:`voxel_balls`), and the spacing (3,) and origin
    (3,) used (mm); ``spacing`` and ``origin`` as :func:`load_voxels` takes them."""
    if path.suffix.lower() == ".nrrd":
        grid, file_spacing, centre = read_nrrd(content, path)
    else:
        grid, file_spacing, centre = _read_npy(content, path), None, None
    if file_spacing is not None:
        if spacing is not None and not np.allclose(
            _voxel_spacing(spacing, label), file_spacing, rtol=1e-9, atol=0.0
        ):
            raise SceneError(
                f"{label}: spacing {spacing!r} differs from the file's {file_spacing.tolist()}"
            )
        spacing = file_spacing
    if spacing is None:
        raise SceneError(f"{label}: the file gives no spacing: set spacing (mm)")
    steps = _voxel_spacing(spacing, label)
    corner = check_point((0.0, 0.0, 0.0) if origin is None else origin, f"{label}: origin")
    if centre is not None:
        if origin is not None and not np.allclose(corner, centre - steps / 2.0, atol=1e-9):
            raise SceneError(
                f"{label}: origin {origin!r} differs from the file's voxel corner "
                f"{(centre - steps / 2.0).tolist()} (its space origin minus half a voxel)"
            )
        corner = centre - steps / 2.0
    return (*voxel_balls(grid, steps, corner, label), steps, corner)


def _read_npy(content: bytes, path: Path) -> np.ndarray:
    stream = io.BytesIO(content)
    try:
        # the header's shape must fit the bytes that follow it before numpy allocates the array
        npy = np.lib.format
        version = npy.read_magic(stream)
        read_header = npy.read_array_header_1_0 if version == (1, 0) else npy.read_array_header_2_0
        shape, _, dtype = read_header(stream)
        declared = math.prod(shape) * dtype.itemsize
        if dtype.hasobject or declared != len(content) - stream.tell():
            raise ValueError(f"its header declares {shape} {dtype}, not what the file holds")
        check_voxel_count(shape, f"occupancy file {path}")
        stream.seek(0)
        return np.load(stream, allow_pickle=False)
    except (OSError, ValueError, EOFError, TypeError) as exc:
        raise FileFormatError(f"cannot read occupancy file {path}: {exc}") from None


def check_transform(label: str, scale: object, translate: object) -> tuple[float, np.ndarray]:
    """Validated ``scale`` (> 0) and ``translate`` (3,) of a file's points."""
    try:
        scale_value = float(scale)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        scale_value = math.nan
    if not math.isfinite(scale_value) or scale_value <= 0:
        raise SceneError(f"{label}: scale must be a positive finite number, got {scale!r}")
    return scale_value, check_point(translate, f"{label}: translate")


def _sdf_options(table: object) -> tuple[object, object]:
    """``(spacing, band)`` of a mesh's ``sdf = {spacing = .., band = ..}`` (``(None, ..)``
    without one); the values are checked when the grid is laid out."""
    if table is None:
        return None, None
    if not isinstance(table, dict) or "spacing" not in table or set(table) - {"spacing", "band"}:
        raise SceneError(
            f"sdf must be a table {{spacing = .., band = ..}} (mm; band optional), got {table!r}"
        )
    return table["spacing"], table.get("band")


def scene_from_dict(
    data: dict, base_dir: str | Path = ".", name: str = "scene", file: str | None = None
) -> Scene:
    """Build a scene from parsed TOML data (see the module docstring for the layout).

    Args:
        data: The parsed tables.
        base_dir: Folder that relative mesh paths are resolved against.
        name: Default scene name.
        file: The scene file's absolute path, recorded in the scene (``Scene.file``).

    Raises:
        SceneError: Unknown tables or keys, missing keys, invalid sizes.
        FileFormatError: A mesh file cannot be read.
    """
    unknown = set(data) - _TOP_KEYS - set(_TABLE_KEYS)
    if unknown:
        raise SceneError(
            f"unknown table or key {', '.join(sorted(unknown))} (allowed: safe_distance, name, "
            f"[[{']], [['.join(_TABLE_KEYS)}]])"
        )
    if "safe_distance" not in data:
        raise SceneError("the scene needs a safe_distance (mm)")
    obstacles: list[Obstacle] = []
    for kind, keys in _TABLE_KEYS.items():
        tables = data.get(kind, [])
        if not isinstance(tables, list) or not all(isinstance(t, dict) for t in tables):
            raise SceneError(f"{kind} must be given as [[{kind}]] tables")
        for number, table in enumerate(tables, start=1):
            where = f"[[{kind}]] #{number}"
            extra = set(table) - keys
            if extra:
                raise SceneError(
                    f"{where}: unknown key(s) {', '.join(sorted(extra))} "
                    f"(allowed: {', '.join(sorted(keys))})"
                )
            missing = _REQUIRED[kind] - set(table)
            if missing:
                raise SceneError(f"{where}: missing {', '.join(sorted(missing))}")
            label = str(table.get("name", kind))
            try:
                if kind == "sphere":
                    obstacles.append(Sphere(table["center"], table["radius"], label))
                elif kind == "capsule":
                    obstacles.append(Capsule(table["a"], table["b"], table["radius"], label))
                elif kind == "box":
                    obstacles.append(Box(table["center"], table["size"], label))
                elif kind == "points":
                    obstacles.append(
                        load_points(
                            Path(base_dir) / str(table["file"]),
                            table["radius"],
                            table.get("scale", 1.0),
                            table.get("translate", (0.0, 0.0, 0.0)),
                            table.get("name"),
                        )
                    )
                elif kind == "voxels":
                    obstacles.append(
                        load_voxels(
                            Path(base_dir) / str(table["file"]),
                            table.get("spacing"),
                            table.get("origin"),
                            table.get("name"),
                        )
                    )
                else:
                    mesh_path = Path(base_dir) / str(table["file"])
                    solid = table.get("solid")
                    if solid is not None and not isinstance(solid, bool):
                        raise SceneError(f"solid must be true or false, got {solid!r}")
                    spacing, band = _sdf_options(table.get("sdf"))
                    obstacles.append(
                        load_mesh(
                            mesh_path,
                            table.get("scale", 1.0),
                            table.get("translate", (0.0, 0.0, 0.0)),
                            table.get("name"),
                            solid,
                            sdf_spacing=spacing,
                            sdf_band=band,
                        )
                    )
            except SceneError as exc:
                raise SceneError(f"{where}: {exc}") from None
    return Scene(tuple(obstacles), data["safe_distance"], str(data.get("name", name)), file)


def load_scene(spec: str | Path | Scene) -> Scene:
    """A scene from a TOML file path, a shipped scene name (``fig9_path4``, ...), or a Scene.

    Raises:
        FileFormatError: The file is missing, unreadable or not TOML.
        SceneError: The scene is invalid (see :func:`scene_from_dict`).
    """
    if isinstance(spec, Scene):
        return spec
    path = Path(spec)
    if not os.path.exists(path) and str(spec) in shipped_scene_names():
        path = shipped_scene_path(str(spec))
    text = read_input_text(path, "scene file")
    try:
        data = tomllib.loads(text)
    except (tomllib.TOMLDecodeError, RecursionError) as exc:
        raise FileFormatError(f"scene file {path} is not valid TOML: {exc}") from None
    try:
        return scene_from_dict(data, path.parent, path.stem, str(path.resolve()))
    except SceneError as exc:
        raise SceneError(f"scene file {path}: {exc}") from None


def _scenes_dir() -> Path:
    return Path(__file__).resolve().parent.parent / "data" / "scenes"


def shipped_scene_names() -> list[str]:
    """Names of the scene files shipped in ``contiplan/data/scenes``."""
    return sorted(p.stem for p in _scenes_dir().glob("*.toml"))


def shipped_scene_path(name: str) -> Path:
    """Path of the shipped scene file ``name`` (without ``.toml``)."""
    path = _scenes_dir() / f"{name}.toml"
    if not path.is_file():
        raise SceneError(
            f"unknown shipped scene {name!r}: choose one of {', '.join(shipped_scene_names())}"
        )
    return path


def check_scene(value: object) -> Scene:
    """A Scene as given, or loaded from a file path or shipped scene name (str or PathLike).

    Raises:
        SceneError: ``value`` is neither (or the scene in the file is invalid).
        FileFormatError: The file cannot be read.
    """
    if isinstance(value, Scene):
        return value
    if isinstance(value, str | Path):
        return load_scene(value)
    raise SceneError(f"a scene is a Scene or a scene file, got {type(value).__name__}")
