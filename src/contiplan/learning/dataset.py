"""IV datasets (paper 2.2.2, Eq. 12): random paths, the error of every grid IV, the best IV.

``generate_dataset`` draws ``n_paths`` random PCC paths (:mod:`contiplan.learning.sampling`),
runs PAHF along each for every IV of the grid (:mod:`contiplan.learning.tracking`) and keeps
``IV_best``, the IV of lowest ``Error_path``. Work is done in chunks of consecutive paths; each
finished chunk is saved at once in ``OUT.partial/``, so an interrupted run started again with the
same arguments continues where it stopped. At the end the chunks are assembled into one ``.npz``
file written atomically with a fixed zip layout, so the same arguments always give the same
bytes, however the work was split (one process, K processes, a Dask cluster, or resumed).

While a run owns an output it holds an exclusive lock on ``OUT.lock`` (``flock``; the kernel
drops it when the process ends, so the lock of a run that died is free again, and the leftover
file is reused); a second run on the same output is refused with a clear error. Every chunk
records the run's settings (a digest) and a SHA-256 of its arrays; a chunk that does not match
(another run's, edited, damaged) is computed again, never adopted. See docs/robustness.md.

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

import hashlib
import io
import json
import os
import shutil
import socket
import struct
import threading
import time
import zipfile
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path as FilePath
from typing import Any

import numpy as np

from contiplan.errors import (
    ClusterError,
    ContiplanError,
    FileFormatError,
    InvalidInputError,
    MissingDependencyError,
    RobotError,
)
from contiplan.kinematics.robot import Robot
from contiplan.learning.grid import IVGrid
from contiplan.learning.sampling import DATASET_STREAM, PathRanges, sample_paths
from contiplan.learning.tracking import grid_errors
from contiplan.metrics import SAMPLES_PER_SEGMENT
from contiplan.paths.path import DEFAULT_STEP_MM, Path, check_step
from contiplan.safe_io import (
    ArrayHeader,
    NpzCheck,
    atomic_write_bytes,
    atomic_write_text,
    check_output_dir,
    check_output_file,
    parse_json,
    read_input_text,
)
from contiplan.safe_io import read_npz as safe_read_npz

DATASET_FORMAT = "contiplan.ivdataset/1"
CHUNK_PATHS = 16
# Most paths of a dataset, and most cells of its error table (paths x grid IVs: 800 MB of
# float64), both checked before anything is computed or allocated.
MAX_DATASET_PATHS = 1_000_000
MAX_DATASET_CELLS = 100_000_000
ARRAY_NAMES = ("c_path", "steps", "ivs", "errors", "best_index", "iv_best", "error_best")
# A fixed date for every zip member keeps files byte-identical between runs.
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)


def robot_from_dict(data: dict[str, Any], name: str = "robot") -> Robot:
    """A robot from ``Robot.to_dict()`` output (as stored in dataset and model metadata);
    :meth:`Robot.from_dict` with its errors as FileFormatError (the metadata is a file's)."""
    if not isinstance(data, dict):
        raise FileFormatError(f"not a robot description: {data!r:.60}")
    try:
        return Robot.from_dict(data, name=data.get("name", name))
    except RobotError as exc:
        raise FileFormatError(f"not a robot description: {exc}") from None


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
        if self.n_paths > MAX_DATASET_PATHS:
            raise InvalidInputError(
                f"the number of paths must be at most {MAX_DATASET_PATHS}, got {self.n_paths}"
            )
        if self.n_paths * self.grid.size > MAX_DATASET_CELLS:
            raise InvalidInputError(
                f"{self.n_paths} paths x {self.grid.size} grid IVs is more than the "
                f"{MAX_DATASET_CELLS} errors a dataset may hold"
            )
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


def _check_dataset_headers(headers: dict[str, ArrayHeader], metadata: dict[str, Any]) -> None:
    """Refuse a dataset whose array shapes (from the headers) do not fit its metadata."""
    if metadata.get("format") != DATASET_FORMAT:
        raise FileFormatError(f"not a contiplan IV dataset (format {metadata.get('format')!r:.60})")
    missing = [name for name in ARRAY_NAMES if name not in headers]
    if missing:
        raise FileFormatError(f"lacks array(s) {', '.join(missing)}")
    n = metadata.get("n_paths")
    try:
        g = IVGrid.from_dict(metadata.get("grid")).size
    except (InvalidInputError, AttributeError) as exc:
        raise FileFormatError(f"metadata grid: {exc}") from None
    if isinstance(n, bool) or not isinstance(n, int) or not 0 < n <= MAX_DATASET_PATHS:
        raise FileFormatError(f"metadata n_paths must be a count of paths, got {n!r:.60}")
    expected = {"c_path": (n, 6), "steps": (n,), "ivs": (g, 3), "errors": (n, g),
                "best_index": (n,), "iv_best": (n, 3), "error_best": (n,)}  # fmt: skip
    for name, shape in expected.items():
        if headers[name].shape != shape:
            raise FileFormatError(
                f"{name} has shape {headers[name].shape}; {n} paths x {g} grid IVs need {shape}"
            )


def load_dataset(path: str | os.PathLike) -> Dataset:
    """Read a dataset file; raises FileFormatError for a missing, corrupted or foreign file.

    Shapes are checked against the metadata before loading (``n_paths`` rows, one error
    column per grid IV); errors must be numbers or inf (never NaN), and the stored best IVs
    must be those of the errors.
    """
    arrays, metadata = read_npz(path, "dataset", _check_dataset_headers)
    errors = np.asarray(arrays["errors"], dtype=float)
    if np.isnan(errors).any() or np.any(errors < 0):
        raise FileFormatError(f"dataset {path}: errors must be non-negative numbers or inf")
    if not np.all(np.isfinite(np.asarray(arrays["c_path"], dtype=float))):
        raise FileFormatError(f"dataset {path}: c_path must be finite")
    best_index, _, _ = best_of(errors, np.asarray(arrays["ivs"], dtype=float))
    if not np.array_equal(best_index, arrays["best_index"]):
        raise FileFormatError(f"dataset {path}: best_index does not match the errors")
    try:
        robot_from_dict(metadata.get("robot"))
    except (ContiplanError, TypeError) as exc:
        raise FileFormatError(f"dataset {path}: metadata robot: {exc}") from None
    return Dataset(**{name: arrays[name] for name in ARRAY_NAMES}, metadata=metadata)


def _digest_json(value: Any) -> str:
    text = json.dumps(value, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def chunk_digest(arrays: dict[str, np.ndarray]) -> str:
    """SHA-256 of a chunk's arrays (names, dtypes, shapes and bytes, in name order)."""
    digest = hashlib.sha256()
    for name in sorted(arrays):
        array = np.ascontiguousarray(arrays[name])
        digest.update(f"{name}:{array.dtype.str}:{array.shape}".encode())
        digest.update(array.tobytes())
    return digest.hexdigest()


class OutputLock:
    """Exclusive ownership of a dataset output while a run writes it: ``OUT.lock`` (flock).

    The lock file holds the owner's process id and host for the message a second run gets.
    The kernel releases a ``flock`` when its process ends, however it ends, so a lock left by a
    dead run is simply free: the next run takes it over (the leftover file is reused). The
    file is removed on release; a run that opened a file someone removed meanwhile retries.
    """

    def __init__(self, out: FilePath) -> None:
        self.path = out.with_name(out.name + ".lock")
        self._fd: int | None = None

    def acquire(self) -> None:
        """Take the lock or raise InvalidInputError naming the run that holds it."""
        import fcntl

        check_output_file(self.path, "lock file")
        for _ in range(10):
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC,
                             0o666)  # fmt: skip
            except OSError as exc:
                raise FileFormatError(f"cannot lock {self.path}: {exc.strerror or exc}") from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                owner = os.pread(fd, 200, 0).decode("utf-8", "replace").strip()
                os.close(fd)
                raise InvalidInputError(
                    f"another run ({owner or 'unknown process'}) is writing this dataset "
                    f"(lock {self.path}); wait for it to finish or stop it"
                ) from None
            try:
                same = os.fstat(fd).st_ino == os.stat(self.path).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)  # the file was removed by its last owner while we opened it
        else:
            raise FileFormatError(f"cannot lock {self.path}: it keeps being replaced")
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"pid {os.getpid()} on {socket.gethostname()}\n".encode(), 0)
        self._fd = fd

    def release(self) -> None:
        """Remove the lock file and drop the lock (a no-op when not held)."""
        if self._fd is None:
            return
        try:
            self.path.unlink(missing_ok=True)
        finally:
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> OutputLock:
        self.acquire()
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


