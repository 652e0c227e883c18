"""Live steering in the browser: drag the target, the head follows it, the body follows the head.

``contiplan view --live``: a viser page (loopback only, like :mod:`contiplan.viz.viewer`) with a
target the user drags (a transform control). A ticker moves the head toward the target one
path point a tick, ``step_mm`` apart (:meth:`contiplan.serving.Session.toward`); the planner
puts the body after it, and the body, the track laid so far, the obstacles and the numbers of
the step (deviation, tip error, clearance, outcome) are redrawn. After a step that misses its
point (a limit) or a target in an obstacle the head waits until the target is moved. The
Record button writes the session as a ``contiplan.track/1`` result (``plot``, ``animate``,
``view`` and ``trajectory`` read it); Reset starts again at the initial configuration.
"""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np

from contiplan.errors import ContiplanError, InvalidInputError
from contiplan.kinematics.pcc import backbone_points
from contiplan.planners.outcome import Outcome
from contiplan.serving.session import Session, SessionStep
from contiplan.viz.viewer import (
    SCENE_UNITS_PER_MM,
    BrowserPage,
    _cell,
    draw_body,
    draw_obstacles,
    stage,
)

DEFAULT_RATE_HZ = 20.0
DEFAULT_RECORD = "live-run.json"
_PATH_COLOR = (20, 20, 20)
_TUBE_SAMPLES = 24
# Most recent path points drawn (a long session keeps every point, the picture its end).
_PATH_DRAWN = 4000


def live_numbers(session: Session, step: SessionStep | None, note: str = "") -> str:
    """The side panel in Markdown: the last step's numbers (mm) and outcome."""
    lines = [f"**step {session.steps}** (mm)", ""]
    if step is None:
        lines.append("- drag the target (or set it) to move the head")
    else:
        outcome = step.outcome.name.lower()
        if step.limits:
            outcome += " (" + ", ".join(f"segment {s} at {name}" for s, name in step.limits) + ")"
        error = session.error_mm
        lines.append(
            f"- deviation {_cell(step.deviation_mm)}, tip error {_cell(step.tip_error_mm)},"
            f" clearance {_cell(step.clearance_mm)}; Error_path "
            f"{_cell(None if math.isnan(error) else error)}"
        )
        lines.append(f"- outcome: {outcome}")
    if note:
        lines.append(f"- {note}")
    return "\n".join(lines)


