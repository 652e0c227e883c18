"""Training the path-adaptive network (a BP network, i.e. a multi-layer perceptron) on a dataset.

scikit-learn's ``MLPRegressor`` does the fitting (the ``learn`` extra, imported only here); the
result is exported to an :class:`~contiplan.learning.network.IVModel`, which needs numpy only.

Recipe: feasible paths only; a held-out split (15 %, by seed) that training never sees; inputs
and outputs standardised; early stopping on a further validation share of the training part.
The figures stored with the model are ``Error_path`` ratios to the grid oracle obtained by
actually running PAHF with the predicted IV on the training and held-out paths.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path as FilePath
from typing import Any

import numpy as np

from contiplan.errors import InvalidInputError, MissingDependencyError
from contiplan.learning.dataset import Dataset, load_dataset, robot_from_dict
from contiplan.learning.grid import mirror_permutation
from contiplan.learning.network import IVModel, encode_iv, growth_mm, path_features
from contiplan.learning.tracking import grid_errors
from contiplan.paths.path import Path

HELD_OUT_FRACTION = 0.15
MIN_PATHS = 10
# Early stopping charges a stopped run (infinite error) as three times the oracle's error.
FAILURE_RATIO = 3.0


@dataclass(frozen=True)
class TrainingOptions:
    """Hyper-parameters (scikit-learn style: nothing is learned here).

    Attributes:
        output: ``"grid_scores"`` or ``"offset"`` (see :mod:`contiplan.learning.network`).
        hidden_layers: Widths of the hidden layers.
        activation: ``"tanh"`` or ``"relu"``.
        alpha: L2 penalty.
        learning_rate: Adam's initial step.
        max_iter: Largest number of epochs.
        patience: Epochs without validation improvement before stopping.
        validation_fraction: Share of the training part used for early stopping.
        held_out_fraction: Share of the paths kept out of training entirely.
        target_tolerance: Near-ties: grid IVs within this relative error of ``Error_best``
            count as best for the target choice (0 keeps the plain argmin).
        target_rounds: Refits that move each target to the near-best IV closest to the
            previous fit's prediction (0: train on the plain argmin once); ``"offset"`` only.
        score_cap: Cap of the ``log(Error / Error_best)`` targets of ``"grid_scores"`` (a
            stopped run scores ``cap + 0.5``): accuracy matters near the minimum only.
    """

    def __post_init__(self) -> None:
        if self.output not in ("grid_scores", "offset"):
            raise InvalidInputError(
                f"unknown output kind {self.output!r}: use 'grid_scores' or 'offset'"
            )
        if self.activation not in ("tanh", "relu"):
            raise InvalidInputError(f"unknown activation {self.activation!r}: use tanh or relu")

    output: str = "grid_scores"
    hidden_layers: tuple[int, ...] = (128, 128)
    activation: str = "tanh"
    alpha: float = 1e-4
    learning_rate: float = 1e-3
    max_iter: int = 600
    patience: int = 60
    tol: float = 1e-6
    validation_fraction: float = 0.15
    held_out_fraction: float = HELD_OUT_FRACTION
    target_tolerance: float = 0.03
    target_rounds: int = 3
    score_cap: float = 0.7

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready options."""
        return {"output": self.output, "score_cap": self.score_cap,
                "hidden_layers": list(self.hidden_layers), "activation": self.activation,
                "alpha": self.alpha, "learning_rate": self.learning_rate,
                "max_iter": self.max_iter, "patience": self.patience,
                "validation_fraction": self.validation_fraction,
                "held_out_fraction": self.held_out_fraction,
                "target_tolerance": self.target_tolerance,
                "target_rounds": self.target_rounds}  # fmt: skip


def _sklearn_regressor(options: TrainingOptions, seed: int) -> Any:
    try:
        from sklearn.neural_network import MLPRegressor
    except ImportError:
        raise MissingDependencyError(
            "training needs the 'learn' extra: pip install 'contiplan[learn]'"
        ) from None
    return MLPRegressor(
        hidden_layer_sizes=options.hidden_layers,
        activation=options.activation,
        alpha=options.alpha,
        learning_rate_init=options.learning_rate,
        max_iter=options.max_iter,
        early_stopping=True,
        validation_fraction=options.validation_fraction,
        n_iter_no_change=options.patience,
        tol=options.tol,
        random_state=seed,
    )