class _ChunkStore:
    """Finished chunks of an unfinished dataset, one ``.npz`` each, in ``OUT.partial/``.

    A chunk depends on the seed, robot, grid, step and its path indices only, not on the total
    number of paths, so a run may be resumed with another ``n_paths`` (to stop early or to
    extend): the settings compared leave ``n_paths`` out, and a chunk of the wrong size (the last
    one of a shorter run) is computed again. Each chunk's metadata holds the digest of those
    settings, its index and path range and the SHA-256 of its arrays; a chunk is used only when
    all of them match and its shapes fit the grid (else it is computed again).
    """

    def __init__(self, out: FilePath, spec: DatasetSpec, chunk_paths: int) -> None:
        self.folder = check_output_dir(out.with_name(out.name + ".partial"), "dataset folder")
        self.chunk_paths = chunk_paths
        self.grid_size = spec.grid.size
        settings = spec.metadata()
        settings.pop("n_paths")
        self.settings = {**settings, "chunk_paths": chunk_paths}
        self.settings_digest = _digest_json(self.settings)
        marker = self.folder / "settings.json"
        if marker.exists():
            try:
                stored = parse_json(read_input_text(marker, "dataset settings"), str(marker))
            except FileFormatError:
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

    def _shapes(self, size: int) -> dict[str, tuple[int, ...]]:
        return {"c_path": (size, 6), "steps": (size,), "errors": (size, self.grid_size)}

    def _label(self, index: int, start: int, stop: int) -> dict[str, Any]:
        return {"chunk": index, "start": start, "stop": stop, "settings": self.settings_digest}

    def load(self, index: int, start: int, stop: int) -> dict[str, np.ndarray] | None:
        """The chunk's arrays if the file is this run's chunk ``start..stop-1``, else None."""
        if not self.chunk_file(index).exists():
            return None
        label = self._label(index, start, stop)
        shapes = self._shapes(stop - start)

        def check(headers: dict[str, ArrayHeader], metadata: dict[str, Any]) -> None:
            found = {name: header.shape for name, header in headers.items()}
            if {k: metadata.get(k) for k in label} != label or found != shapes:
                raise FileFormatError("another run's chunk")

        try:
            arrays, metadata = read_npz(self.chunk_file(index), "dataset chunk", check)
        except FileFormatError:
            return None  # damaged, foreign or of another size: computed again
        if metadata.get("sha256") != chunk_digest(arrays):
            return None  # edited content
        return arrays

    def save(self, index: int, start: int, stop: int, arrays: dict[str, np.ndarray]) -> None:
        shapes = self._shapes(stop - start)
        if {name: np.shape(arrays.get(name)) for name in shapes} != shapes:
            raise ClusterError(f"chunk {index} came back with the wrong shapes")
        label = {**self._label(index, start, stop), "sha256": chunk_digest(arrays)}
        atomic_write_bytes(self.chunk_file(index), npz_bytes(arrays, label))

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


