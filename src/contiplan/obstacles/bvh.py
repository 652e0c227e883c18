"""A bounding-volume hierarchy over a mesh's triangles: exact distance and sign in log time.

The index is an axis-aligned bounding-box tree, flattened into arrays (:class:`BVHArrays`) for
the compiled clearance kernels. It is built once per mesh: each node's triangles are split at
the median centroid along the longest axis of their centroids' box (quickselect, O(t log t)),
down to leaves of at most :data:`LEAF_SIZE` triangles; each node keeps its axis-aligned box and
an oriented box whose first axis is its triangles' mean normal. A query walks the tree depth
first, nearer child first, and skips every node whose boxes are no nearer than the best
triangle so far, so the closest point is the same as visiting every triangle (the same arithmetic,
:func:`closest_feature_kernel`) in time that grows with log(triangles) for points near the
surface (on smooth surfaces the oriented boxes keep far points cheap too).
Point clouds use the same tree (:func:`build_point_index`: a point is a triangle of three equal
vertices).

Inside or outside a closed mesh is told by the angle-weighted pseudo-normal of the closest
feature (face, edge or vertex; Baerentzen and Aanaes, IEEE TVCG 11(3), 2005): the point is
inside when ``(p - closest) . pseudo_normal < 0``. This is exact for a closed, consistently
oriented 2-manifold; the normals are flipped at build time if the mesh is oriented inwards.

Degenerate triangles (area below ``DEGENERATE_RELATIVE_AREA`` times their longest edge squared)
are left out of the index and counted. The mesh is closed when every edge of the triangles kept
(vertices merged by exact coordinates) is shared by exactly two of them.

The index can be cached next to its mesh file (:func:`read_cached_index`,
:func:`write_cached_index`), keyed by the SHA-256 of the file's bytes and the load options.
"""

from __future__ import annotations

import hashlib
import io
import json
from pathlib import Path
from typing import NamedTuple

import numpy as np
from numba import njit

from contiplan.errors import FileFormatError
from contiplan.safe_io import atomic_write_bytes, read_npz

# Most triangles in a leaf (smaller: deeper tree, fewer triangle tests a query).
LEAF_SIZE = 4
# A triangle is degenerate when |(b - a) x (c - a)| <= this times its longest edge squared.
DEGENERATE_RELATIVE_AREA = 1e-12
# Depth-first traversal stack; a median-split tree over 2^60 triangles is shallower.
_STACK = 64
# Bumped whenever the cache's layout or the build changes (a cache of another version is rebuilt).
INDEX_VERSION = 2
CACHE_SUFFIX = ".contiplan-bvh.npz"

# Closest-feature codes of closest_feature_kernel: the face, vertex a/b/c, edge ab/ac/bc.
FEATURE_FACE = 0
FEATURE_VERTEX = 1  # + 0, 1, 2 for a, b, c
FEATURE_EDGE = 4  # + 0, 1, 2 for ab, ac, bc
_EDGES = ((0, 1), (0, 2), (1, 2))  # in the order of the FEATURE_EDGE codes
# Node row layout (see BVHArrays.nodes): boxes, oriented box axes and extents, first, count.
NODE_COLUMNS = 24
_FRAME, NODE_FIRST, NODE_COUNT = 6, 21, 22


class BVHArrays(NamedTuple):
    """The flattened tree and the triangles it holds, for the compiled kernels.

    Attributes:
        triangles: Per triangle, in leaf order (degenerate ones left out), ten rows of three:
            its vertices a, b, c (mm), its outward unit normal, the angle-weighted
            pseudo-normals of its edges ab, ac, bc and of its vertices a, b, c (unit, rounded
            to float32: they only tell the side); shape (t, 10, 3). One array, so that a
            kernel call passes one reference for all of it.
        order: Row of each triangle in the mesh's own triangle array, shape (t,), int32.
        nodes: One row of :data:`NODE_COLUMNS` numbers per node (node 0 is the root), so that
            a node is read from one place: its axis-aligned box (min (3), max (3), mm); an
            oriented box that holds its triangles, for each of three orthonormal axes (the
            first the node's mean normal) the axis (3) and the least and greatest projections
            of the vertices on it (mm); then ``first`` and ``count``: an inner node has
            ``count = 0`` and children ``first`` and ``first + 1``, a leaf holds the
            triangles ``first : first + count``. Shape (N, 24).
    """

    triangles: np.ndarray
    order: np.ndarray
    nodes: np.ndarray