def ratio_stats(predicted: np.ndarray, oracle: np.ndarray) -> dict[str, Any]:
    """Mean and worst ``Error_path`` ratio to the oracle over paths (k,) both finite, + failures.

    ``failures`` counts paths where the predicted IV stopped at a limit (infinite error).
    """
    predicted = np.asarray(predicted, dtype=float)
    oracle = np.asarray(oracle, dtype=float)
    ok = np.isfinite(predicted) & np.isfinite(oracle) & (oracle > 0)
    ratios = predicted[ok] / oracle[ok]
    return {
        "paths": len(predicted),
        "failures": int(np.sum(~np.isfinite(predicted) & np.isfinite(oracle))),
        "mean_ratio": float(ratios.mean()) if ratios.size else float("nan"),
        "worst_ratio": float(ratios.max()) if ratios.size else float("nan"),
        "mean_error_mm": float(predicted[ok].mean()) if ratios.size else float("nan"),
        "mean_oracle_mm": float(oracle[ok].mean()) if ratios.size else float("nan"),
    }


def errors_with_ivs(dataset: Dataset, rows: np.ndarray, ivs: np.ndarray) -> np.ndarray:
    """``Error_path`` (k,) of PAHF on dataset paths ``rows`` (k,), one IV (k, 3) each."""
    robot = dataset.robot
    step = float(dataset.metadata["step_mm"])
    out = np.empty(len(rows))
    for j, (row, iv) in enumerate(zip(rows, ivs, strict=True)):
        path = Path.from_pcc(robot, dataset.c_path[row], step)
        out[j] = grid_errors(robot, path, iv[None, :])[0]
    return out


def score_targets(
    errors: np.ndarray, ivs: np.ndarray, mirrored: np.ndarray, cap: float
) -> np.ndarray:
    """``min(log(Error / Error_best), cap)`` (k, g) of canonical paths (mirrored ones permuted).

    Args:
        errors: Grid errors (k, g), mm, inf for stopped runs (they get ``cap``).
        ivs: Grid IVs (g, 3).
        mirrored: (k,) whether each path's features were mirrored.
        cap: Largest target of a completed run (a stopped run gets ``cap + 0.5``).
    """
    errors = np.array(errors, dtype=float)
    errors[mirrored] = errors[mirrored][:, mirror_permutation(ivs)]
    best = np.min(np.where(np.isfinite(errors), errors, np.inf), axis=1, keepdims=True)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.log(errors / np.maximum(best, 1e-12))
    # a stopped run scores above the cap: worse than any completed one
    return np.where(np.isfinite(ratio), np.minimum(ratio, cap), cap + 0.5)


def consistent_targets(
    errors: np.ndarray,
    grid_v: np.ndarray,
    mirrored: np.ndarray,
    predicted_v: np.ndarray,
    tolerance: float,
) -> np.ndarray:
    """Per path, the encoded near-best grid IV closest to a prediction; shape (k, 3).

    Near-best: ``Error_path <= (1 + tolerance) Error_best``. The landscape of a path often has
    several almost equal minima in far-apart places; the plain argmin then jumps between them
    from one path to the next and a regression averages them into a poor IV. Choosing, among
    the near-ties, the one nearest to what the network already predicts makes the targets a
    smooth function of the path at a cost of at most ``tolerance`` in the training labels.

    Args:
        errors: Grid errors (k, g), mm.
        grid_v: Encoded grid IVs for unmirrored paths (g, 3).
        mirrored: (k,) whether each path is mirrored.
        predicted_v: Current predictions (k, 3), encoded.
        tolerance: Relative slack.
    """
    best = np.min(np.where(np.isfinite(errors), errors, np.inf), axis=1, keepdims=True)
    near = np.isfinite(errors) & (errors <= (1.0 + tolerance) * best)
    out = np.empty_like(predicted_v)
    flip = np.array([1.0, -1.0, 1.0])
    for row in range(len(errors)):
        candidates = grid_v[near[row]] * (flip if mirrored[row] else 1.0)
        distance = np.linalg.norm(candidates - predicted_v[row], axis=1)
        out[row] = candidates[np.argmin(distance)]
    return out


