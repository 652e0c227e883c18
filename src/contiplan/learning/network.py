"""The path-adaptive network at run time: numpy inference and model files (no training library).

The network maps ``C_path = [L1, L2, phi1, phi2, theta1, theta2]`` to ``IV_best`` (paper
2.2.2). Two exact symmetries of PAHF shape its input and output:

- rotating a path about the base z axis adds the same angle to ``phi1`` and ``phi2`` and does not
  change any error, so only ``delta = phi2 - phi1`` enters;
- mirroring a path in a vertical plane turns ``delta`` into ``-delta`` and ``theta_rot`` into
  ``-theta_rot`` (same errors), so the network sees ``|sin delta|`` and the prediction's
  ``theta_rot`` is mirrored back when ``sin delta < 0``.

Input features: ``[L1 / G, L2 / G, theta1, theta2, cos delta, |sin delta|]`` (G the robot's
growth budget), standardised. Two kinds of output (``metadata["output"]``):

- ``"grid_scores"`` (the default): one output per grid IV, the predicted
  ``log(Error_path(IV) / Error_best)`` (capped); the IV is the grid IV of the lowest score. The
  error of a fixed IV varies smoothly with the path, where the argmin jumps, so this is the
  easier function to learn. ``theta_rot = 0`` and ``2 pi`` are the same grid point.
- ``"offset"``: direct regression of ``IV_best`` as the auxiliary offset direction times a
  bounded radius, ``v = rho (sin theta_y cos theta_rot, sin theta_y sin theta_rot, cos theta_y)``
  with ``rho = k_L / (k_L + k_0)`` in [0, 1): smooth everywhere, so ``theta_rot = 0`` and
  ``2 pi`` are the same point, the poles ``theta_y in {0, pi}`` are ordinary points and
  ``k_L -> inf`` is finite (see :mod:`contiplan.learning.grid`).
  ``k_L = k_0 rho / (1 - rho)``, capped at the grid's largest.

A model file is one ``.npz`` (``allow_pickle=False``): arrays ``W0, b0, W1, b1, ...``,
``x_mean, x_scale, y_mean, y_scale`` and a JSON ``metadata`` string with the format tag, robot,
grid, scaling constants, activation, training figures, version and a SHA-256 of the arrays
and of the rest of the metadata (:func:`model_digest`): editing any of them is detected.
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
import os
from dataclasses import dataclass
from pathlib import Path as FilePath
from typing import Any

import numpy as np

from contiplan.errors import ContiplanError, FileFormatError, ModelError
from contiplan.kinematics.robot import Robot
from contiplan.learning.dataset import npz_bytes, read_npz, robot_from_dict
from contiplan.learning.grid import IVGrid, iv_from_offset, mirror_permutation, offset_from_iv
from contiplan.paths.path import check_step
from contiplan.safe_io import ArrayHeader

MODEL_FORMAT = "contiplan.ivmodel/1"
ACTIVATIONS = ("tanh", "relu")
OUTPUTS = ("grid_scores", "offset")
_LIMIT_TOLERANCE = 1e-9
# Bounds on a model file's layers (checked from the .npy headers before loading).
MAX_LAYERS = 16
MAX_WIDTH = 4096


def growth_mm(robot_limits: dict[str, Any]) -> float:
    """Growth budget ``sum(length_max - length_min)`` (mm) of a robot signature."""
    return float(sum(s["length_max"] - s["length_min"] for s in robot_limits["segments"]))


def two_segment_params(pcc_params: object) -> np.ndarray | None:
    """``C_path`` as 6 numbers: a 2-arc path as is, a 1-arc path padded; None for others."""
    values = np.asarray(pcc_params, dtype=float).reshape(-1)
    if values.size == 6:
        return values.copy()
    if values.size == 3:
        return np.array([values[0], 0.0, values[1], 0.0, values[2], 0.0])
    return None


def path_features(c_path: np.ndarray, growth: float) -> tuple[np.ndarray, np.ndarray]:
    """Network inputs (N, 6) of paths (N, 6) and whether each was mirrored (N,)."""
    c = np.atleast_2d(np.asarray(c_path, dtype=float))
    delta = c[:, 3] - c[:, 2]
    sin_delta = np.sin(delta)
    features = np.column_stack([c[:, 0] / growth, c[:, 1] / growth, c[:, 4], c[:, 5],
                                np.cos(delta), np.abs(sin_delta)])  # fmt: skip
    return features, sin_delta < 0


def encode_iv(iv: np.ndarray, mirrored: np.ndarray, k_0: float) -> np.ndarray:
    """Network targets (N, 3) of IVs (N, 3) for (un)mirrored paths."""
    iv = np.atleast_2d(np.asarray(iv, dtype=float))
    w = offset_from_iv(iv)
    k = np.linalg.norm(w, axis=1, keepdims=True)
    v = w / (k + k_0)
    v[mirrored, 1] *= -1.0
    return v


def decode_iv(v: np.ndarray, mirrored: np.ndarray, k_0: float, k_max: float) -> np.ndarray:
    """IVs (N, 3), ``theta_rot`` in [0, 2 pi), from network outputs (N, 3)."""
    v = np.array(np.atleast_2d(v), dtype=float)
    v[mirrored, 1] *= -1.0
    rho = np.linalg.norm(v, axis=1, keepdims=True)
    rho_max = k_max / (k_max + k_0)
    capped = np.minimum(rho, rho_max)
    k = k_0 * capped / (1.0 - capped)
    w = np.where(rho > 0, v / np.where(rho > 0, rho, 1.0), 0.0) * k
    return iv_from_offset(w)


def _arrays_digest(arrays: dict[str, np.ndarray]) -> str:
    """The old checksum (contiplan 0.1 before metadata was covered): arrays only."""
    digest = hashlib.sha256()
    _update_with_arrays(digest, arrays)
    return digest.hexdigest()


def _update_with_arrays(digest: Any, arrays: dict[str, np.ndarray]) -> None:
    for name in sorted(arrays):
        array = np.ascontiguousarray(arrays[name], dtype=float)
        digest.update(name.encode())
        digest.update(str(array.shape).encode())
        digest.update(array.tobytes())


def model_digest(arrays: dict[str, np.ndarray], metadata: dict[str, Any]) -> str:
    """SHA-256 over the arrays and the metadata (all of it but the ``sha256`` entry).

    The metadata enters as canonical JSON (sorted keys, no spaces), so editing the activation,
    the robot, the grid or any other entry changes the digest as surely as editing a weight.
    """
    digest = hashlib.sha256(b"contiplan.ivmodel digest 2\n")
    _update_with_arrays(digest, arrays)
    covered = {key: value for key, value in metadata.items() if key != "sha256"}
    digest.update(json.dumps(covered, sort_keys=True, separators=(",", ":")).encode())
    return digest.hexdigest()


def check_model_metadata(metadata: dict[str, Any]) -> None:
    """Refuse metadata a model cannot run with: robot, grid, step, output kind, activation, k_0.

    Raises:
        ModelError: An entry is missing, of the wrong type or out of range.
    """
    missing = [key for key in ("robot", "grid", "step_mm", "output", "activation")
               if key not in metadata]  # fmt: skip
    if missing:
        raise ModelError(f"metadata lacks {', '.join(missing)}")
    robot = metadata["robot"]
    if not isinstance(robot, dict) or not isinstance(robot.get("name", ""), str):
        raise ModelError(f"metadata robot must be a robot description, got {robot!r:.60}")
    try:
        robot_from_dict(robot)
        IVGrid.from_dict(metadata["grid"])
        check_step(metadata["step_mm"])
    except (ContiplanError, TypeError, ValueError) as exc:
        raise ModelError(f"metadata: {exc}") from None
    if metadata["output"] not in OUTPUTS:
        raise ModelError(f"unknown model output kind {metadata['output']!r:.60}")
    if metadata["activation"] not in ACTIVATIONS:
        raise ModelError(f"unknown activation {metadata['activation']!r:.60}")
    if metadata["output"] == "offset":
        k_0 = metadata.get("k_0")
        if not (isinstance(k_0, int | float) and not isinstance(k_0, bool)
                and math.isfinite(k_0) and k_0 > 0):  # fmt: skip
            raise ModelError(f"metadata k_0 must be a positive number, got {k_0!r:.60}")


def check_model_headers(headers: dict[str, ArrayHeader], metadata: dict[str, Any]) -> None:
    """Refuse arrays whose shapes (from the ``.npy`` headers) do not fit the metadata.

    Called before any array is loaded: exactly ``W0..W{L-1}``, ``b0..`` (1 <= L <=
    :data:`MAX_LAYERS`), float64 layers that chain from 6 inputs through at most
    :data:`MAX_WIDTH` units to the output width of the metadata (3, or the grid size), and
    scaling vectors of 6 and of the output width.
    """
    check_model_metadata(metadata)
    layers = sum(1 for name in headers if name.startswith("W"))
    width_out = 3 if metadata["output"] == "offset" else IVGrid.from_dict(metadata["grid"]).size
    expected_names = {"x_mean", "x_scale", "y_mean", "y_scale",
                      *(f"{p}{i}" for p in "Wb" for i in range(layers))}  # fmt: skip
    if not 1 <= layers <= MAX_LAYERS or set(headers) != expected_names:
        raise ModelError(f"unexpected arrays {sorted(headers)[:12]}")
    if any(header.dtype != np.float64 for header in headers.values()):
        raise ModelError("model arrays must be float64")
    width = 6
    for i in range(layers):
        w, b = headers[f"W{i}"].shape, headers[f"b{i}"].shape
        last = i == layers - 1
        if len(w) != 2 or w[0] != width or b != (w[1],) or (last and w[1] != width_out):
            raise ModelError(f"layer {i} has shape {w}, bias {b}; the layers do not chain")
        if not last and not 1 <= w[1] <= MAX_WIDTH:
            raise ModelError(f"layer {i} has {w[1]} units, at most {MAX_WIDTH}")
        width = w[1]
    for name, size in (("x_mean", 6), ("x_scale", 6), ("y_mean", width_out),
                       ("y_scale", width_out)):  # fmt: skip
        if headers[name].shape != (size,):
            raise ModelError(f"{name} has shape {headers[name].shape}, expected ({size},)")


@dataclass(frozen=True)
class IVModel:
    """A trained network ``C_path -> IV`` with its scaling, for one robot.

    Attributes:
        weights: Layer matrices, ``weights[l]`` of shape (in_l, out_l).
        biases: Layer offsets, ``biases[l]`` of shape (out_l,).
        x_mean: Feature means (6,).
        x_scale: Feature scales (6,).
        y_mean: Output means (3,).
        y_scale: Output scales (3,).
        metadata: Robot, grid, ``k_0``, activation, training figures, version (JSON-ready).
    """

    weights: tuple[np.ndarray, ...]
    biases: tuple[np.ndarray, ...]
    x_mean: np.ndarray
    x_scale: np.ndarray
    y_mean: np.ndarray
    y_scale: np.ndarray
    metadata: dict[str, Any]

    def __post_init__(self) -> None:
        if len(self.weights) != len(self.biases) or not self.weights:
            raise ModelError("a model needs as many bias vectors as weight matrices (>= 1)")
        width = 6
        for w, b in zip(self.weights, self.biases, strict=True):
            if w.ndim != 2 or w.shape[0] != width or b.shape != (w.shape[1],):
                raise ModelError("the model's layer shapes do not chain")
            width = w.shape[1]
        check_model_metadata(self.metadata)
        expected = 3 if self.metadata["output"] == "offset" else self.grid.size
        if width != expected:
            raise ModelError(f"the model's last layer must have {expected} outputs, has {width}")
        for array in (*self.weights, *self.biases, self.x_mean, self.x_scale, self.y_mean,
                      self.y_scale):  # fmt: skip
            if not np.all(np.isfinite(array)):
                raise ModelError("the model has non-finite numbers")
        if not (np.all(self.x_scale != 0) and np.all(self.y_scale != 0)):
            raise ModelError("the model's scales must be non-zero")

    @property
    def robot_signature(self) -> dict[str, Any]:
        """Name and segment limits of the robot trained for."""
        return self.metadata["robot"]

    @property
    def grid(self) -> IVGrid:
        """The grid of the training data."""
        return IVGrid.from_dict(self.metadata["grid"])

    @property
    def step_mm(self) -> float:
        """Path step of the training data, mm."""
        return float(self.metadata["step_mm"])

    def matches(self, robot: Robot) -> bool:
        """Whether ``robot`` has the segment limits the model was trained for (name ignored)."""
        stored = self.robot_signature["segments"]
        if len(stored) != robot.n:
            return False
        mine = robot.to_dict()["segments"]
        return all(
            math.isclose(a[key], b[key], rel_tol=0, abs_tol=_LIMIT_TOLERANCE)
            for a, b in zip(stored, mine, strict=True)
            for key in ("length_min", "length_max", "theta_max")
        )

    def check_robot(self, robot: Robot) -> None:
        """Raise ModelError unless the model was trained for ``robot``'s limits."""
        if not self.matches(robot):
            raise ModelError(
                f"this model was trained for robot {self.robot_signature.get('name')!r} with "
                f"other segment limits than {robot.name!r}; train one for it with "
                f"'contiplan dataset --robot ...' and 'contiplan train'"
            )

    def _forward(self, features: np.ndarray) -> np.ndarray:
        h = (features - self.x_mean) / self.x_scale
        last = len(self.weights) - 1
        relu = self.metadata["activation"] == "relu"
        for index, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            h = h @ w + b
            if index < last:
                h = np.maximum(h, 0.0) if relu else np.tanh(h)
        return h * self.y_scale + self.y_mean

    def predict(self, c_path: np.ndarray) -> np.ndarray:
        """IVs ``[k_L, theta_rot, theta_y]`` (N, 3) for paths ``C_path`` (N, 6) (or (6,))."""
        c = np.atleast_2d(np.asarray(c_path, dtype=float))
        if c.shape[1] != 6 or not np.all(np.isfinite(c)):
            raise ModelError(f"C_path must be finite rows of 6 numbers, got shape {c.shape}")
        features, mirrored = path_features(c, growth_mm(self.robot_signature))
        out = self._forward(features)
        if self.metadata["output"] == "offset":
            return decode_iv(out, mirrored, float(self.metadata["k_0"]), self.grid.k_l[-1])
        ivs, mirror = self._grid_tables
        best = np.argmin(out, axis=1)
        # the scores are those of the canonical (unmirrored) path: mirror the choice back
        best = np.where(mirrored, mirror[best], best)
        return ivs[best]

    @functools.cached_property
    def _grid_tables(self) -> tuple[np.ndarray, np.ndarray]:
        ivs = self.grid.ivs()
        return ivs, mirror_permutation(ivs)

    def arrays(self) -> dict[str, np.ndarray]:
        """The model's arrays by file name."""
        arrays = {"x_mean": self.x_mean, "x_scale": self.x_scale, "y_mean": self.y_mean,
                  "y_scale": self.y_scale}  # fmt: skip
        for index, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            arrays[f"W{index}"] = w
            arrays[f"b{index}"] = b
        return arrays

    def to_bytes(self) -> bytes:
        """The model file's bytes (deterministic)."""
        arrays = self.arrays()
        metadata = {**self.metadata, "format": MODEL_FORMAT}
        metadata["sha256"] = model_digest(arrays, metadata)
        return npz_bytes(arrays, metadata)

    def save(self, path: str | os.PathLike) -> None:
        """Write the model file atomically."""
        from contiplan.io import atomic_write_bytes

        atomic_write_bytes(path, self.to_bytes())

    def summary(self) -> str:
        """One paragraph: robot, layers, errors."""
        training = self.metadata.get("training", {})
        layers = [w.shape[1] for w in self.weights[:-1]]
        parts = [
            f"IV model ({self.metadata['output']}) for {self.robot_signature.get('name')!r}, "
            f"hidden layers {layers}"
        ]
        for key, label in (("train", "training"), ("held_out", "held-out")):
            stats = training.get(key)
            if stats:
                parts.append(
                    f"{label} paths {stats['paths']}: Error_path ratio to the grid oracle "
                    f"mean {stats['mean_ratio']:.3f}, worst {stats['worst_ratio']:.3f}"
                )
        return "; ".join(parts)