# Positions in the plain tuple the kernels get (:func:`kernel_arrays`).
BVH_TRIANGLES, BVH_NODES = 0, 1
# Rows of a triangle's record in BVHArrays.triangles: vertices, face, edge, vertex normals.
TRIANGLE_ROWS = 10
_FACE_ROW, _EDGE_ROW, _VERTEX_ROW = 3, 4, 7


def kernel_arrays(arrays: BVHArrays) -> tuple[np.ndarray, np.ndarray]:
    """The ``(triangles, nodes)`` tuple the kernels take: a plain tuple (numba dispatches a
    NamedTuple argument ~4x slower) of the two arrays they read (each array passed down the
    kernel calls costs reference counting at every call)."""
    return arrays.triangles, arrays.nodes


class MeshIndex(NamedTuple):
    """The index of one mesh and what its build found.

    Attributes:
        arrays: The tree (its node 0 is the root).
        degenerate: Degenerate triangles left out.
        open_edges: Edges not shared by exactly two triangles (0: the mesh is closed).
        inward: Whether the mesh was oriented inwards (its normals were flipped).
    """

    arrays: BVHArrays
    degenerate: int
    open_edges: int
    inward: bool

    @property
    def closed(self) -> bool:
        """Whether every edge is shared by exactly two triangles (a solid can be signed)."""
        return self.open_edges == 0

    @property
    def nbytes(self) -> int:
        """Memory of the index arrays, bytes."""
        return int(sum(a.nbytes for a in self.arrays))


def empty_arrays() -> BVHArrays:
    """A tree with no triangles and no nodes (same dtypes and ranks as a built one)."""
    return BVHArrays(
        np.zeros((0, TRIANGLE_ROWS, 3)), np.zeros(0, np.int32), np.zeros((0, NODE_COLUMNS))
    )


@njit(cache=True)
def closest_feature_kernel(px, py, pz, tri):
    """Closest point to ``p`` on the triangle ``tri`` (3, 3) and its feature (Ericson, 5.1.5).

    Returns ``(x, y, z, feature)``, ``feature`` one of the ``FEATURE_*`` codes.
    """
    ax, ay, az = tri[0, 0], tri[0, 1], tri[0, 2]
    abx, aby, abz = tri[1, 0] - ax, tri[1, 1] - ay, tri[1, 2] - az
    acx, acy, acz = tri[2, 0] - ax, tri[2, 1] - ay, tri[2, 2] - az
    apx, apy, apz = px - ax, py - ay, pz - az
    d1 = abx * apx + aby * apy + abz * apz
    d2 = acx * apx + acy * apy + acz * apz
    if d1 <= 0.0 and d2 <= 0.0:
        return ax, ay, az, 1
    bpx, bpy, bpz = px - tri[1, 0], py - tri[1, 1], pz - tri[1, 2]
    d3 = abx * bpx + aby * bpy + abz * bpz
    d4 = acx * bpx + acy * bpy + acz * bpz
    if d3 >= 0.0 and d4 <= d3:
        return tri[1, 0], tri[1, 1], tri[1, 2], 2
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        v = d1 / (d1 - d3)
        return ax + v * abx, ay + v * aby, az + v * abz, 4
    cpx, cpy, cpz = px - tri[2, 0], py - tri[2, 1], pz - tri[2, 2]
    d5 = abx * cpx + aby * cpy + abz * cpz
    d6 = acx * cpx + acy * cpy + acz * cpz
    if d6 >= 0.0 and d5 <= d6:
        return tri[2, 0], tri[2, 1], tri[2, 2], 3
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        w = d2 / (d2 - d6)
        return ax + w * acx, ay + w * acy, az + w * acz, 5
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
        w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        bcx, bcy, bcz = tri[2, 0] - tri[1, 0], tri[2, 1] - tri[1, 1], tri[2, 2] - tri[1, 2]
        return tri[1, 0] + w * bcx, tri[1, 1] + w * bcy, tri[1, 2] + w * bcz, 6
    denom = 1.0 / (va + vb + vc)
    v = vb * denom
    w = vc * denom
    return ax + abx * v + acx * w, ay + aby * v + acy * w, az + abz * v + acz * w, 0


