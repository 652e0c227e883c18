"""docs/conventions.md against the code: its worked examples, its result-file fields, its anchors.

The examples are the fenced blocks tagged ``json conventions-example`` in the document; each is
recomputed by the code and, where the document gives the formula, by an independent numpy
transcription of it.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path as FilePath

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from contiplan.cli import main
from contiplan.kinematics.pcc import forward_kinematics, segment_transform
from contiplan.kinematics.robot import Robot, Segment, load_robot
from contiplan.metrics import deviations, tip_errors
from contiplan.obstacles.scene import Scene, Sphere
from contiplan.paths.path import load_path
from contiplan.planners.pahf import PAHF
from contiplan.planners.registry import make_planner

ROOT = FilePath(__file__).resolve().parents[1]
DOCUMENT = ROOT / "docs" / "conventions.md"
TEXT = DOCUMENT.read_text(encoding="utf-8")
EXAMPLE_BLOCK = re.compile(r"^```json conventions-example\n(.*?)^```", re.MULTILINE | re.DOTALL)
EXAMPLES = [json.loads(block) for block in EXAMPLE_BLOCK.findall(TEXT)]
# Rounding of the document's numbers (6 decimals).
DOC_TOL = 1e-6


def _examples(kind: str) -> list[dict]:
    found = [e for e in EXAMPLES if e["kind"] == kind]
    assert found, f"docs/conventions.md has no {kind} example"
    return found


def _ids(kind: str) -> list[str]:
    return [str(e["config"] if "config" in e else e.get("path")) for e in _examples(kind)]


def _robot(spec: object) -> Robot:
    if isinstance(spec, str):
        return load_robot(spec)
    return Robot(tuple(Segment(**s) for s in spec["segments"]))


# Independent transcription of the document's forward kinematics.
def _rotation(phi: float, theta: float) -> np.ndarray:
    """``Rz(phi) Ry(theta) Rz(-phi)`` (intrinsic z-y-z angles)."""
    return Rotation.from_euler("ZYZ", [phi, theta, -phi]).as_matrix()


def _segment(length: float, phi: float, theta: float) -> tuple[np.ndarray, np.ndarray]:
    rotation = _rotation(phi, theta)
    if theta == 0.0:
        return rotation, np.array([0.0, 0.0, length])
    p = (length / theta) * np.array(
        [math.cos(phi) * (1 - math.cos(theta)), math.sin(phi) * (1 - math.cos(theta)),
         math.sin(theta)]
    )  # fmt: skip
    return rotation, p


def _reference_chain(config: np.ndarray, samples: int = 0) -> tuple[list, np.ndarray]:
    """Joint points and final rotation; with ``samples`` > 1 the backbone samples instead."""
    n = len(config) // 3
    rotation, origin = np.eye(3), np.zeros(3)
    joints, points = [origin.copy()], []
    for i in range(n):
        length, phi, theta = config[i], config[n + i], config[2 * n + i]
        for u in np.linspace(0.0, 1.0, samples) if samples > 1 else []:
            points.append(origin + rotation @ _segment(u * length, phi, u * theta)[1])
        local_r, local_p = _segment(length, phi, theta)
        origin = origin + rotation @ local_p
        rotation = rotation @ local_r
        joints.append(origin.copy())
    return (points if samples > 1 else joints), rotation


def _polyline_distance(points: np.ndarray, vertices: np.ndarray) -> np.ndarray:
    a, b = vertices[:-1], vertices[1:]
    d = b - a
    dd = np.maximum((d * d).sum(axis=1), 1e-300)
    t = np.clip(((points[:, None, :] - a) * d).sum(axis=2) / dd, 0.0, 1.0)
    nearest = a + t[..., None] * d
    return np.linalg.norm(points[:, None, :] - nearest, axis=2).min(axis=1)


@pytest.mark.parametrize("example", _examples("forward-kinematics"), ids=_ids("forward-kinematics"))
def test_forward_kinematics_example(example):
    """The joint points and tip rotation of the document: the code and the formula agree."""
    config = np.array(example["config"], dtype=float)
    joints, frames = forward_kinematics(config)
    np.testing.assert_allclose(joints, example["joints"], atol=DOC_TOL)
    np.testing.assert_allclose(frames[-1], example["tip_rotation"], atol=DOC_TOL)
    reference_joints, reference_rotation = _reference_chain(config)
    np.testing.assert_allclose(reference_joints, example["joints"], atol=DOC_TOL)
    np.testing.assert_allclose(reference_rotation, example["tip_rotation"], atol=DOC_TOL)


def test_corrected_entry_is_the_rotation_and_the_printed_one_is_not():
    """Entry (2, 2) s²phi c theta + c²phi: the printed c²phi c theta + c²phi is not a rotation."""
    phi, theta = 1.5, 1.2  # segment 2 of the sim3 example
    rotation = segment_transform(80.0, phi, theta)[:3, :3]
    np.testing.assert_allclose(rotation, _rotation(phi, theta), atol=1e-15)
    cp, sp, ct = math.cos(phi), math.sin(phi), math.cos(theta)
    assert rotation[1, 1] == pytest.approx(sp * sp * ct + cp * cp, abs=1e-15)
    printed = rotation.copy()
    printed[1, 1] = cp * cp * ct + cp * cp
    assert printed[1, 1] == pytest.approx(0.0068, abs=1e-4)
    assert np.linalg.norm(printed[:, 1]) == pytest.approx(0.93, abs=0.005)
    np.testing.assert_allclose(rotation.T @ rotation, np.eye(3), atol=1e-14)


@pytest.mark.parametrize("example", _examples("metric"), ids=_ids("metric"))
def test_metric_example(example):
    """Path points, d_k, Error_path and tip errors of the document, from its configurations."""
    robot = _robot(example["robot"])
    path = load_path(example["path"], robot, example["step_mm"])
    np.testing.assert_allclose(path.points, example["path_points"], atol=DOC_TOL)
    configs = np.array(example["configs"], dtype=float)
    np.testing.assert_array_equal(configs[0], robot.initial_config())
    # Configurations are printed to 6 decimals: d_k moves by up to ~1e-4 mm with the rounding.
    tol = 1e-4 if "planner" in example else DOC_TOL
    measured = deviations(configs, path.points)
    np.testing.assert_allclose(measured, example["deviation_mm"], atol=tol)
    assert measured.max() == pytest.approx(example["error_mm"], abs=tol)
    assert measured.mean() == pytest.approx(example["mean_deviation_mm"], abs=tol)
    np.testing.assert_allclose(
        tip_errors(configs, path.points), example["tip_error_mm"], atol=10 * tol
    )
    # The definition, transcribed independently: samples to the polyline base -> C_init tip -> Q.
    initial, _ = _reference_chain(configs[0], samples=20)
    for k in range(1, len(configs)):
        samples, _ = _reference_chain(configs[k], samples=20)
        track = np.vstack([initial, path.points[:k]])
        d_k = _polyline_distance(np.array(samples), track).max()
        assert d_k == pytest.approx(example["deviation_mm"][k - 1], abs=tol)


@pytest.mark.parametrize(
    "example", [e for e in _examples("metric") if "planner" in e], ids=lambda e: e["path"]
)
def test_metric_example_run_is_what_the_planner_does(example):
    """The 'real run' example's configurations come from the planner it names."""
    robot = _robot(example["robot"])
    path = load_path(example["path"], robot, example["step_mm"])
    spec = example["planner"]
    result = make_planner(spec["name"], robot, **spec["params"]).track(path)
    assert result.status == "ok"
    np.testing.assert_allclose(result.configs, example["configs"], atol=DOC_TOL)
    np.testing.assert_allclose(result.deviation_mm, example["deviation_mm"], atol=DOC_TOL)
    assert result.error_mm == pytest.approx(example["error_mm"], abs=DOC_TOL)