# Largest handshake a scheduler may send when probed, bytes (a real one sends about 200).
MAX_HANDSHAKE_BYTES = 1 << 20


def _read_exactly(sock: socket.socket, count: int, deadline: float) -> bytes:
    data = bytearray()
    while len(data) < count:
        left = deadline - time.monotonic()
        if left <= 0:
            raise TimeoutError("no complete answer in time")
        sock.settimeout(left)
        block = sock.recv(min(count - len(data), 65536))
        if not block:
            raise ConnectionError("the connection was closed")
        data += block
    return bytes(data)


def probe_scheduler(address: str, timeout_s: float) -> None:
    """Check that a ``tcp://`` address answers like a Dask scheduler, all within ``timeout_s``.

    A scheduler sends its handshake as soon as a connection is accepted: an 8-byte length,
    then a frame count, the frame lengths and the frames. This reads it with a deadline on the
    whole exchange and checks its structure (sizes bounded by :data:`MAX_HANDSHAKE_BYTES`)
    before anything is allocated from it, so a peer that never answers, or answers garbage,
    is an error and not a hang or a huge allocation. Other schemes are not probed.

    Raises:
        ClusterError: No connection, no answer in time, or an answer that is not a handshake.
    """
    if not address.startswith("tcp://"):
        return
    from distributed.comm.addressing import parse_host_port

    deadline = time.monotonic() + timeout_s
    try:
        host, port = parse_host_port(address[len("tcp://") :])
        with socket.create_connection((host, port), timeout=timeout_s) as sock:
            (total,) = struct.unpack("Q", _read_exactly(sock, 8, deadline))
            if not 8 <= total <= MAX_HANDSHAKE_BYTES:
                raise ValueError(f"a reply of {total} bytes")
            body = _read_exactly(sock, total, deadline)
            (frames,) = struct.unpack_from("Q", body)
            if not 1 <= frames <= 64 or 8 * (1 + frames) > total:
                raise ValueError(f"a reply claiming {frames} frames")
            lengths = struct.unpack_from(f"{frames}Q", body, 8)
            if 8 * (1 + frames) + sum(lengths) != total:
                raise ValueError("frame lengths that do not add up")
    except (OSError, TimeoutError) as exc:
        raise ClusterError(
            f"cannot connect to the Dask scheduler at {address} within {timeout_s:g} s: {exc}"
        ) from None
    except (ValueError, struct.error) as exc:
        raise ClusterError(f"{address} does not answer like a Dask scheduler ({exc})") from None