@njit(cache=True)
def _node_distance2(px, py, pz, nodes, node, best2):
    """A lower bound of the squared distance from ``p`` to the triangles of ``node``: to its
    axis-aligned box or to its oriented box, whichever is farther (both hold the triangles; on
    a smooth surface the oriented box is much thinner, which keeps far queries from opening
    many leaves). The oriented box is skipped when the aligned one already reaches ``best2``."""
    row = nodes[node]
    ox = max(row[0] - px, 0.0, px - row[3])
    oy = max(row[1] - py, 0.0, py - row[4])
    oz = max(row[2] - pz, 0.0, pz - row[5])
    aligned = ox * ox + oy * oy + oz * oz
    if aligned >= best2:
        return aligned
    oriented = 0.0
    for k in range(_FRAME, NODE_FIRST, 5):
        s = row[k] * px + row[k + 1] * py + row[k + 2] * pz
        e = max(row[k + 3] - s, 0.0, s - row[k + 4])
        oriented += e * e
    return max(aligned, oriented)


@njit(cache=True)
def closest_triangle_kernel(px, py, pz, bvh, root, best2):
    """Nearest triangle of the tree at ``root`` to ``p`` if nearer than ``sqrt(best2)``.

    ``bvh`` is :func:`kernel_arrays`' tuple. Returns ``(d2, t, feature, x, y, z)``: squared
    distance (mm^2), the triangle's row in the triangles, its closest feature and the closest
    point; ``t = -1`` (and ``d2 = best2``) when no triangle is nearer than ``sqrt(best2)``.
    """
    nodes, tris = bvh[BVH_NODES], bvh[BVH_TRIANGLES]
    stack = np.empty(_STACK, np.int64)
    bounds = np.empty(_STACK)
    best_t, best_f = -1, 0
    bx, by, bz = 0.0, 0.0, 0.0
    d = _node_distance2(px, py, pz, nodes, root, best2)
    if d >= best2:
        return best2, best_t, best_f, bx, by, bz
    stack[0], bounds[0], top = root, d, 1
    while top > 0:
        top -= 1
        if bounds[top] >= best2:
            continue  # the best improved since this node was pushed
        node = stack[top]
        first, count = int(nodes[node, NODE_FIRST]), int(nodes[node, NODE_COUNT])
        if count > 0:
            for t in range(first, first + count):
                cx, cy, cz, f = closest_feature_kernel(px, py, pz, tris[t])
                d2 = (px - cx) ** 2 + (py - cy) ** 2 + (pz - cz) ** 2
                if d2 < best2:
                    best2, best_t, best_f = d2, t, f
                    bx, by, bz = cx, cy, cz
            continue
        near, far = first, first + 1
        d_near = _node_distance2(px, py, pz, nodes, near, best2)
        d_far = _node_distance2(px, py, pz, nodes, far, best2)
        if d_far < d_near:
            near, far, d_near, d_far = far, near, d_far, d_near
        if d_far < best2:  # pushed first, so popped after the nearer child
            stack[top], bounds[top] = far, d_far
            top += 1
        if d_near < best2:
            stack[top], bounds[top] = near, d_near
            top += 1
    return best2, best_t, best_f, bx, by, bz


