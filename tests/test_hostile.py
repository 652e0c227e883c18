"""A corpus of hostile inputs (issue 16): every one ends with exit status 2, one line, nothing lost.

Each case runs ``contiplan.cli.main`` in this process under a wall-clock alarm (a FIFO that
blocked would fail the test instead of hanging it) and checks: exit status 2, exactly one line
on stderr starting with ``contiplan``, no traceback, and a folder snapshot (kind, inode, size,
mtime and, for small files, the bytes of every entry) identical before and after: nothing made,
replaced or removed. A few cases also run as real subprocesses, all at once, to check the same
from outside. The files are made here: FIFOs, device nodes (as root only), header bombs, edited
model metadata, deep JSON, huge numbers.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import signal
import socket
import stat
import struct
import subprocess
import sys
import threading
import zipfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from contiplan.cli import main
from contiplan.learning.dataset import ARRAY_NAMES, DATASET_FORMAT, best_of, npz_bytes, read_npz
from contiplan.learning.grid import IVGrid
from contiplan.learning.network import _arrays_digest, model_digest
from contiplan.learning.predict import shipped_model_files

CASE_SECONDS = 30  # generous: the machine running the suite may be loaded
PATH = "pcc:20,0,0,0,0.5,0"
TRACK = ["track", "--robot", "sim3", "--planner", "pahf", "--iv", "0,0,0", "--path", PATH]
IS_ROOT = hasattr(os, "geteuid") and os.geteuid() == 0


class _Timeout(BaseException):
    """Raised by the alarm: a case ran past its time (BaseException: nothing swallows it)."""


def _snapshot(folder: Path) -> dict[str, tuple]:
    """Kind, inode, size, mtime and (small files) a hash of every entry under ``folder``."""
    entries = {}
    for root, dirs, files in os.walk(folder):
        for name in dirs + files:
            path = Path(root) / name
            info = os.lstat(path)
            digest = None
            if stat.S_ISREG(info.st_mode) and info.st_size <= 1 << 16:
                digest = hashlib.sha256(path.read_bytes()).hexdigest()
            entries[str(path.relative_to(folder))] = (
                stat.S_IFMT(info.st_mode),
                info.st_ino,
                info.st_size,
                info.st_mtime_ns,
                digest,
            )
    return entries


def _run_refused(argv: list[str], folder: Path, capsys) -> str:
    """Run the CLI in process; assert the refusal contract; return the stderr line."""
    before = _snapshot(folder)
    capsys.readouterr()

    def alarm(signum, frame):
        raise _Timeout(f"{argv} ran more than {CASE_SECONDS} s")

    previous = signal.signal(signal.SIGALRM, alarm)
    signal.setitimer(signal.ITIMER_REAL, CASE_SECONDS)
    try:
        try:
            status = main(argv)
        except SystemExit as exc:  # argparse's own errors
            status = exc.code
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert status == 2, (argv, status, captured.err)
    assert len(lines) == 1 and lines[0].startswith("contiplan"), captured.err
    assert "Traceback" not in captured.err + captured.out
    assert _snapshot(folder) == before, "a refused command changed files"
    return lines[0]


# ---------------------------------------------------------------------------------------------
# the hostile files


def _write_npz(path: Path, arrays: dict[str, np.ndarray], metadata: dict) -> None:
    path.write_bytes(npz_bytes(arrays, metadata))


def _raw_npz(path: Path, members: dict[str, bytes]) -> None:
    with zipfile.ZipFile(path, "w") as archive:
        for name, data in members.items():
            archive.writestr(name, data)


def _npy(array: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    np.lib.format.write_array(buffer, np.asarray(array), allow_pickle=False)
    return buffer.getvalue()


def _models(d: Path) -> None:
    shipped = next(f for f in shipped_model_files() if f.name == "sim3.ivmodel.npz")
    arrays, metadata = read_npz(shipped, "model file")

    def signed(name: str, arrays: dict, metadata: dict) -> None:
        metadata = {**metadata, "sha256": model_digest(arrays, metadata)}
        _write_npz(d / name, arrays, metadata)

    _write_npz(d / "m_activation.npz", arrays, {**metadata, "activation": "relu"})
    proto2 = {"name": "proto2", "segments": [
        {"length_min": 105.0, "length_max": 170.0, "theta_max": np.pi, "radius": 5.0},
        {"length_min": 170.0, "length_max": 245.0, "theta_max": np.pi, "radius": 5.0}]}  # fmt: skip
    _write_npz(d / "m_relabelled.npz", arrays, {**metadata, "robot": proto2})
    signed("m_robot_null.npz", arrays, {**metadata, "robot": None})
    signed("m_robot_list.npz", arrays, {**metadata, "robot": [1, 2]})
    signed("m_grid_huge.npz", arrays, {**metadata, "grid": {
        "k_l": list(range(1, 101)), "theta_rot": [i / 100 for i in range(100)],
        "theta_y": [i / 100 for i in range(100)]}})  # fmt: skip
    signed("m_output.npz", arrays, {**metadata, "output": "mystery"})
    signed("m_step.npz", arrays, {**metadata, "step_mm": -1})
    signed("m_chain.npz", {**arrays, "W1": arrays["W1"][:, :-1]}, metadata)
    signed("m_extra.npz", {**arrays, "W9": np.zeros((2, 2))}, metadata)
    signed("m_int.npz", {**arrays, "b0": arrays["b0"].astype(np.int64)}, metadata)
    signed("m_scale.npz", {**arrays, "x_scale": np.zeros(6)}, metadata)
    signed("m_nan.npz", {**arrays, "W0": np.full_like(arrays["W0"], np.nan)}, metadata)
    # the checksum of contiplan 0.1, which covered the arrays only
    _write_npz(d / "m_old.npz", arrays, {**metadata, "sha256": _arrays_digest(arrays)})
    signed("m_good.npz", arrays, metadata)
    data = (d / "m_good.npz").read_bytes()
    (d / "m_truncated.npz").write_bytes(data[: len(data) // 2])
    bomb = _npy(np.zeros(2)).replace(b"(2,)", b"(1000000000000,)")
    members = {f"{k}.npy": _npy(v) for k, v in arrays.items()}
    members["metadata.npy"] = _npy(np.array(json.dumps(metadata)))
    _raw_npz(d / "m_bomb.npz", {**members, "W0.npy": bomb})
    header_2d = _npy(np.zeros((2, 2))).replace(b"(2, 2)", b"(6, 10000000)")
    _raw_npz(d / "m_bomb2.npz", {**members, "W0.npy": header_2d})
    pickled = io.BytesIO()
    np.lib.format.write_array(pickled, np.array([{"x": 1}], dtype=object), allow_pickle=True)
    _raw_npz(d / "m_pickle.npz", {**members, "W0.npy": pickled.getvalue()})
    _raw_npz(d / "m_no_meta.npz", {k: v for k, v in members.items() if k != "metadata.npy"})
    _raw_npz(d / "m_deep_meta.npz", {
        **members, "metadata.npy": _npy(np.array("[" * 100_000 + "]" * 100_000))})  # fmt: skip
    _raw_npz(d / "m_traversal.npz", {**members, "../W0.npy": members["W0.npy"]})
    (d / "m_text.npz").write_text("not a zip")


def _datasets(d: Path) -> None:
    grid = IVGrid(k_l=(0.0, 4.0), theta_rot=(0.0, np.pi), theta_y=(0.0, np.pi / 2, np.pi))
    ivs = grid.ivs()
    n, g = 4, len(ivs)
    errors = np.arange(n * g, dtype=float).reshape(n, g) + 1.0
    sim3 = {"name": "sim3", "segments": [
        {"length_min": 50.0, "length_max": 100.0, "theta_max": np.pi, "radius": 5.0},
        {"length_min": 60.0, "length_max": 120.0, "theta_max": np.pi, "radius": 5.0},
        {"length_min": 60.0, "length_max": 120.0, "theta_max": np.pi, "radius": 5.0}]}  # fmt: skip
    metadata = {"format": DATASET_FORMAT, "robot": sim3, "grid": grid.to_dict(), "n_paths": n,
                "seed": 0, "step_mm": 2.0, "samples_per_segment": 20}  # fmt: skip

    def dataset(name: str, errors: np.ndarray, **changes) -> None:
        index, iv_best, error_best = best_of(errors, ivs)
        arrays = {"c_path": np.ones((n, 6)), "steps": np.full(n, 10), "ivs": ivs,
                  "errors": errors, "best_index": index, "iv_best": iv_best,
                  "error_best": error_best}  # fmt: skip
        arrays.update(changes.pop("arrays", {}))
        _write_npz(d / name, {k: arrays[k] for k in ARRAY_NAMES if arrays[k] is not None},
                   {**metadata, **changes})  # fmt: skip

    dataset("d_nan.npz", np.full((n, g), np.nan))
    dataset("d_columns.npz", errors, arrays={"errors": errors[:, :-1]})
    dataset("d_rows.npz", errors, n_paths=5)
    dataset("d_best.npz", errors, arrays={"best_index": np.zeros(n, dtype=np.int64) + 1})
    dataset("d_negative.npz", -errors)
    dataset("d_robot.npz", errors, robot=None)
    dataset("d_format.npz", errors, format="other/1")
    dataset("d_missing.npz", errors, arrays={"steps": None})
    header = _npy(np.zeros((2, 2))).replace(b"(2, 2)", b"(4, 100000000000)")
    members = {f"{k}.npy": _npy(np.zeros(3)) for k in ARRAY_NAMES}
    members["errors.npy"] = header
    members["metadata.npy"] = _npy(np.array(json.dumps(metadata)))
    _raw_npz(d / "d_bomb.npz", members)


def _robots(d: Path) -> None:
    segment = "[[segment]]\nlength_min = 40\nlength_max = 80\n"
    texts = {
        "r_ints.toml": "segment = [1, 2]\n",
        "r_string.toml": 'segment = "x"\n',
        "r_table.toml": "[segment]\nlength_min = 40\nlength_max = 80\n",
        "r_value.toml": '[[segment]]\nlength_min = "a"\nlength_max = 80\n',
        "r_huge.toml": "[[segment]]\nlength_min = 40\nlength_max = 1e300\n",
        "r_inf.toml": "[[segment]]\nlength_min = 40\nlength_max = inf\n",
        "r_order.toml": "[[segment]]\nlength_min = 90\nlength_max = 80\n",
        "r_none.toml": "name = 'x'\n",
        "r_many.toml": segment * 100,
        "r_syntax.toml": "[[segment]\n",
        "r_deep.toml": "a = " + "[" * 100_000 + "]" * 100_000 + "\n",
        "r_unknown.toml": segment + "colour = 'red'\n",
    }
    texts["s_mesh_fifo.toml"] = 'safe_distance = 1\n[[mesh]]\nfile = "fifo.stl"\n'
    texts["s_deep.toml"] = "safe_distance = " + "[" * 100_000 + "]" * 100_000 + "\n"
    texts["s_huge.toml"] = "safe_distance = 1\n[[sphere]]\ncenter = [1e308, 0, 0]\nradius = 1\n"
    for name, text in texts.items():
        (d / name).write_text(text)
    (d / "r_binary.toml").write_bytes(b"\xff\xfe\x00\x01" * 10)


def _paths(d: Path) -> None:
    texts = {
        "p_1e300.csv": "0,0,170\n1e300,0,170\n",
        "p_inf.csv": "0,0,170\n1e400,0,170\n",
        "p_nan.csv": "0,0,170\nnan,0,170\n",
        "p_fields.csv": "0,0,170\n1,2\n",
        "p_words.csv": "0,0,170\na,b,c\n",
        "p_one.csv": "0,0,170\n",
        "p_start.csv": "5,0,170\n10,0,170\n",
        "p_far.csv": "0,0,170\n0,0,1e7\n",
        "p_long.csv": "0,0,170\n0,0,999999\n",
    }
    for name, text in texts.items():
        (d / name).write_text(text)
    (d / "p_binary.csv").write_bytes(b"\x00\xff" * 50)


def _results(d: Path, valid: dict) -> None:
    def variant(name: str, **changes) -> None:
        (d / name).write_text(json.dumps({**valid, **changes}))

    n_configs = len(valid["configs"])
    variant("x_huge.json", configs=[[1e308] * 9] * n_configs)
    variant("x_theta.json", configs=[[50, 60, 60, 0, 0, 0, 10, 0, 0]] * n_configs)
    variant("x_points.json", path_points=[[1e308, 0, 0]] * len(valid["path_points"]))
    variant("x_null.json", configs=[[None] * 9] * n_configs)
    variant("x_shape.json", configs=[[50, 60]] * n_configs)
    variant("x_robot.json", robot=None)
    variant("x_segments.json", robot={"segments": [{"length_min": -1, "length_max": 2}]})
    variant("x_format.json", format="other/1")
    variant("x_steps.json", deviation_mm=[1.0])
    variant("x_scene.json", scene={"safe_distance": 1, "sphere": [{"center": [1e308, 0, 0],
                                                                   "radius": 1}]})  # fmt: skip
    (d / "x_deep.json").write_text("[" * 100_000 + "]" * 100_000)
    (d / "x_deep_object.json").write_text('{"a":' * 100_000 + "1" + "}" * 100_000)
    (d / "x_nan.json").write_text(json.dumps(valid).replace('"step_mm": 2.0', '"step_mm": NaN'))
    (d / "x_bigint.json").write_text('{"format": "contiplan.track/1", "step_mm": 1' + "0" * 5000
                                     + "}")  # fmt: skip
    (d / "x_truncated.json").write_text(json.dumps(valid)[:100])
    (d / "x_list.json").write_text("[1, 2, 3]")
    (d / "x_binary.json").write_bytes(b"\xff" * 20)


@pytest.fixture(scope="module")
def corpus(tmp_path_factory) -> Path:
    """A folder of hostile files, one valid result and model, and the special files."""
    d = tmp_path_factory.mktemp("hostile")
    os.mkfifo(d / "fifo")
    os.mkfifo(d / "fifo.csv")
    os.mkfifo(d / "fifo.stl")
    (d / "folder").mkdir()
    (d / "keep.json").write_text("keep")
    (d / "link").symlink_to(d / "keep.json")
    (d / "link_fifo").symlink_to(d / "fifo")
    (d / "dangling").symlink_to(d / "nowhere.json")
    for name, size in (("big.toml", 2 << 20), ("big.csv", 65 << 20), ("big.json", 257 << 20)):
        with open(d / name, "wb") as stream:
            stream.truncate(size)  # sparse: costs no disk
    if IS_ROOT:
        try:
            os.mknod(d / "null_dev", stat.S_IFCHR | 0o666, os.makedev(1, 3))
            os.mknod(d / "zero_dev", stat.S_IFCHR | 0o666, os.makedev(1, 5))
        except OSError:
            pass
    assert main([*TRACK, "--out", str(d / "valid.json")]) == 0
    _results(d, json.loads((d / "valid.json").read_text()))
    _models(d)
    _datasets(d)
    _robots(d)
    _paths(d)
    return d


# ---------------------------------------------------------------------------------------------
# the cases: {d} is the corpus folder

_OUT = ["fifo", "folder", "link", "dangling", "link_fifo", "keep.json/below.json", ""]
_SPECIAL_IN = ["fifo", "folder", "link_fifo", "/dev/zero", "missing.toml"]
_DEVICES = ["null_dev", "zero_dev"]


def _cases() -> Iterator[tuple[str, list[str]]]:
    for out in _OUT:
        yield f"track-out-{out or 'empty'}", [*TRACK, "--out", f"{{d}}/{out}" if out else ""]
    for out in ("fifo", "folder", "link"):
        yield f"plot-out-{out}", ["plot", "{d}/valid.json", "--out", f"{{d}}/{out}"]
        yield f"animate-out-{out}", ["animate", "{d}/valid.json", "--out", f"{{d}}/{out}"]
        yield f"train-out-{out}", ["train", "{d}/d_nan.npz", "--out", f"{{d}}/{out}"]
        yield f"dataset-out-{out}", ["dataset", "--robot", "sim3", "--paths", "1", "--out",
                                     f"{{d}}/{out}"]  # fmt: skip
    for command in (["demo"], ["reproduce", "table2"]):
        for out in ("fifo", "keep.json", "link_fifo"):
            yield f"{command[0]}-out-{out}", [*command, "--out", f"{{d}}/{out}"]
    for source in _SPECIAL_IN:
        name = source.strip("/").replace("/", "-")
        path = source if source.startswith("/") else f"{{d}}/{source}"
        yield f"robot-{name}", [*TRACK[:2], path, *TRACK[3:], "--out", "{d}/new.json"]
        yield f"path-{name}", [*TRACK[:-1], path, "--out", "{d}/new.json"]
        yield f"obstacles-{name}", [*TRACK, "--obstacles", path, "--out", "{d}/new.json"]
        yield f"plot-{name}", ["plot", path, "--out", "{d}/new.png"]
        yield f"view-{name}", ["view", path]
        yield f"train-{name}", ["train", path, "--out", "{d}/new.npz"]
        yield f"evaluate-{name}", ["evaluate-model", path, "--paths", "1"]
    yield "path-fifo-csv", [*TRACK[:-1], "{d}/fifo.csv", "--out", "{d}/new.json"]
    yield "iv-model-fifo", [*TRACK[:5], "--path", PATH, "--iv-model", "{d}/fifo", "--out",
                            "{d}/new.json"]  # fmt: skip
    yield "scene-mesh-fifo", [*TRACK, "--obstacles", "{d}/s_mesh_fifo.toml", "--out",
                              "{d}/new.json"]  # fmt: skip
    yield "scene-deep", [*TRACK, "--obstacles", "{d}/s_deep.toml", "--out", "{d}/new.json"]
    yield "scene-huge", [*TRACK, "--obstacles", "{d}/s_huge.toml", "--out", "{d}/new.json"]
    yield "animate-fifo", ["animate", "{d}/fifo", "--out", "{d}/new.gif"]
    yield "robot-big", [*TRACK[:2], "{d}/big.toml", *TRACK[3:], "--out", "{d}/new.json"]
    yield "path-big", [*TRACK[:-1], "{d}/big.csv", "--out", "{d}/new.json"]
    yield "plot-big", ["plot", "{d}/big.json", "--out", "{d}/new.png"]
    # sizes and numbers
    for step in ("1e-9", "1e-300", "0", "-1", "nan", "inf", "5e-324"):
        yield f"step-{step}", [*TRACK, "--step", step, "--out", "{d}/new.json"]
    for name in ("1e300", "inf", "nan", "fields", "words", "one", "start", "far", "binary"):
        yield f"csv-{name}", [*TRACK[:-1], f"{{d}}/p_{name}.csv", "--out", "{d}/new.json"]
    yield "csv-long-step", [*TRACK[:-1], "{d}/p_long.csv", "--step", "0.5", "--out",
                            "{d}/new.json"]  # fmt: skip
    for spec in ("pcc:1e300,0,0", "pcc:1e7,0,0", "pcc:20,0,1e308", "pcc:", "pcc:1,2",
                 "pcc:-5,0,0", "pcc:nan,0,0", "pcc:0,0,0"):  # fmt: skip
        yield f"pcc-{spec[4:] or 'empty'}", [*TRACK[:-1], spec, "--out", "{d}/new.json"]
    for planner, param in (
        ("pso", "particles=1000000000000000000"),
        ("pso", "particles=1000000"),
        ("pso", "iterations=1000000000000"),
        ("pso", "particles=1.5"),
        ("pso", "seed=-1"),
        ("fabrik", "max_iterations=1e300"),
        ("fabrik", "tolerance_mm=0"),
        ("jacobian", "max_iterations=1e12"),
        ("optimal", "starts=1000000000"),
        ("pahf-refine", "iterations=100000000"),
        ("pahf", "bogus=1"),
    ):
        yield f"param-{planner}-{param}", ["track", "--robot", "sim3", "--planner", planner,
                                           "--path", PATH, "--param", param, "--out",
                                           "{d}/new.json"]  # fmt: skip
    for paths in ("1000000000000", "100000", "0", "-5"):
        yield f"dataset-paths-{paths}", ["dataset", "--robot", "sim3", "--paths", paths, "--out",
                                         "{d}/new.npz"]  # fmt: skip
    yield "dataset-workers-0", ["dataset", "--robot", "sim3", "--paths", "1", "--workers", "0",
                                "--out", "{d}/new.npz"]  # fmt: skip
    yield "dataset-scheduler-http", ["dataset", "--robot", "sim3", "--paths", "1", "--scheduler",
                                     "http://x", "--out", "{d}/new.npz"]  # fmt: skip
    yield "evaluate-paths", ["evaluate-model", "{d}/m_good.npz", "--paths", "1000000000000"]
    # IVs
    for iv in ("1e308,0,0", "0,1e308,0", "0,0,-1e308", "nan,0,0", "1,2", "abc", "-1,0,0", ""):
        yield f"iv-{iv or 'empty'}", [*TRACK[:5], f"--iv={iv}", "--path", PATH, "--out",
                                      "{d}/new.json"]  # fmt: skip
    # --param iv=a,b,c gives an IV like --iv does; bad ones are refused the same way
    for param in ("iv=abc", "iv=123", "iv=1,2", "iv=-1,0,0", "iv=1e308,0,0", "iv=nan,0,0",
                  "iv=true"):  # fmt: skip
        yield f"param-{param}", [*TRACK[:5], "--path", PATH, "--param", param, "--out",
                                 "{d}/new.json"]  # fmt: skip
    yield "param-iv-and-iv", [*TRACK[:5], "--iv", "0,0,0", "--path", PATH, "--param", "iv=1,2,3",
                              "--out", "{d}/new.json"]  # fmt: skip
    # robots
    for name in ("ints", "string", "table", "value", "huge", "inf", "order", "none", "many",
                 "syntax", "deep", "unknown", "binary"):  # fmt: skip
        yield f"toml-{name}", [*TRACK[:2], f"{{d}}/r_{name}.toml", *TRACK[3:], "--out",
                               "{d}/new.json"]  # fmt: skip
    # models, through track and evaluate-model
    for name in ("activation", "relabelled", "robot_null", "robot_list", "grid_huge", "output",
                 "step", "chain", "extra", "int", "scale", "nan", "old", "truncated", "bomb",
                 "bomb2", "pickle", "no_meta", "deep_meta", "traversal", "text"):  # fmt: skip
        yield f"model-{name}", [*TRACK[:5], "--path", PATH, "--iv-model", f"{{d}}/m_{name}.npz",
                                "--out", "{d}/new.json"]  # fmt: skip
    for name in ("activation", "relabelled", "robot_null", "bomb", "old"):
        yield f"evaluate-{name}", ["evaluate-model", f"{{d}}/m_{name}.npz", "--paths", "1"]
    yield "relabelled-on-proto2", ["track", "--robot", "proto2", "--planner", "pahf", "--path",
                                   "pcc:20,0,0,0,0.5,0", "--iv-model", "{d}/m_relabelled.npz",
                                   "--out", "{d}/new.json"]  # fmt: skip
    # datasets
    for name in ("nan", "columns", "rows", "best", "negative", "robot", "format", "missing",
                 "bomb"):  # fmt: skip
        yield f"train-{name}", ["train", f"{{d}}/d_{name}.npz", "--out", "{d}/new.npz"]
    # viz
    for dpi in ("0", "-5", "nan", "1e5", "inf"):
        yield f"plot-dpi-{dpi}", ["plot", "{d}/valid.json", "--dpi", dpi, "--out", "{d}/new.png"]
        yield f"animate-dpi-{dpi}", ["animate", "{d}/valid.json", "--dpi", dpi, "--out",
                                     "{d}/new.gif"]  # fmt: skip
    for name in ("huge", "theta", "points", "null", "shape", "robot", "segments", "format",
                 "steps", "scene", "deep", "deep_object", "nan", "bigint", "truncated", "list",
                 "binary"):  # fmt: skip
        yield f"plot-{name}", ["plot", f"{{d}}/x_{name}.json", "--out", "{d}/new.png"]
    for name in ("huge", "deep", "points", "deep_object"):
        yield f"animate-{name}", ["animate", f"{{d}}/x_{name}.json", "--out", "{d}/new.gif"]
        yield f"view-{name}", ["view", f"{{d}}/x_{name}.json"]
    yield "animate-frames", ["animate", "{d}/valid.json", "--max-frames", "1", "--out",
                             "{d}/new.gif"]  # fmt: skip
    yield "animate-fps", ["animate", "{d}/valid.json", "--fps", "nan", "--out", "{d}/new.gif"]
    yield "animate-suffix", ["animate", "{d}/valid.json", "--out", "{d}/new.exe"]
    # argument parsing
    yield "no-command", []
    yield "unknown-command", ["fly"]
    yield "track-missing-out", TRACK
    yield "paths-not-int", ["dataset", "--robot", "sim3", "--paths", "1e3", "--out", "{d}/n.npz"]


CASES = dict(_cases())


def test_the_corpus_is_large_enough():
    """The issue asks for at least 100 hostile inputs."""
    assert len(CASES) >= 100


@pytest.mark.parametrize("name", sorted(CASES))
def test_hostile_input_is_refused(name, corpus, capsys):
    """Exit status 2, one stderr line, no traceback, nothing changed, in bounded time."""
    if name.startswith(("plot", "animate")):
        pytest.importorskip("matplotlib")
    argv = [arg.replace("{d}", str(corpus)) for arg in CASES[name]]
    _run_refused(argv, corpus, capsys)


@pytest.mark.skipif(not IS_ROOT, reason="device nodes can be made only as root")
@pytest.mark.parametrize("device", _DEVICES)
@pytest.mark.parametrize("role", ["out", "robot", "path", "model", "result"])
def test_device_nodes_are_neither_read_nor_replaced(device, role, corpus, capsys):
    """A character device (a copy of /dev/null or /dev/zero) as output or as any input."""
    node = corpus / device
    if not node.exists():
        pytest.skip("mknod not permitted here")
    argv = {
        "out": [*TRACK, "--out", str(node)],
        "robot": [*TRACK[:2], str(node), *TRACK[3:], "--out", str(corpus / "new.json")],
        "path": [*TRACK[:-1], str(node), "--out", str(corpus / "new.json")],
        "model": [
            *TRACK[:5],
            "--path",
            PATH,
            "--iv-model",
            str(node),
            "--out",
            str(corpus / "new.json"),
        ],
        "result": ["plot", str(node), "--out", str(corpus / "new.png")],
    }[role]
    _run_refused(argv, corpus, capsys)
    assert stat.S_ISCHR(os.lstat(node).st_mode)


def test_a_symlinked_output_leaves_link_and_target_alone(corpus, capsys):
    """The link rule: an output that is a symlink is refused, its target keeps its bytes."""
    line = _run_refused([*TRACK, "--out", str(corpus / "link")], corpus, capsys)
    assert "symbolic link" in line
    assert (corpus / "keep.json").read_text() == "keep"


def test_relabelled_and_edited_models_name_the_checksum(corpus, capsys):
    """Edited metadata fails the checksum; the old arrays-only scheme is named as such."""
    for name, expected in (("activation", "checksum"), ("relabelled", "checksum"),
                           ("old", "old checksum"), ("robot_null", "robot")):  # fmt: skip
        argv = [*TRACK[:5], "--path", PATH, "--iv-model", str(corpus / f"m_{name}.npz"),
                "--out", str(corpus / "new.json")]  # fmt: skip
        assert expected in _run_refused(argv, corpus, capsys)


def test_the_re_signed_shipped_model_still_gives_the_readme_figure(tmp_path, capsys):
    """Path1 with the shipped sim3 model's IV: Error_path 4.452 mm, as the README states."""
    out = tmp_path / "r.json"
    args = ["track", "--robot", "sim3", "--planner", "pahf", "--out", str(out)]
    assert main([*args, "--path", "pcc:60,0,0,0,1.2566370614,0"]) == 0
    data = json.loads(out.read_text())
    assert data["planner"]["params"]["iv_source"] == "model:sim3.ivmodel.npz"
    assert round(data["error_mm"], 3) == 4.452