def load_model(path: str | os.PathLike, robot: Robot | None = None) -> IVModel:
    """Read a model file; with ``robot``, also check it was trained for that robot.

    Raises:
        ModelError: Missing, truncated, corrupted or foreign file, or a model for another robot.
    """
    path = FilePath(path)

    def check(headers: dict[str, ArrayHeader], metadata: dict[str, Any]) -> None:
        if metadata.get("format") != MODEL_FORMAT:
            raise ModelError(f"not a contiplan IV model (format {metadata.get('format')!r:.60})")
        check_model_headers(headers, metadata)

    try:
        arrays, metadata = read_npz(path, "model file", check)
    except ModelError:
        raise
    except FileFormatError as exc:
        raise ModelError(str(exc)) from None
    stored = metadata.get("sha256")
    if stored != model_digest(arrays, metadata):
        if stored == _arrays_digest(arrays):
            raise ModelError(
                f"model file {path} has the old checksum, which covers its arrays but not its "
                "metadata; train it again with this version (contiplan train)"
            )
        raise ModelError(f"model file {path} is corrupted or edited (checksum mismatch)")
    layers = sum(1 for name in arrays if name.startswith("W"))
    try:
        model = IVModel(
            weights=tuple(arrays[f"W{i}"] for i in range(layers)),
            biases=tuple(arrays[f"b{i}"] for i in range(layers)),
            x_mean=arrays["x_mean"],
            x_scale=arrays["x_scale"],
            y_mean=arrays["y_mean"],
            y_scale=arrays["y_scale"],
            metadata=metadata,
        )
    except ModelError as exc:
        raise ModelError(f"model file {path}: {exc}") from None
    if robot is not None:
        model.check_robot(robot)
    return model