def _assert_same(documented: object, written: object, where: str) -> None:
    if isinstance(documented, dict):
        assert isinstance(written, dict), where
        assert set(documented) == set(written), where
        for key in documented:
            _assert_same(documented[key], written[key], f"{where}.{key}")
    elif isinstance(documented, list) and documented and isinstance(documented[0], dict):
        assert len(documented) == len(written), where
        for index, (entry, value) in enumerate(zip(documented, written, strict=True)):
            _assert_same(entry, value, f"{where}[{index}]")
    elif isinstance(documented, list):
        np.testing.assert_allclose(np.array(written, dtype=float), documented, atol=DOC_TOL,
                                   err_msg=where)  # fmt: skip
    elif isinstance(documented, float):
        assert written == pytest.approx(documented, abs=DOC_TOL), where
    else:
        assert written == documented, where


def _section(title: str) -> str:
    match = re.search(rf"^## {re.escape(title)}\n(.*?)(?=^## )", TEXT, re.MULTILINE | re.DOTALL)
    assert match, f"no section {title!r}"
    return match.group(1)


def _table_fields(section: str) -> set[str]:
    return set(re.findall(r"^\| `(\w+)` \|", section, re.MULTILINE))


def test_result_file_example_is_what_the_command_writes(tmp_path, capsys):
    """The example file: same fields, same values except the step times."""
    (example,) = _examples("result-file")
    out = tmp_path / "r.json"
    assert main(["track", *example["command"], "--out", str(out)]) == 0
    capsys.readouterr()
    written = json.loads(out.read_text())
    documented = dict(example["file"])
    assert documented["stop"] is None and written["stop"] is None  # a completed run
    assert set(documented) == set(written)
    assert set(documented["step_time_s"]) == set(written["step_time_s"]) == {"median", "p99", "max"}
    assert all(v > 0 for v in written["step_time_s"].values())
    for key in set(documented) - {"step_time_s", "planner"}:
        _assert_same(documented[key], written[key], key)
    assert documented["planner"]["name"] == written["planner"]["name"]
    assert written["planner"]["params"]["iv"] == documented["planner"]["params"]["iv"]
    # The field table lists every field written.
    assert _table_fields(_section("Result file")) == set(documented)