# ---------------------------------------------------------------------------------------------
# a Dask "scheduler" that never answers or answers garbage


class _FakeScheduler:
    """A TCP server on 127.0.0.1 that accepts connections and sends ``reply`` (maybe nothing)."""

    def __init__(self, reply: bytes, close: bool = False) -> None:
        self.server = socket.create_server(("127.0.0.1", 0))
        self.port = self.server.getsockname()[1]
        self.reply, self.close = reply, close
        self.connections: list[socket.socket] = []
        threading.Thread(target=self._serve, daemon=True).start()

    def _serve(self) -> None:
        while True:
            try:
                connection, _ = self.server.accept()
            except OSError:
                return
            self.connections.append(connection)
            if self.reply:
                connection.sendall(self.reply)
            if self.close:
                connection.close()

    def shutdown(self) -> None:
        self.server.close()
        for connection in self.connections:
            connection.close()


@pytest.mark.parametrize(
    ("reply", "close"),
    [
        (b"", False),  # accepts, never answers
        (struct.pack("Q", 10**12), False),  # announces a terabyte
        (b"garbage!" * 8, False),
        (struct.pack("QQQ", 16, 2, 5), False),  # frame lengths that do not add up
        (b"", True),  # accepts and hangs up
    ],
    ids=["silent", "terabyte", "garbage", "frames", "hang-up"],
)
def test_a_fake_dask_scheduler_is_an_error_within_the_timeout(reply, close, corpus, capsys):
    """Whatever the peer does, the handshake ends within the 5 s timeout (+ slack) with one line."""
    pytest.importorskip("distributed")
    fake = _FakeScheduler(reply, close)
    try:
        argv = ["dataset", "--robot", "sim3", "--paths", "1", "--out",
                str(corpus / "new.npz"), "--scheduler", f"tcp://127.0.0.1:{fake.port}"]  # fmt: skip
        line = _run_refused(argv, corpus, capsys)
    finally:
        fake.shutdown()
    assert "scheduler" in line