@njit(cache=True)
def pseudo_normal_kernel(bvh, t, feature):
    """Unit pseudo-normal (x, y, z) of the closest ``feature`` (a ``FEATURE_*`` code) of ``t``."""
    if feature == FEATURE_FACE:
        row = _FACE_ROW
    elif feature < FEATURE_EDGE:
        row = _VERTEX_ROW + feature - FEATURE_VERTEX
    else:
        row = _EDGE_ROW + feature - FEATURE_EDGE
    n = bvh[BVH_TRIANGLES][t, row]
    return n[0], n[1], n[2]


@njit(cache=True)
def _select_kernel(order, centroid, axis, lo, hi, k):
    """Reorder ``order[lo:hi]`` so that ``order[k]`` has the k-th smallest centroid on ``axis``,
    none after it smaller and none before it larger (Hoare's quickselect)."""
    hi -= 1
    while hi > lo:
        pivot = centroid[order[(lo + hi) // 2], axis]
        i, j = lo, hi
        while i <= j:
            while centroid[order[i], axis] < pivot:
                i += 1
            while centroid[order[j], axis] > pivot:
                j -= 1
            if i <= j:
                order[i], order[j] = order[j], order[i]
                i += 1
                j -= 1
        if k <= j:
            hi = j
        elif k >= i:
            lo = i
        else:
            return


@njit(cache=True)
def _frame_kernel(normal, frame):
    """Rows of ``frame`` (3, 3): the unit ``normal`` and two unit vectors perpendicular to it."""
    frame[0, :] = normal
    # the coordinate axis least aligned with the normal, made perpendicular to it
    axis = int(np.argmin(np.abs(normal)))
    e = np.zeros(3)
    e[axis] = 1.0
    e -= normal[axis] * normal
    e /= np.sqrt(e[0] ** 2 + e[1] ** 2 + e[2] ** 2)
    frame[1, :] = e
    frame[2, 0] = normal[1] * e[2] - normal[2] * e[1]
    frame[2, 1] = normal[2] * e[0] - normal[0] * e[2]
    frame[2, 2] = normal[0] * e[1] - normal[1] * e[0]


@njit(cache=True)
def _build_kernel(tris, area_normal, leaf_size, order, nodes):
    """Median-split tree over ``tris`` (t, 3, 3) with area-weighted normals (t, 3); returns the
    node count. ``order`` (t,) is permuted into leaf order; ``nodes`` has >= 2t - 1 rows."""
    t = order.shape[0]
    stack = np.empty((2 * _STACK, 3), np.int64)
    stack[0, 0], stack[0, 1], stack[0, 2] = 0, 0, t
    top, count = 1, 1
    centroid = np.empty((t, 3))
    for r in range(t):
        for c in range(3):
            centroid[r, c] = (tris[r, 0, c] + tris[r, 1, c] + tris[r, 2, c]) / 3.0
    cmin, cmax, normal, frame = np.empty(3), np.empty(3), np.empty(3), np.empty((3, 3))
    while top > 0:
        top -= 1
        node, start, end = stack[top, 0], stack[top, 1], stack[top, 2]
        row = nodes[node]
        row[0:3], row[3:6] = np.inf, -np.inf
        cmin[:], cmax[:], normal[:] = np.inf, -np.inf, 0.0
        for i in range(start, end):
            r = order[i]
            for c in range(3):
                normal[c] += area_normal[r, c]
                cmin[c] = min(cmin[c], centroid[r, c])
                cmax[c] = max(cmax[c], centroid[r, c])
                for v in range(3):
                    row[c] = min(row[c], tris[r, v, c])
                    row[3 + c] = max(row[3 + c], tris[r, v, c])
        # the oriented box's first axis is the mean normal: thin where the surface is smooth
        norm = np.sqrt(normal[0] ** 2 + normal[1] ** 2 + normal[2] ** 2)
        if norm > 0.0:
            normal /= norm
        else:
            normal[:] = 0.0, 0.0, 1.0
        _frame_kernel(normal, frame)
        for k in range(3):
            low, high = np.inf, -np.inf
            for i in range(start, end):
                r = order[i]
                for v in range(3):
                    s = frame[k, 0] * tris[r, v, 0] + frame[k, 1] * tris[r, v, 1]
                    s += frame[k, 2] * tris[r, v, 2]
                    low, high = min(low, s), max(high, s)
            c = _FRAME + 5 * k
            row[c], row[c + 1], row[c + 2] = frame[k, 0], frame[k, 1], frame[k, 2]
            row[c + 3], row[c + 4] = low, high
        if end - start <= leaf_size:
            row[NODE_FIRST], row[NODE_COUNT] = start, end - start
            continue
        axis = int(np.argmax(cmax - cmin))
        mid = (start + end) // 2
        _select_kernel(order, centroid, axis, start, end, mid)
        row[NODE_FIRST], row[NODE_COUNT] = count, 0
        stack[top, 0], stack[top, 1], stack[top, 2] = count + 1, mid, end
        stack[top + 1, 0], stack[top + 1, 1], stack[top + 1, 2] = count, start, mid
        top += 2
        count += 2
    return count


def _records(vertices: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Triangle records (t, 10, 3) from vertices (t, 3, 3) and float32 normals (t, 7, 3)."""
    return np.ascontiguousarray(np.concatenate([vertices, normals.astype(float)], axis=1))


def _unit(vectors: np.ndarray) -> np.ndarray:
    norm = np.linalg.norm(vectors, axis=-1, keepdims=True)
    return vectors / np.where(norm > 0.0, norm, 1.0)


def _angle(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return np.arctan2(np.linalg.norm(np.cross(u, v), axis=-1), np.einsum("ij,ij->i", u, v))


def _vertex_ids(triangles: np.ndarray) -> np.ndarray:
    """Ids (t, 3) of the vertices, equal for bitwise equal coordinates (-0.0 as 0.0)."""
    flat = np.ascontiguousarray(triangles.reshape(-1, 3) + 0.0)
    keys = flat.view(np.dtype((np.void, flat.dtype.itemsize * 3))).ravel()
    return np.unique(keys, return_inverse=True)[1].reshape(-1, 3).astype(np.int64)


def build_index(triangles: np.ndarray, leaf_size: int = LEAF_SIZE) -> MeshIndex:
    """Build the index of a mesh.

    Args:
        triangles: The mesh, shape (T, 3, 3), mm.
        leaf_size: Most triangles a leaf (>= 1).

    Returns:
        The :class:`MeshIndex`; its arrays are read-only.
    """
    triangles = np.ascontiguousarray(triangles, dtype=float)
    a, b, c = triangles[:, 0], triangles[:, 1], triangles[:, 2]
    cross = np.cross(b - a, c - a)
    area2 = np.linalg.norm(cross, axis=1)
    longest2 = np.max([np.sum((b - a) ** 2, 1), np.sum((c - a) ** 2, 1),
                       np.sum((c - b) ** 2, 1)], axis=0)  # fmt: skip
    kept = np.flatnonzero(area2 > DEGENERATE_RELATIVE_AREA * longest2)
    tris = triangles[kept]
    face = cross[kept] / area2[kept, None]
    # topology of the kept triangles (the mesh the index answers for)
    ids = _vertex_ids(tris) if len(tris) else np.zeros((0, 3), np.int64)
    nv = int(ids.max()) + 1 if len(ids) else 1
    edge_keys = np.stack(
        [np.minimum(ids[:, i], ids[:, j]) * nv + np.maximum(ids[:, i], ids[:, j])
         for i, j in _EDGES], axis=1
    )  # fmt: skip
    unique_edges, edge_row, edge_uses = np.unique(edge_keys, return_inverse=True,
                                                  return_counts=True)  # fmt: skip
    edge_row = edge_row.reshape(-1, 3)
    open_edges = int(np.count_nonzero(edge_uses != 2))
    # pseudo-normals: vertices weighted by the incident angles, edges by their two faces (B&A)
    ta, tb, tc = tris[:, 0], tris[:, 1], tris[:, 2]
    angles = (_angle(tb - ta, tc - ta), _angle(tc - tb, ta - tb), _angle(ta - tc, tb - tc))
    vertex_sum = np.zeros((nv, 3))
    for k in range(3):
        for axis in range(3):
            vertex_sum[:, axis] += np.bincount(ids[:, k], angles[k] * face[:, axis], nv)
    edge_sum = np.zeros((len(unique_edges), 3))
    for k in range(3):
        for axis in range(3):
            edge_sum[:, axis] += np.bincount(edge_row[:, k], face[:, axis], len(unique_edges))
    vertex_normal = _unit(vertex_sum[ids])
    edge_normal = _unit(edge_sum[edge_row])
    # orientation: a closed mesh oriented inwards has a negative signed volume
    inward = bool(np.einsum("ij,ij->", ta, np.cross(tb, tc)) < 0.0)
    if inward:
        face, edge_normal, vertex_normal = -face, -edge_normal, -vertex_normal
    # the tree
    order = np.arange(len(tris), dtype=np.int64)
    size = max(2 * len(tris) - 1, 1)
    nodes = np.zeros((size, NODE_COLUMNS))
    count = 0
    if len(tris):
        count = _build_kernel(tris, cross[kept], max(1, int(leaf_size)), order, nodes)
    normals = np.concatenate([face[:, None], edge_normal, vertex_normal], axis=1)
    arrays = BVHArrays(
        _records(tris[order], normals[order].astype(np.float32)), kept[order].astype(np.int32),
        nodes[:count].copy(),
    )  # fmt: skip
    for array in arrays:
        array.setflags(write=False)
    return MeshIndex(arrays, len(triangles) - len(kept), open_edges, inward)


def build_point_index(points: np.ndarray, leaf_size: int = LEAF_SIZE) -> MeshIndex:
    """Build the index of a point cloud: each point a triangle with three equal vertices (its
    closest point is the point itself), no normals (a cloud is never signed by them).

    Args:
        points: The points, shape (p, 3), mm.
        leaf_size: Most points a leaf (>= 1).
    """
    tris = np.ascontiguousarray(np.repeat(np.asarray(points, dtype=float)[:, None], 3, axis=1))
    order = np.arange(len(tris), dtype=np.int64)
    nodes = np.zeros((max(2 * len(tris) - 1, 1), NODE_COLUMNS))
    count = 0
    if len(tris):
        count = _build_kernel(tris, np.zeros((len(tris), 3)), max(1, int(leaf_size)), order,
                              nodes)  # fmt: skip
    none = np.zeros((len(tris), TRIANGLE_ROWS - 3, 3), np.float32)
    arrays = BVHArrays(_records(tris[order], none), order.astype(np.int32), nodes[:count].copy())
    for array in arrays:
        array.setflags(write=False)
    return MeshIndex(arrays, 0, 0, False)


def check_index(index: MeshIndex, triangles: np.ndarray, same_triangles: bool = True) -> bool:
    """Whether ``index`` is consistent with ``triangles`` (T, 3, 3): array shapes that fit,
    child and leaf rows inside the arrays, and (``same_triangles``) the same triangles in its
    order."""
    arrays = index.arrays
    t, nodes = len(arrays.order), len(arrays.nodes)
    shapes_ok = (
        arrays.triangles.shape == (t, TRIANGLE_ROWS, 3)
        and arrays.nodes.shape == (nodes, NODE_COLUMNS) and t + index.degenerate == len(triangles)
        and (nodes >= 1) == (t >= 1)
    )  # fmt: skip
    if not shapes_ok:
        return False
    if t == 0:
        return True
    if arrays.order.min() < 0 or arrays.order.max() >= len(triangles):
        return False
    first, count = arrays.nodes[:, NODE_FIRST], arrays.nodes[:, NODE_COUNT]
    inner = count == 0
    if np.any(first < 0) or np.any(first[inner] + 1 >= nodes) or np.any(first[inner] <= 0):
        return False
    if np.any(first[~inner] + count[~inner] > t) or count.sum() != t:
        return False
    return not same_triangles or bool(
        np.array_equal(arrays.triangles[:, :3], triangles[arrays.order])
    )


def _digest(index: MeshIndex) -> str:
    """SHA-256 of the index's arrays, its triangles included: a cache whose arrays were not made
    from these very triangles does not match."""
    digest = hashlib.sha256()
    for array in index.arrays:
        digest.update(memoryview(np.ascontiguousarray(array)).cast("B"))
    digest.update(np.array([index.degenerate, index.open_edges, int(index.inward)]).tobytes())
    return digest.hexdigest()


def cache_path(mesh_path: str | Path) -> Path:
    """Where the index of ``mesh_path`` is cached: ``<mesh file>.contiplan-bvh.npz``."""
    mesh_path = Path(mesh_path)
    return mesh_path.with_name(mesh_path.name + CACHE_SUFFIX)


def read_cached_index(path: str | Path, key: str, triangles: np.ndarray) -> MeshIndex | None:
    """The index cached in ``path`` if it was written under ``key`` and made from ``triangles``
    (T, 3, 3) (its digest covers the triangles in leaf order and every array); ``None`` when
    there is none, it is unreadable, stale or inconsistent."""
    # a regular file under its cap, every member's size checked before it is loaded (safe_io)
    try:
        arrays_read, metadata = read_npz(path, "mesh index cache")
    except FileFormatError:
        return None
    if metadata.get("key") != key or set(arrays_read) != {"order", "normals", "nodes"}:
        return None
    order, normals, nodes = arrays_read["order"], arrays_read["normals"], arrays_read["nodes"]
    counts, digest = np.array(metadata.get("counts", ())), metadata.get("digest")
    if counts.shape != (3,) or counts.dtype.kind != "i" or not isinstance(digest, str):
        return None
    if (order.dtype, normals.dtype) != (np.int32, np.float32) or nodes.ndim != 2:
        return None
    if order.ndim != 1 or normals.shape != (len(order), TRIANGLE_ROWS - 3, 3):
        return None
    if len(order) and (order.min() < 0 or order.max() >= len(triangles)):
        return None
    arrays = BVHArrays(_records(triangles[order], normals), order, nodes.astype(float))
    index = MeshIndex(arrays, int(counts[0]), int(counts[1]), bool(counts[2]))
    # its triangles were just taken from the mesh: the digest compares them with the build's
    if not check_index(index, triangles, same_triangles=False) or _digest(index) != digest:
        return None
    for array in arrays:
        array.setflags(write=False)
    return index


def write_cached_index(path: str | Path, key: str, index: MeshIndex) -> bool:
    """Write ``index`` to ``path`` under ``key``, atomically; ``False`` (and nothing written)
    when the folder is not writable."""
    buffer = io.BytesIO()
    arrays = index.arrays
    metadata = {
        "key": key,
        "digest": _digest(index),
        "counts": [index.degenerate, index.open_edges, int(index.inward)],
    }
    # the vertices are re-made from the mesh file and `order`; the layout is safe_io.read_npz's
    np.savez(buffer, metadata=np.array(json.dumps(metadata)), order=arrays.order,
             normals=arrays.triangles[:, 3:].astype(np.float32), nodes=arrays.nodes)  # fmt: skip
    try:
        atomic_write_bytes(path, buffer.getvalue())
    except FileFormatError:
        return False
    return True