def test_scene_fields_are_documented(sim3):
    """The fields a run with a scene adds are the ones the result-file section lists."""
    paragraph = re.search(r"With a scene \(`--obstacles`\), also:(.*?)\n\n", TEXT, re.DOTALL)
    assert paragraph
    documented = set(re.findall(r"`(\w+)`", paragraph.group(1)))
    scene = Scene((Sphere([200.0, 0.0, 100.0], 5.0, "far"),), safe_distance=5.0)
    path = load_path("pcc:4,0,0,0,0.5,0", sim3, 2.0)
    result = PAHF(sim3, iv=(0, 0, 0), scene=scene).track(path)
    assert result.completed
    assert set(result.extra) <= documented
    assert len(result.extra) >= 7


def _slug(heading: str) -> str:
    """GitHub's anchor for a Markdown heading."""
    text = re.sub(r"[^\w\- ]", "", heading.strip().lower())
    return text.replace(" ", "-")


def _anchors() -> set[str]:
    outside_code = re.sub(r"^```.*?^```", "", TEXT, flags=re.MULTILINE | re.DOTALL)
    headings = re.findall(r"^#{1,6} (.+)$", outside_code, re.MULTILINE)
    slugs = [_slug(h) for h in headings]
    assert len(slugs) == len(set(slugs)), "duplicate headings make numbered anchors"
    return set(slugs)


def _repository_files() -> list[FilePath]:
    files = [ROOT / "README.md", ROOT / "Makefile", ROOT / "pyproject.toml", ROOT / ".ci" / "run"]
    patterns = [("docs", "*.md"), ("src", "*.py"), ("src", "*.toml"), ("tests", "*.py"),
                ("benchmarks", "*.py"), ("examples", "*.py"), ("examples", "*.toml"),
                ("examples", "*.c"), ("examples", "*.md")]  # fmt: skip
    for folder, pattern in patterns:
        files.extend(sorted((ROOT / folder).rglob(pattern)))
    return [f for f in files if f.is_file()]


def test_every_link_into_the_conventions_resolves():
    """Every ``conventions.md#<anchor>`` in the repository and every ``(#<anchor>)`` in the page
    names a heading of docs/conventions.md."""
    anchors = _anchors()
    found = []
    for file in _repository_files():
        for anchor in re.findall(r"conventions\.md#([\w-]+)", file.read_text(encoding="utf-8")):
            found.append((file.relative_to(ROOT), anchor))
    found.extend((DOCUMENT.name, a) for a in re.findall(r"\]\(#([\w-]+)\)", TEXT))
    assert len(found) > 50  # the code, docs and tests do point here
    broken = [f"{file}: #{anchor}" for file, anchor in found if anchor not in anchors]
    assert not broken, broken


def test_nothing_points_to_the_old_outside_specification():
    """References go to docs/conventions.md, not to the team's spec file outside the repo."""
    word = re.compile(r"\b" + "SP" + r"EC\b")
    hits = [
        f"{file.relative_to(ROOT)}:{number}"
        for file in _repository_files()
        for number, line in enumerate(file.read_text(encoding="utf-8").splitlines(), start=1)
        if word.search(line)
    ]
    assert not hits, hits