# ---------------------------------------------------------------------------------------------
# the same, from outside: real processes, all started at once

_SUBPROCESS_CASES = ["robot-fifo", "path-fifo-csv", "robot-dev-zero", "model-bomb", "plot-deep",
                     "step-1e-9", "track-out-fifo", "toml-ints"]  # fmt: skip


@pytest.fixture(scope="module")
def processes(corpus) -> dict[str, subprocess.CompletedProcess]:
    """Every subprocess case run with ``python -m contiplan.cli``, in parallel, with a timeout."""
    before = _snapshot(corpus)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    started = {
        name: subprocess.Popen(
            [
                sys.executable,
                "-m",
                "contiplan.cli",
                *[arg.replace("{d}", str(corpus)) for arg in CASES[name]],
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
        )
        for name in _SUBPROCESS_CASES
    }
    done = {}
    for name, process in started.items():
        try:
            out, err = process.communicate(timeout=120)
        except subprocess.TimeoutExpired:
            process.kill()
            out, err = process.communicate()
            err += "\n(timed out)"
        done[name] = subprocess.CompletedProcess(process.args, process.returncode, out, err)
    assert _snapshot(corpus) == before
    return done


@pytest.mark.parametrize("name", _SUBPROCESS_CASES)
def test_hostile_input_in_a_real_process(name, processes):
    """The process exits 2 with one stderr line and no traceback."""
    result = processes[name]
    assert result.returncode == 2, result.stderr
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("contiplan"), result.stderr