class LiveViewer(BrowserPage):
    """A browser page to steer one session.

    Args:
        session: The session to drive (its robot, planner, scene and step).
        rate_hz: Path points a second while the head moves (> 0, <= 200).
        record_path: Where the Record button writes the result.

    Attributes:
        session: The session.
        target: Where the head is going (3,), mm.
        last_step: The last step taken (or refused), None before any.
    """

    label = "contiplan live"

    def __init__(
        self,
        session: Session,
        rate_hz: float = DEFAULT_RATE_HZ,
        record_path: str | os.PathLike = DEFAULT_RECORD,
    ) -> None:
        if not isinstance(session, Session):
            raise InvalidInputError("the live viewer drives a contiplan.serving.Session")
        if not (isinstance(rate_hz, int | float) and 0 < rate_hz <= 200):
            raise InvalidInputError(f"rate must be in (0, 200] path points a second, got {rate_hz}")
        self.session = session
        self.rate_hz = float(rate_hz)
        self.record_path = record_path
        self.target = session.last_point
        self.last_step: SessionStep | None = None
        self._waiting = False  # after a miss: hold until the target moves
        self._note = ""
        super().__init__()

    # -- steering ---------------------------------------------------------------------------

    def set_target(self, point: object) -> None:
        """Move the target to ``point`` (3,), mm, as a drag in the browser does."""
        target = np.array(point, dtype=float).reshape(-1)
        if target.shape != (3,) or not np.all(np.isfinite(target)):
            raise InvalidInputError(f"a target is three finite numbers, got {point!r}")
        with self._lock:
            self._move_target(target)
            handle = self._handles.get("target")
            if handle is not None:
                handle.position = tuple(target * SCENE_UNITS_PER_MM)

    def _move_target(self, target: np.ndarray) -> None:
        if not np.array_equal(target, self.target):
            self.target = target
            self._waiting = False

    def advance(self) -> SessionStep | None:
        """One path point toward the target (what each tick does); None when there or held."""
        with self._lock:
            if self._waiting:
                return None
            step = self.session.toward(self.target)
            if step is None:
                return None
            self.last_step = step
            self._waiting = step.outcome != Outcome.OK
            self._note = "move the target to go on" if self._waiting else ""
            self._draw()
            return step

    def record(self) -> str:
        """Write the session to ``record_path``; returns the line shown in the panel."""
        with self._lock:
            try:
                path = self.session.record(self.record_path)
                self._note = f"wrote {path} ({self.session.steps} steps)"
            except ContiplanError as exc:
                self._note = f"not written: {exc}"
            self._draw()
            return self._note

    def reset(self) -> None:
        """Start the session again at ``C_init``, the target on the tip."""
        with self._lock:
            self.session.reset()
            self.last_step = None
            self._note = ""
            self.set_target(self.session.last_point)
            self._draw()

    def _loop(self) -> None:
        period = 1.0 / self.rate_hz
        while not self._stopping.wait(period):
            self.advance()

    # -- drawing ----------------------------------------------------------------------------

    def _build(self) -> None:
        server = self._server
        session = self.session
        reach = float(session.robot.length_max.sum())
        from contiplan.viz.shapes import shapes_from_scene

        shapes = shapes_from_scene(None if session.scene is None else session.scene.to_dict())
        lower = np.array([-0.5 * reach, -0.5 * reach, 0.0])
        upper = np.array([0.5 * reach, 0.5 * reach, reach])
        stage(server, lower, upper)
        draw_obstacles(server, "/live", shapes, np.zeros(3))
        target = server.scene.add_transform_controls(
            "/target", scale=0.4, disable_rotations=True,
            position=tuple(self.target * SCENE_UNITS_PER_MM),
        )  # fmt: skip
        server.scene.add_icosphere(
            "/target/dot", radius=0.03, color=(220, 30, 30), position=(0.0, 0.0, 0.0)
        )
        gui = server.gui
        gui.add_markdown(
            f"**contiplan live** — {session.planner.name} on {session.robot.name}, "
            f"step {session.step_mm:g} mm  \ndrag the target; units mm"
        )
        record = gui.add_button("Record")
        reset = gui.add_button("Reset")
        numbers = gui.add_markdown(live_numbers(session, None))
        self._handles.update(target=target, record=record, reset=reset, numbers=numbers)

        @target.on_update
        def _(_event: Any) -> None:
            with self._lock:
                self._move_target(np.array(target.position, dtype=float) / SCENE_UNITS_PER_MM)

        @record.on_click
        def _(_event: Any) -> None:
            self.record()

        @reset.on_click
        def _(_event: Any) -> None:
            self.reset()

        self._draw()

    def _draw(self) -> None:
        """Redraw the body, the track laid so far and the numbers."""
        with self._lock:
            server = self._server
            if server is None:
                return
            session = self.session
            body = backbone_points(session.config, _TUBE_SAMPLES).reshape(session.robot.n, -1, 3)
            draw_body(server, "/live", session.robot, body, np.zeros(3))
            points = session.path_points
            if len(points):
                line = np.vstack([session.start_point, points])[-_PATH_DRAWN - 1 :]
                pairs = np.stack([line[:-1], line[1:]], axis=1)
                self._handles["path"] = server.scene.add_line_segments(
                    "/live/path", pairs * SCENE_UNITS_PER_MM, colors=_PATH_COLOR,
                    thickness=2.0, thickness_units="screen",
                )  # fmt: skip
            elif "path" in self._handles:
                self._handles.pop("path").remove()
            numbers = self._handles.get("numbers")
            if numbers is not None:
                numbers.content = live_numbers(session, self.last_step, self._note)