def choice_regret(ratios: np.ndarray, choice: np.ndarray, failure: float) -> float:
    """Mean ``Error(choice) / Error_best`` over paths, a stopped run counting ``failure``.

    Args:
        ratios: Error ratios to the best (k, g), inf for stopped runs.
        choice: Chosen grid index per path (k,).
        failure: Ratio charged for a stopped run.
    """
    chosen = ratios[np.arange(len(choice)), choice]
    return float(np.mean(np.where(np.isfinite(chosen), chosen, failure)))


def _fit_scores(
    x: np.ndarray,
    targets: np.ndarray,
    errors: np.ndarray,
    ivs: np.ndarray,
    mirrored: np.ndarray,
    options: TrainingOptions,
    seed: int,
) -> tuple[Any, np.ndarray, np.ndarray]:
    """Epoch-by-epoch fit of the score network with early stopping on validation regret.

    scikit-learn's own early stopping watches the validation R^2 of all g outputs, which
    plateaus long before the argmin settles; here the criterion is the quantity that matters,
    the mean ratio to the oracle of the IV the network picks on the validation paths. The best
    weights seen are kept.
    """
    import copy

    rng = np.random.default_rng(seed)
    order = rng.permutation(len(x))
    n_val = max(1, round(options.validation_fraction * len(x)))
    val, fit_rows = order[:n_val], order[n_val:]
    y_mean, y_scale = targets[fit_rows].mean(axis=0), targets[fit_rows].std(axis=0)
    y_scale = np.where(y_scale > 1e-12, y_scale, 1.0)
    y = (targets - y_mean) / y_scale
    canonical = np.array(errors, dtype=float)
    canonical[mirrored] = canonical[mirrored][:, mirror_permutation(ivs)]
    best = np.min(np.where(np.isfinite(canonical), canonical, np.inf), axis=1, keepdims=True)
    ratios = canonical[val] / best[val]
    regressor = _sklearn_regressor(options, seed)
    regressor.set_params(early_stopping=False)
    best_regret, best_state, best_epoch, since = np.inf, None, 0, 0
    for epoch in range(1, options.max_iter + 1):
        regressor.partial_fit(x[fit_rows], y[fit_rows])
        scores = regressor.predict(x[val]) * y_scale + y_mean
        regret = choice_regret(ratios, np.argmin(scores, axis=1), FAILURE_RATIO)
        if regret < best_regret - 1e-6:
            best_regret, best_state, best_epoch, since = regret, copy.deepcopy(regressor), epoch, 0
        else:
            since += 1
            if since >= options.patience:
                break
    best_state.validation_regret_ = best_regret
    best_state.best_epoch_ = best_epoch
    return best_state, y_mean, y_scale


