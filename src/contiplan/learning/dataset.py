"""IV datasets (paper 2.2.2, Eq. 12): random paths, the error of every grid IV, the best IV.

``generate_dataset`` draws ``n_paths`` random PCC paths (:mod:`contiplan.learning.sampling`),
runs PAHF along each for every IV of the grid (:mod:`contiplan.learning.tracking`) and keeps
``IV_best``, the IV of lowest ``Error_path``. Work is done in chunks of consecutive paths; each
finished chunk is saved at once in ``OUT.partial/``, so an interrupted run started again with the
same arguments continues where it stopped. At the end the chunks are assembled into one ``.npz``
file written atomically with a fixed zip layout, so the same arguments always give the same
bytes, however the work was split (one process, K processes, a Dask cluster, or resumed).

Arrays of the ``.npz`` (``allow_pickle=False`` loads it; N paths, g grid IVs):

- ``c_path`` (N, 6): path parameters ``[L1, L2, phi1, phi2, theta1, theta2]``, mm and rad.
- ``steps`` (N,): number of path points ``p`` of each path.
- ``ivs`` (g, 3): the grid's IVs ``[k_L, theta_rot, theta_y]``.
- ``errors`` (N, g): ``Error_path`` in mm of every IV on every path; inf where PAHF stopped at
  a limit.
- ``best_index`` (N,): index into ``ivs`` of ``IV_best``; -1 when no IV completed the path.
- ``iv_best`` (N, 3): ``IV_best`` (NaN rows where ``best_index`` is -1).
- ``error_best`` (N,): ``Error_best`` (Eq. 12), mm (inf where ``best_index`` is -1).
- ``metadata``: a 0-d string, JSON: format, contiplan version, robot, grid, seed, ranges...
"""

from __future__ import annotations

import io
import json
import os
import shutil
import zipfile
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path as FilePath
from typing import Any

import numpy as np

from contiplan.errors import (
    ClusterError,
    FileFormatError,
    InvalidInputError,
    MissingDependencyError,
)
from contiplan.io import atomic_write_bytes, atomic_write_text
from contiplan.kinematics.robot import Robot, Segment
from contiplan.learning.grid import IVGrid
from contiplan.learning.sampling import DATASET_STREAM, PathRanges, sample_paths
from contiplan.learning.tracking import grid_errors
from contiplan.metrics import SAMPLES_PER_SEGMENT
from contiplan.paths.path import DEFAULT_STEP_MM, Path, check_step
from contiplan.safe_io import NpzCheck
from contiplan.safe_io import read_npz as safe_read_npz

DATASET_FORMAT = "contiplan.ivdataset/1"
CHUNK_PATHS = 16
ARRAY_NAMES = ("c_path", "steps", "ivs", "errors", "best_index", "iv_best", "error_best")
# A fixed date for every zip member keeps files byte-identical between runs.
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)


def robot_from_dict(data: dict[str, Any], name: str = "robot") -> Robot:
    """A robot from ``Robot.to_dict()`` output (as stored in dataset and model metadata)."""
    try:
        segments = tuple(Segment(**segment) for segment in data["segments"])
    except (KeyError, TypeError) as exc:
        raise FileFormatError(f"not a robot description: {exc}") from None
    return Robot(segments, name=data.get("name", name))


def robot_signature(robot: Robot) -> dict[str, Any]:
    """The robot's name and segment limits, JSON-ready (compared when loading data or models)."""
    return {"name": robot.name, **robot.to_dict()}


@dataclass(frozen=True)
class DatasetSpec:
    """What a dataset is made of; two runs with equal specs give identical files.

    Attributes:
        robot: The robot.
        n_paths: Number of random paths (> 0).
        seed: Seed of the path sampler (>= 0).
        grid: The IV grid.
        step_mm: Path step, mm.
        samples_per_segment: Backbone samples per segment of the metric.
    """

    robot: Robot
    n_paths: int
    seed: int
    grid: IVGrid
    step_mm: float = DEFAULT_STEP_MM
    samples_per_segment: int = SAMPLES_PER_SEGMENT

    def __post_init__(self) -> None:
        if isinstance(self.n_paths, bool) or int(self.n_paths) != self.n_paths:
            raise InvalidInputError(f"the number of paths must be an integer, got {self.n_paths}")
        if self.n_paths <= 0:
            raise InvalidInputError(f"the number of paths must be positive, got {self.n_paths}")
        if isinstance(self.seed, bool) or int(self.seed) != self.seed or self.seed < 0:
            raise InvalidInputError(f"the seed must be a non-negative integer, got {self.seed}")
        object.__setattr__(self, "n_paths", int(self.n_paths))
        object.__setattr__(self, "seed", int(self.seed))
        object.__setattr__(self, "step_mm", check_step(self.step_mm))

    def metadata(self) -> dict[str, Any]:
        """JSON-ready description stored in the file."""
        from contiplan import __version__

        return {
            "format": DATASET_FORMAT,
            "contiplan_version": __version__,
            "robot": robot_signature(self.robot),
            "grid": self.grid.to_dict(),
            "seed": self.seed,
            "n_paths": self.n_paths,
            "step_mm": self.step_mm,
            "samples_per_segment": self.samples_per_segment,
            "path_ranges": PathRanges.for_robot(self.robot).to_dict(),
            "sampler": "SeedSequence(seed, spawn_key=(0, index))",
        }


