"""Dataset outputs under hostile conditions: the output lock and chunks that are not this run's."""

from __future__ import annotations

import fcntl
import hashlib
import os
import shutil

import numpy as np
import pytest

from contiplan.cli import main
from contiplan.errors import ClusterError, InvalidInputError
from contiplan.learning import dataset as dataset_module
from contiplan.learning.dataset import OutputLock, generate_dataset, npz_bytes, read_npz


def _digest(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _interrupted(sim3, grid, seed, out, after_chunk=0):
    """Run 4 paths in chunks of 2 and stop once chunk ``after_chunk`` is saved."""

    def interrupt(index):
        if index == after_chunk:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        generate_dataset(sim3, 4, seed, out, grid=grid, chunk_paths=2, on_chunk=interrupt)


@pytest.fixture
def fresh(tmp_path, sim3, small_grid):
    """The reference file: seed 6, 4 paths, computed in one go."""
    return generate_dataset(sim3, 4, 6, tmp_path / "fresh.npz", grid=small_grid, chunk_paths=2)


def _counting(monkeypatch) -> list[tuple[int, int]]:
    computed: list[tuple[int, int]] = []
    original = dataset_module.compute_chunk

    def counting(spec, start, stop):
        computed.append((start, stop))
        return original(spec, start, stop)

    monkeypatch.setattr(dataset_module, "compute_chunk", counting)
    return computed


def test_a_second_run_on_a_locked_output_is_refused(tmp_path, sim3, small_grid, capsys):
    """While another run holds OUT.lock, a run refuses at once and creates nothing."""
    out = tmp_path / "d.npz"
    holder = OutputLock(out)
    holder.acquire()
    try:
        with pytest.raises(InvalidInputError, match=f"pid {os.getpid()}"):
            generate_dataset(sim3, 2, 0, out, grid=small_grid)
        status = main(["dataset", "--robot", "sim3", "--paths", "2", "--out", str(out)])
    finally:
        holder.release()
    err = capsys.readouterr().err.splitlines()
    assert status == 2 and len(err) == 1 and "another run" in err[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # the holder removed its lock file


def test_the_lock_of_a_dead_run_is_taken_over(tmp_path, sim3, small_grid, fresh):
    """A lock file that no process holds (its run died) does not block; it is cleaned up."""
    out = tmp_path / "d.npz"
    out.with_name("d.npz.lock").write_text("pid 999999999 on a-host-that-died\n")
    generate_dataset(sim3, 4, 6, out, grid=small_grid, chunk_paths=2)
    assert _digest(out) == _digest(fresh)
    assert not out.with_name("d.npz.lock").exists()


def test_the_lock_is_held_during_the_run_and_released_on_interruption(tmp_path, sim3, small_grid):
    """Mid-run the lock is taken (a flock on it fails); after an interruption it is free."""
    out = tmp_path / "d.npz"
    seen = []

    def probe(index):
        fd = os.open(out.with_name("d.npz.lock"), os.O_RDWR)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            seen.append("free")
        except BlockingIOError:
            seen.append("held")
        finally:
            os.close(fd)
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        generate_dataset(sim3, 4, 6, out, grid=small_grid, chunk_paths=2, on_chunk=probe)
    assert seen == ["held"]
    assert not out.with_name("d.npz.lock").exists()
    OutputLock(out).acquire()  # free again


def test_chunks_of_another_seed_are_recomputed_not_adopted(
    tmp_path, sim3, small_grid, fresh, monkeypatch
):
    """Chunks of a seed-5 run copied into a seed-6 run's folder: all recomputed, seed-6 bytes."""
    _interrupted(sim3, small_grid, 5, tmp_path / "five.npz", after_chunk=1)
    out = tmp_path / "six.npz"
    _interrupted(sim3, small_grid, 6, out, after_chunk=0)
    for chunk in (tmp_path / "five.npz.partial").glob("chunk_*.npz"):
        shutil.copy(chunk, tmp_path / "six.npz.partial" / chunk.name)
    computed = _counting(monkeypatch)
    generate_dataset(sim3, 4, 6, out, grid=small_grid, chunk_paths=2)
    assert computed == [(0, 2), (2, 4)]
    assert _digest(out) == _digest(fresh)


@pytest.mark.parametrize("damage", ["content", "columns", "range", "bytes"])
def test_an_edited_chunk_is_recomputed(tmp_path, sim3, small_grid, fresh, monkeypatch, damage):
    """Altered errors (label kept), a wrong column count, another range, garbage: recomputed."""
    out = tmp_path / "d.npz"
    _interrupted(sim3, small_grid, 6, out, after_chunk=1)
    chunk = tmp_path / "d.npz.partial" / "chunk_000000.npz"
    arrays, label = read_npz(chunk, "dataset chunk")
    if damage == "content":
        arrays["errors"] = arrays["errors"] * 0.5
    elif damage == "columns":
        arrays["errors"] = arrays["errors"][:, :-1]
    elif damage == "range":
        label = {**label, "start": 2, "stop": 4}
    chunk.write_bytes(b"PK\x03\x04garbage" if damage == "bytes" else npz_bytes(arrays, label))
    computed = _counting(monkeypatch)
    generate_dataset(sim3, 4, 6, out, grid=small_grid, chunk_paths=2)
    assert computed == [(0, 2)]
    assert _digest(out) == _digest(fresh)


def test_a_chunk_of_the_wrong_shape_from_a_worker_is_an_error(
    tmp_path, sim3, small_grid, monkeypatch
):
    """A worker that returns a chunk of the wrong shape is refused, not saved."""

    def broken(spec, start, stop):
        return {"c_path": np.zeros((1, 6)), "steps": np.zeros(1), "errors": np.zeros((1, 2))}

    monkeypatch.setattr(dataset_module, "compute_chunk", broken)
    with pytest.raises(ClusterError, match="wrong shapes"):
        generate_dataset(sim3, 2, 0, tmp_path / "d.npz", grid=small_grid, chunk_paths=2)
    assert not list((tmp_path / "d.npz.partial").glob("chunk_*"))