def fit_model(
    dataset: Dataset,
    rows: np.ndarray,
    options: TrainingOptions,
    seed: int,
) -> IVModel:
    """Fit a network on dataset rows ``rows`` (feasible paths only); returns the model."""
    import warnings

    grid = dataset.grid
    robot_meta = dataset.metadata["robot"]
    k_0 = float(np.median([k for k in grid.k_l if k > 0]))
    features, mirrored = path_features(dataset.c_path[rows], growth_mm(robot_meta))
    if options.output == "offset":
        targets = encode_iv(dataset.iv_best[rows], mirrored, k_0)
    else:
        targets = score_targets(dataset.errors[rows], dataset.ivs, mirrored, options.score_cap)
    grid_v = encode_iv(dataset.ivs, np.zeros(len(dataset.ivs), dtype=bool), k_0)
    x_mean, x_scale = features.mean(axis=0), features.std(axis=0)
    x_scale = np.where(x_scale > 1e-12, x_scale, 1.0)
    x = (features - x_mean) / x_scale

    def fit(targets: np.ndarray) -> tuple[Any, np.ndarray, np.ndarray]:
        y_mean, y_scale = targets.mean(axis=0), targets.std(axis=0)
        y_scale = np.where(y_scale > 1e-12, y_scale, 1.0)
        regressor = _sklearn_regressor(options, seed)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # ConvergenceWarning when max_iter is reached
            regressor.fit(x, (targets - y_mean) / y_scale)
        return regressor, y_mean, y_scale

    if options.output == "grid_scores":
        regressor, y_mean, y_scale = _fit_scores(x, targets, dataset.errors[rows], dataset.ivs,
                                                 mirrored, options, seed)  # fmt: skip
    else:
        regressor, y_mean, y_scale = fit(targets)
    for _ in range(options.target_rounds if options.output == "offset" else 0):
        predicted = regressor.predict(x) * y_scale + y_mean
        targets = consistent_targets(dataset.errors[rows], grid_v, mirrored, predicted,
                                     options.target_tolerance)  # fmt: skip
        regressor, y_mean, y_scale = fit(targets)
    from contiplan import __version__

    metadata = {
        "contiplan_version": __version__,
        "robot": robot_meta,
        "grid": dataset.metadata["grid"],
        "step_mm": dataset.metadata["step_mm"],
        "samples_per_segment": dataset.metadata["samples_per_segment"],
        "k_0": k_0,
        "output": options.output,
        "activation": options.activation,
        "options": options.to_dict(),
        "seed": int(seed),
        "epochs": int(getattr(regressor, "best_epoch_", regressor.n_iter_)),
        "validation_regret": float(getattr(regressor, "validation_regret_", float("nan"))),
        "dataset": {key: dataset.metadata[key] for key in ("seed", "n_paths", "format")},
    }
    return IVModel(
        weights=tuple(np.array(w) for w in regressor.coefs_),
        biases=tuple(np.array(b) for b in regressor.intercepts_),
        x_mean=x_mean,
        x_scale=x_scale,
        y_mean=y_mean,
        y_scale=y_scale,
        metadata=metadata,
    )


def train_model(
    data: str | os.PathLike | Dataset,
    out: str | os.PathLike | None = None,
    *,
    options: TrainingOptions | None = None,
    seed: int = 0,
) -> IVModel:
    """Train the IV network on a dataset, measure it, and write it to ``out``.

    Args:
        data: A dataset file or a loaded :class:`Dataset`.
        out: Model file to write (None: do not write).
        options: Hyper-parameters.
        seed: Seed of the split and of the network's initialisation.

    Returns:
        The model, with training and held-out ratios to the oracle in its metadata.
    """
    dataset = data if isinstance(data, Dataset) else load_dataset(data)
    robot_from_dict(dataset.metadata["robot"])  # a malformed robot fails before training
    if np.isnan(np.asarray(dataset.errors, dtype=float)).any():
        raise InvalidInputError("the dataset's errors contain NaN (an error is a number or inf)")
    options = options or TrainingOptions()
    feasible = np.flatnonzero(dataset.feasible)
    if len(feasible) < MIN_PATHS:
        raise InvalidInputError(
            f"the dataset has {len(feasible)} feasible paths; training needs at least {MIN_PATHS}"
        )
    order = np.random.default_rng(seed).permutation(feasible)
    held = max(1, round(options.held_out_fraction * len(order)))
    held_out, train = np.sort(order[:held]), np.sort(order[held:])
    model = fit_model(dataset, train, options, seed)
    training = {}
    for key, rows in (("train", train), ("held_out", held_out)):
        predicted = model.predict(dataset.c_path[rows])
        errors = errors_with_ivs(dataset, rows, predicted)
        training[key] = ratio_stats(errors, dataset.error_best[rows])
    model = IVModel(
        model.weights, model.biases, model.x_mean, model.x_scale, model.y_mean, model.y_scale,
        {**model.metadata, "training": training, "held_out_rows": held_out.tolist()},
    )  # fmt: skip
    if out is not None:
        model.save(FilePath(out))
    return model