def compute_chunk(spec: DatasetSpec, start: int, stop: int) -> dict[str, np.ndarray]:
    """Paths ``start..stop-1`` of a dataset: parameters, step counts and grid errors.

    A plain top-level function so that worker processes and Dask workers can run it.
    """
    params = sample_paths(spec.robot, spec.seed, np.arange(start, stop), DATASET_STREAM)
    ivs = spec.grid.ivs()
    errors = np.empty((len(params), len(ivs)))
    steps = np.empty(len(params), dtype=np.int64)
    for row, c_path in enumerate(params):
        path = Path.from_pcc(spec.robot, c_path, spec.step_mm)
        steps[row] = len(path)
        errors[row] = grid_errors(spec.robot, path, ivs, spec.samples_per_segment)
    return {"c_path": params, "steps": steps, "errors": errors}


def best_of(errors: np.ndarray, ivs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(best_index (N,), iv_best (N, 3), error_best (N,))`` of an error table (N, g) (Eq. 12).

    Ties go to the first IV in grid order; rows without a finite error get -1, NaN, inf.
    """
    errors = np.asarray(errors, dtype=float)
    finite = np.isfinite(errors).any(axis=1)
    index = np.where(finite, np.argmin(np.where(np.isfinite(errors), errors, np.inf), axis=1), -1)
    iv_best = np.where(finite[:, None], ivs[np.maximum(index, 0)], np.nan)
    error_best = np.where(finite, errors[np.arange(len(errors)), np.maximum(index, 0)], np.inf)
    return index.astype(np.int64), iv_best, error_best


def npz_bytes(arrays: dict[str, np.ndarray], metadata: dict[str, Any]) -> bytes:
    """A deterministic ``.npz`` (deflated, fixed dates) of ``arrays`` plus a ``metadata`` JSON."""
    buffer = io.BytesIO()
    members = {**arrays, "metadata": np.array(json.dumps(metadata, sort_keys=True))}
    with zipfile.ZipFile(buffer, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        for name, array in members.items():
            info = zipfile.ZipInfo(f"{name}.npy", date_time=_ZIP_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            member = io.BytesIO()
            np.lib.format.write_array(member, np.asarray(array), allow_pickle=False)
            archive.writestr(info, member.getvalue())
    return buffer.getvalue()


def read_npz(
    path: str | os.PathLike, what: str, check: NpzCheck | None = None
) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Arrays and metadata of an ``.npz`` written by :func:`npz_bytes`; FileFormatError else.

    Every size is checked from the ``.npy`` headers before loading (see
    :func:`contiplan.safe_io.read_npz`); ``check`` compares the headers with the metadata.
    """
    return safe_read_npz(path, what, check)


@dataclass(frozen=True)
class Dataset:
    """A loaded IV dataset; see the module docstring for the arrays.

    Attributes:
        c_path: (N, 6) path parameters.
        steps: (N,) path points per path.
        ivs: (g, 3) grid IVs.
        errors: (N, g) errors, mm.
        best_index: (N,) index of ``IV_best`` or -1.
        iv_best: (N, 3) ``IV_best``.
        error_best: (N,) ``Error_best``, mm.
        metadata: The stored metadata.
    """

    c_path: np.ndarray
    steps: np.ndarray
    ivs: np.ndarray
    errors: np.ndarray
    best_index: np.ndarray
    iv_best: np.ndarray
    error_best: np.ndarray
    metadata: dict[str, Any]

    @property
    def robot(self) -> Robot:
        """The robot the dataset was made for."""
        return robot_from_dict(self.metadata["robot"])

    @property
    def grid(self) -> IVGrid:
        """The grid searched."""
        return IVGrid.from_dict(self.metadata["grid"])

    @property
    def feasible(self) -> np.ndarray:
        """(N,) whether some IV completed the path."""
        return self.best_index >= 0

    def edge_fraction(self) -> float:
        """Share of feasible paths whose ``IV_best`` sits on the grid's edge (largest k_L)."""
        feasible = self.feasible
        if not feasible.any():
            return float("nan")
        return float(self.grid.on_edge(self.iv_best[feasible]).mean())


def load_dataset(path: str | os.PathLike) -> Dataset:
    """Read a dataset file; raises FileFormatError for a missing, corrupted or foreign file."""
    arrays, metadata = read_npz(path, "dataset")
    if metadata.get("format") != DATASET_FORMAT:
        raise FileFormatError(
            f"{path} is not a contiplan IV dataset (format {metadata.get('format')!r})"
        )
    missing = [name for name in ARRAY_NAMES if name not in arrays]
    if missing:
        raise FileFormatError(f"dataset {path} lacks array(s) {', '.join(missing)}")
    n, g = arrays["errors"].shape if arrays["errors"].ndim == 2 else (-1, -1)
    if arrays["c_path"].shape != (n, 6) or arrays["ivs"].shape != (g, 3):
        raise FileFormatError(f"dataset {path} has inconsistent array shapes")
    return Dataset(**{name: arrays[name] for name in ARRAY_NAMES}, metadata=metadata)


class _ChunkStore:
    """Finished chunks of an unfinished dataset, one ``.npz`` each, in ``OUT.partial/``.

    A chunk depends on the seed, robot, grid, step and its path indices only, not on the total
    number of paths, so a run may be resumed with another ``n_paths`` (to stop early or to
    extend): the settings compared leave ``n_paths`` out, and a chunk of the wrong size (the last
    one of a shorter run) is computed again.
    """

    def __init__(self, out: FilePath, spec: DatasetSpec, chunk_paths: int) -> None:
        self.folder = out.with_name(out.name + ".partial")
        self.chunk_paths = chunk_paths
        settings = spec.metadata()
        settings.pop("n_paths")
        self.settings = {**settings, "chunk_paths": chunk_paths}
        marker = self.folder / "settings.json"
        if marker.exists():
            try:
                stored = json.loads(marker.read_text(encoding="utf-8"))
            except (OSError, ValueError):
                stored = None
            if isinstance(stored, dict):
                stored.pop("n_paths", None)
            if stored != json.loads(json.dumps(self.settings)):
                raise InvalidInputError(
                    f"{self.folder} holds an unfinished run with other settings; "
                    "rerun with the same arguments to resume it, or delete the folder"
                )
        else:
            atomic_write_text(marker, json.dumps(self.settings, sort_keys=True))

    def chunk_file(self, index: int) -> FilePath:
        return self.folder / f"chunk_{index:06d}.npz"

    def done(self, index: int, size: int) -> bool:
        if not self.chunk_file(index).exists():
            return False
        try:
            return len(self.load(index)["c_path"]) == size
        except (FileFormatError, KeyError):
            return False  # a damaged chunk is computed again

    def save(self, index: int, arrays: dict[str, np.ndarray]) -> None:
        atomic_write_bytes(self.chunk_file(index), npz_bytes(arrays, {"chunk": index}))

    def load(self, index: int) -> dict[str, np.ndarray]:
        arrays, _ = read_npz(self.chunk_file(index), "dataset chunk")
        return arrays

    def remove(self) -> None:
        shutil.rmtree(self.folder, ignore_errors=True)


ChunkResults = Iterator[tuple[int, dict[str, np.ndarray]]]


def _run_serial(spec: DatasetSpec, ranges: list[tuple[int, int, int]]) -> ChunkResults:
    for index, start, stop in ranges:
        yield index, compute_chunk(spec, start, stop)


def _run_processes(
    spec: DatasetSpec, ranges: list[tuple[int, int, int]], workers: int
) -> ChunkResults:
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    # spawn: numba and threads do not mix well with fork; workers load the JIT cache.
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
        futures = {pool.submit(compute_chunk, spec, start, stop): index
                   for index, start, stop in ranges}  # fmt: skip
        try:
            for future in as_completed(futures):
                yield futures[future], future.result()
        finally:
            for future in futures:
                future.cancel()


def connect_scheduler(address: str, timeout_s: float = 10.0) -> Any:
    """A ``distributed.Client`` connected to ``address``; ClusterError when it cannot connect."""
    try:
        from distributed import Client
    except ImportError:
        raise MissingDependencyError(
            "running on a Dask cluster needs the 'cluster' extra: pip install 'contiplan[cluster]'"
        ) from None
    if not address.startswith(("tcp://", "tls://", "inproc://", "ws://", "wss://")):
        raise InvalidInputError(
            f"scheduler address must look like tcp://HOST:PORT, got {address!r}"
        )
    try:
        return Client(address, timeout=timeout_s)
    except (OSError, TimeoutError, ValueError) as exc:
        raise ClusterError(f"cannot connect to the Dask scheduler at {address}: {exc}") from None


def _run_dask(
    spec: DatasetSpec, ranges: list[tuple[int, int, int]], address: str, timeout_s: float
) -> ChunkResults:
    from distributed import as_completed

    client = connect_scheduler(address, timeout_s)
    try:
        futures = {}
        for index, start, stop in ranges:
            future = client.submit(compute_chunk, spec, start, stop, pure=False)  # unique key
            futures[future] = index
        for future in as_completed(futures):
            try:
                result = future.result()
            except Exception as exc:  # a worker died or the task failed remotely
                raise ClusterError(f"a chunk failed on the cluster: {exc}") from None
            yield futures[future], result
    finally:
        client.close()


def generate_dataset(
    robot: Robot,
    n_paths: int,
    seed: int,
    out: str | os.PathLike,
    *,
    grid: IVGrid | None = None,
    step_mm: float = DEFAULT_STEP_MM,
    workers: int = 1,
    scheduler: str | None = None,
    chunk_paths: int = CHUNK_PATHS,
    progress: bool = False,
    on_chunk: Callable[[int], None] | None = None,
    connect_timeout_s: float = 5.0,
) -> FilePath:
    """Generate (or finish) an IV dataset and write it to ``out`` (see the module docstring).

    Args:
        robot: The robot.
        n_paths: Number of random paths.
        seed: Sampler seed.
        out: The ``.npz`` file to write.
        grid: IV grid; default :meth:`IVGrid.for_robot`.
        step_mm: Path step, mm.
        workers: Local worker processes (1: in this process).
        scheduler: Address ``tcp://HOST:PORT`` of a Dask scheduler; overrides ``workers``.
        chunk_paths: Paths per chunk (the unit of work and of resumption).
        progress: Show a progress bar (paths done).
        on_chunk: Called with each chunk index once it is saved.
        connect_timeout_s: How long to try reaching the scheduler, s.

    Returns:
        The path of the written file.
    """
    if isinstance(workers, bool) or int(workers) != workers or workers < 1:
        raise InvalidInputError(f"the number of workers must be a positive integer, got {workers}")
    if int(chunk_paths) != chunk_paths or chunk_paths < 1:
        raise InvalidInputError(f"chunk_paths must be a positive integer, got {chunk_paths}")
    spec = DatasetSpec(robot, n_paths, seed, grid or IVGrid.for_robot(robot), step_mm)
    out = FilePath(out)
    metadata = spec.metadata()
    if out.exists():
        try:
            if load_dataset(out).metadata == json.loads(json.dumps(metadata)):
                return out  # already complete
        except FileFormatError:
            pass
    if scheduler is not None:
        connect_scheduler(scheduler, connect_timeout_s).close()  # fail fast, before any work
    store = _ChunkStore(out, spec, int(chunk_paths))
    count = -(-spec.n_paths // store.chunk_paths)
    bounds = [(i, i * store.chunk_paths, min(spec.n_paths, (i + 1) * store.chunk_paths))
              for i in range(count)]  # fmt: skip
    todo = [b for b in bounds if not store.done(b[0], b[2] - b[1])]
    if scheduler is not None:
        results: Iterable = _run_dask(spec, todo, scheduler, connect_timeout_s)
    elif workers > 1 and len(todo) > 1:
        results = _run_processes(spec, todo, int(workers))
    else:
        results = _run_serial(spec, todo)
    bar = None
    if progress:
        from tqdm import tqdm

        done_paths = spec.n_paths - sum(stop - start for _, start, stop in todo)
        bar = tqdm(total=spec.n_paths, initial=done_paths, unit="path", desc="dataset",
                   mininterval=1.0)  # fmt: skip
    sizes = {index: stop - start for index, start, stop in todo}
    try:
        for index, arrays in results:
            store.save(index, arrays)
            if bar is not None:
                bar.update(sizes[index])
            if on_chunk is not None:
                on_chunk(index)
    finally:
        if bar is not None:
            bar.close()
    chunks = [store.load(i) for i in range(count)]
    arrays = {
        name: np.concatenate([c[name] for c in chunks]) for name in ("c_path", "steps", "errors")
    }
    ivs = spec.grid.ivs()
    best_index, iv_best, error_best = best_of(arrays["errors"], ivs)
    arrays.update(ivs=ivs, best_index=best_index, iv_best=iv_best, error_best=error_best)
    atomic_write_bytes(out, npz_bytes({name: arrays[name] for name in ARRAY_NAMES}, metadata))
    store.remove()
    return out