def connect_scheduler(address: str, timeout_s: float = 10.0) -> Any:
    """A ``distributed.Client`` connected to ``address`` within ``timeout_s`` (twice at most).

    The address is probed first (:func:`probe_scheduler`), then the client connects in a
    helper thread that is given ``timeout_s`` more: the whole handshake has a deadline.

    Raises:
        ClusterError: The scheduler cannot be reached or does not answer in time.
    """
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
    if not (isinstance(timeout_s, int | float) and 0 < timeout_s <= 3600):
        raise InvalidInputError(f"the connect timeout must be in (0, 3600] s, got {timeout_s!r}")
    probe_scheduler(address, timeout_s)
    outcome: dict[str, Any] = {}

    def connect() -> None:
        try:
            outcome["client"] = Client(address, timeout=timeout_s)
        except Exception as exc:  # reported to the caller below
            outcome["error"] = exc

    worker = threading.Thread(target=connect, name="dask-connect", daemon=True)
    worker.start()
    worker.join(2 * timeout_s)
    if worker.is_alive():
        raise ClusterError(f"the Dask scheduler at {address} did not answer in {timeout_s:g} s")
    if "error" in outcome:
        raise ClusterError(
            f"cannot connect to the Dask scheduler at {address}: {outcome['error']}"
        ) from None
    return outcome["client"]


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
    out = check_output_file(out, "dataset")
    check_output_dir(out.with_name(out.name + ".partial"), "dataset folder")
    with OutputLock(out):
        return _generate_locked(
            spec, out, workers=int(workers), scheduler=scheduler, chunk_paths=int(chunk_paths),
            progress=progress, on_chunk=on_chunk, connect_timeout_s=connect_timeout_s,
        )  # fmt: skip


def _generate_locked(
    spec: DatasetSpec,
    out: FilePath,
    *,
    workers: int,
    scheduler: str | None,
    chunk_paths: int,
    progress: bool,
    on_chunk: Callable[[int], None] | None,
    connect_timeout_s: float,
) -> FilePath:
    """:func:`generate_dataset` once the output's lock is held."""
    metadata = spec.metadata()
    if out.exists():
        try:
            if load_dataset(out).metadata == json.loads(json.dumps(metadata)):
                return out  # already complete
        except FileFormatError:
            pass
    if scheduler is not None:
        connect_scheduler(scheduler, connect_timeout_s).close()  # fail fast, before any work
    store = _ChunkStore(out, spec, chunk_paths)
    count = -(-spec.n_paths // store.chunk_paths)
    bounds = [(i, i * store.chunk_paths, min(spec.n_paths, (i + 1) * store.chunk_paths))
              for i in range(count)]  # fmt: skip
    chunks: dict[int, dict[str, np.ndarray]] = {}
    for index, start, stop in bounds:
        arrays = store.load(index, start, stop)
        if arrays is not None:
            chunks[index] = arrays
    todo = [b for b in bounds if b[0] not in chunks]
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
    ranges = {index: (start, stop) for index, start, stop in todo}
    try:
        for index, arrays in results:
            store.save(index, *ranges[index], arrays)
            chunks[index] = arrays
            if bar is not None:
                bar.update(ranges[index][1] - ranges[index][0])
            if on_chunk is not None:
                on_chunk(index)
    finally:
        if bar is not None:
            bar.close()
    arrays = {
        name: np.concatenate([chunks[i][name] for i in range(count)])
        for name in ("c_path", "steps", "errors")
    }
    ivs = spec.grid.ivs()
    best_index, iv_best, error_best = best_of(arrays["errors"], ivs)
    arrays.update(ivs=ivs, best_index=best_index, iv_best=iv_best, error_best=error_best)
    atomic_write_bytes(out, npz_bytes({name: arrays[name] for name in ARRAY_NAMES}, metadata))
    store.remove()
    return out
