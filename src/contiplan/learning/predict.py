"""IV for a path at run time: the shipped model that matches the robot, else the default.

Shipped models live in ``contiplan/data/*.ivmodel.npz`` (installed with the package). A model
matches a robot by its segment limits (``length_min``, ``length_max``, ``theta_max``), not by
name, so a TOML copy of ``sim3`` uses sim3's model and a renamed, different robot does not.
"""

from __future__ import annotations

import functools
import math
import os
from dataclasses import dataclass
from importlib import resources
from pathlib import Path as FilePath

import numpy as np

from contiplan.errors import PlannerError
from contiplan.kinematics.robot import Robot
from contiplan.paths.path import Path
from contiplan.planners.base import Planner
from contiplan.planners.pahf import DEFAULT_IV, check_iv

MODEL_SUFFIX = ".ivmodel.npz"


@dataclass(frozen=True)
class IVChoice:
    """The IV a PAHF run uses and where it came from.

    Attributes:
        iv: ``[k_L, theta_rot, theta_y]``.
        source: ``"model:<file>"`` or ``"default"``.
        notice: One line for the user when the default is used (empty otherwise).
    """

    iv: tuple[float, float, float]
    source: str
    notice: str = ""

    @property
    def pahf_options(self) -> dict[str, object]:
        """The PAHF constructor options for this choice (``iv`` and ``iv_source``)."""
        return {"iv": self.iv, "iv_source": self.source}


def shipped_model_files() -> list[FilePath]:
    """The model files installed with the package, sorted by name."""
    folder = resources.files("contiplan") / "data"
    if not folder.is_dir():
        return []
    return sorted(
        FilePath(str(entry)) for entry in folder.iterdir() if entry.name.endswith(MODEL_SUFFIX)
    )


@functools.lru_cache(maxsize=1)
def _shipped_models() -> tuple:
    from contiplan.errors import ModelError
    from contiplan.learning.network import load_model

    models = []
    for file in shipped_model_files():
        try:
            models.append((file.name, load_model(file)))
        except ModelError:
            continue  # a damaged shipped file must not break planning; the default applies
    return tuple(models)


def model_for(robot: Robot):  # -> tuple[str, IVModel] | None
    """``(file name, model)`` of the shipped model trained for ``robot``'s limits, or None."""
    for name, model in _shipped_models():
        if model.matches(robot):
            return name, model
    return None


def predict_iv(
    robot: Robot, pcc_params: object, step_mm: float = 2.0
) -> tuple[float, float, float] | None:
    """IV predicted by the matching shipped model for a PCC path, or None.

    None when no shipped model matches the robot, the path is not a 1- or 2-arc PCC path, or the
    step differs from the model's training step (the best IV depends on the step).
    """
    from contiplan.learning.network import two_segment_params

    found = model_for(robot)
    c_path = two_segment_params(pcc_params)
    if found is None or c_path is None or not math.isclose(step_mm, found[1].step_mm):
        return None
    iv = found[1].predict(c_path)[0]
    return tuple(float(v) for v in np.asarray(iv))  # type: ignore[return-value]


def choose_iv(robot: Robot, path: Path, model: str | os.PathLike | None = None) -> IVChoice:
    """The IV for PAHF on ``path`` when none is given, with its source and any notice.

    Args:
        robot: The robot.
        path: The path (its ``pcc_params`` feed the network).
        model: A model file to use instead of the shipped ones; it must match ``robot``
            (ModelError otherwise).
    """
    if model is not None:
        from contiplan.learning.network import load_model

        found = (FilePath(model).name, load_model(model, robot))
    else:
        found = model_for(robot)
    default = f"using the default IV {', '.join(f'{v:.4g}' for v in DEFAULT_IV)}"
    if found is None:
        return IVChoice(
            DEFAULT_IV, "default",
            f"no shipped IV model for robot {robot.name!r}; {default} (train one: "
            f"'contiplan dataset --robot ROBOT --paths 2000 --out DATA.npz' then "
            f"'contiplan train DATA.npz --out MODEL.ivmodel.npz', then use --iv-model MODEL)",
        )  # fmt: skip
    name, model = found
    if path.pcc_params is None:
        notice = f"a point-list path has no PCC parameters C_path for the IV model; {default}"
        return IVChoice(DEFAULT_IV, "default", notice)
    c_path = two_segment_params(path.pcc_params)
    iv = None
    if c_path is not None and math.isclose(path.step_mm, model.step_mm):
        iv = tuple(float(v) for v in model.predict(c_path)[0])
    if iv is None:
        reason = (
            f"the model was trained for step {model.step_mm:g} mm"
            if two_segment_params(path.pcc_params) is not None
            else "the IV model takes 1- or 2-arc PCC paths"
        )
        return IVChoice(DEFAULT_IV, "default", f"{reason}; {default}")
    return IVChoice(iv, f"model:{name}")


def planner_iv(
    planner_class: type[Planner],
    robot: Robot,
    path: Path,
    iv: object = None,
    model: str | os.PathLike | None = None,
) -> IVChoice | None:
    """The IV a planner class gets on ``path``, as its ``inputs`` declare; None if it takes none.

    A given ``iv`` wins; else an IV ``model`` file, or for a planner that declares ``iv_model``
    the shipped model (:func:`choose_iv`, with its notice when it falls back to the default);
    else :data:`~contiplan.planners.pahf.DEFAULT_IV`. Pass ``choice.pahf_options`` to the
    planner.

    Raises:
        PlannerError: An IV or a model for a planner that takes no IV, both at once, or an
            invalid IV (:func:`~contiplan.planners.pahf.check_iv`).
        ModelError: The model file is unreadable or made for another robot.
    """
    inputs = planner_class.inputs
    if not inputs.iv:
        if iv is not None or model is not None:
            raise PlannerError(f"planner {planner_class.name!r} takes no IV")
        return None
    if iv is not None and model is not None:
        raise PlannerError("give an IV or an IV model, not both")
    if iv is not None:
        return IVChoice(check_iv(iv), "given")
    if model is not None or inputs.iv_model:
        return choose_iv(robot, path, model)
    return IVChoice(DEFAULT_IV, "default")


def two_segment_params(pcc_params: object):
    """See :func:`contiplan.learning.network.two_segment_params`."""
    from contiplan.learning.network import two_segment_params as convert

    return convert(pcc_params)
