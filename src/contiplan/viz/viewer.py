"""Interactive 3D viewer in the browser (viser), served on the loopback interface only.

Every run is drawn side by side (one per planner, say): the body as a tube with its segments
coloured, the path, the deviation region at the current step, the obstacles of its scene and a
label. A step slider, a play button and a table of the per-step numbers (deviation, tip error,
clearance) drive all runs together. viser's client is bundled with the package, so the page
makes no request beyond the server it came from.

Scene units: the viewer draws 1 unit = 100 mm (viser's camera and grid defaults suit scenes a
few units wide); every number shown is in mm.
"""

from __future__ import annotations

import contextlib
import io
import ipaddress
import signal
import socket
import threading
import time
from collections.abc import Sequence
from typing import Any, Self

import numpy as np

from contiplan.errors import InvalidInputError
from contiplan.viz._deps import require_viser
from contiplan.viz.figures import REGION_COLOR, SEGMENT_COLORS, scene_bounds
from contiplan.viz.geometry import deviation_ribbon, shape_mesh, tube_mesh
from contiplan.viz.run import RunData

SCENE_UNITS_PER_MM = 0.01
DEFAULT_PORT = 8080
_PATH_COLOR = (20, 20, 20)
_OBSTACLE_COLOR = (150, 150, 150)
_TUBE_SAMPLES = 24


def _rgb(hex_color: str) -> tuple[int, int, int]:
    value = hex_color.lstrip("#")
    return int(value[0:2], 16), int(value[2:4], 16), int(value[4:6], 16)


def check_loopback(host: str) -> str:
    """``host`` if it names the loopback interface (127.0.0.0/8, ::1, localhost), else error."""
    try:
        if host == "localhost" or ipaddress.ip_address(host).is_loopback:
            return host
    except ValueError:
        pass
    raise InvalidInputError(f"the viewer serves on the loopback interface only, not {host!r}")


def check_port_free(host: str, port: int) -> None:
    """Raise InvalidInputError with one clear line if ``host:port`` cannot be bound."""
    if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
        raise InvalidInputError(f"port must be an integer in 0..65535, got {port!r}")
    if port == 0:
        return
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as probe:
        # As the server does: SO_REUSEADDR lets a port in TIME_WAIT be taken again, while a
        # port some process listens on still refuses (Linux semantics).
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind((host, port))
        except OSError as exc:
            raise InvalidInputError(
                f"port {port} on {host} is in use or not allowed ({exc.strerror or exc});"
                " choose another with --port"
            ) from None


def open_server(host: str, port: int, label: str = "contiplan viewer") -> Any:
    """A viser server on loopback ``host:port`` (port 0: a free one), without viser's banner.

    Raises:
        InvalidInputError: The port is in use or not allowed.
    """
    check_port_free(host, port)
    viser = require_viser()
    # viser prints a banner and a goodbye of its own; the command prints the one line.
    with contextlib.redirect_stdout(io.StringIO()):
        server = viser.ViserServer(host=host, port=port, label=label, verbose=False)
    if port and server.get_port() != port:
        # viser moves to the next port when one is taken (a race with the check above).
        close_server(server)
        raise InvalidInputError(f"port {port} on {host} is in use; choose another with --port")
    return server


def close_server(server: Any) -> None:
    """Stop a server from :func:`open_server`, quietly."""
    with contextlib.redirect_stdout(io.StringIO()):
        server.stop()


def page_url(host: str, port: int | None) -> str:
    """``http://host:port/`` of a running page (InvalidInputError before it runs)."""
    if port is None:
        raise InvalidInputError("the viewer is not running")
    return f"http://{f'[{host}]' if ':' in host else host}:{port}/"


def wait_for_signal(stopping: threading.Event, stop: Any) -> None:
    """Block until Ctrl-C or SIGTERM sets ``stopping`` (or another thread does), then ``stop()``."""
    previous = {}
    if threading.current_thread() is threading.main_thread():
        # Explicit handlers: a shell may start a background job with SIGINT ignored.
        for number in (signal.SIGINT, signal.SIGTERM):
            previous[number] = signal.signal(number, lambda *_: stopping.set())
    try:
        while not stopping.is_set():
            time.sleep(0.2)
    except KeyboardInterrupt:
        pass
    finally:
        for number, handler in previous.items():
            signal.signal(number, handler)
        stop()


def draw_body(server: Any, prefix: str, robot: Any, body: np.ndarray, offset: np.ndarray) -> None:
    """Draw (or redraw) a body as coloured tubes, one a segment, and its tip as a dot.

    Args:
        server: The viser server.
        prefix: Scene node prefix (``/run0``): nodes ``{prefix}/segment{j}`` and ``{prefix}/tip``.
        robot: The robot (segment radii).
        body: Backbone samples (n, m, 3), mm.
        offset: Added to every point (3,), mm.
    """
    scale = SCENE_UNITS_PER_MM
    for j, segment in enumerate(body):
        radius = max(robot.segments[j].radius, 0.5)
        vertices, faces = tube_mesh(segment, radius, sides=16)
        server.scene.add_mesh_simple(
            f"{prefix}/segment{j}", (vertices + offset) * scale, faces,
            color=_rgb(SEGMENT_COLORS[j % len(SEGMENT_COLORS)]), flat_shading=False,
        )  # fmt: skip
    server.scene.add_icosphere(
        f"{prefix}/tip", radius=0.6 * max(robot.segments[-1].radius, 0.5) * scale,
        color=(0, 0, 0), position=tuple((body[-1, -1] + offset) * scale),
    )  # fmt: skip


def stage(server: Any, lower: np.ndarray, upper: np.ndarray) -> None:
    """Theme, a grid and the initial camera for what lies in the box ``lower..upper`` (3,), mm."""
    scale = SCENE_UNITS_PER_MM
    server.scene.set_up_direction("+z")
    # No share button: sharing opens a tunnel through an outside relay; everything stays local.
    server.gui.configure_theme(
        control_width="large", dark_mode=False, show_logo=False, show_share_button=False
    )
    center = (lower + upper) / 2 * scale
    size = float(np.max(upper - lower)) * scale
    extent = (upper - lower) * scale
    # A 10 mm grid under the runs, 5 cm sections, a little wider than what stands on it.
    server.scene.add_grid(
        "/grid", width=extent[0] + 1.0, height=max(extent[1], 2.0) + 1.0, cell_size=0.1,
        section_size=0.5, position=(center[0], center[1], 0.0),
    )  # fmt: skip
    server.initial_camera.look_at = tuple(center)
    eye = center + np.array([0.0, -1.0 * size, 0.25 * size])
    server.initial_camera.position = tuple(eye)
    server.initial_camera.up = (0.0, 0.0, 1.0)


def draw_obstacles(
    server: Any, prefix: str, shapes: Sequence[Any], offset: np.ndarray
) -> dict[str, Any]:
    """Draw obstacles (primitives and meshes), translucent grey, as nodes
    ``{prefix}/obstacle{o}``; returns their handles by node name."""
    handles = {}
    for o, shape in enumerate(shapes):
        vertices, faces = shape_mesh(shape)
        handles[f"{prefix}/obstacle{o}"] = server.scene.add_mesh_simple(
            f"{prefix}/obstacle{o}", (vertices + offset) * SCENE_UNITS_PER_MM, faces,
            color=_OBSTACLE_COLOR, opacity=0.45, side="double",
        )  # fmt: skip
    return handles


def run_offsets(runs: Sequence[RunData], gap_mm: float = 40.0) -> np.ndarray:
    """Offsets (r, 3), mm, that place the runs side by side along x without overlapping."""
    offsets = np.zeros((len(runs), 3))
    cursor = 0.0
    for index, run in enumerate(runs):
        lower, upper = scene_bounds([run])
        offsets[index, 0] = cursor - lower[0]
        cursor += float(upper[0] - lower[0]) + gap_mm
    return offsets


def step_numbers(runs: Sequence[RunData], step: int) -> list[dict[str, Any]]:
    """Per run, the numbers shown at viewer step ``step`` (a run shorter than it shows its end).

    Returns:
        One dict a run: label, step (that run's), deviation_mm, tip_error_mm, clearance_mm
        (None where the file has no value: at step 0, or without a scene).
    """
    rows = []
    for run in runs:
        k = min(step, run.steps)
        rows.append(
            {
                "label": run.label,
                "step": k,
                "deviation_mm": run.value_at("deviation_mm", k),
                "tip_error_mm": run.value_at("tip_error_mm", k),
                "clearance_mm": run.value_at("clearance_mm", k),
                "error_mm": run.error_mm,
            }
        )
    return rows


def _cell(value: float | None, digits: int = 2) -> str:
    if value is None:
        return "-"
    return f"{value:.2e}" if 0 < abs(value) < 10 ** (-digits) else f"{value:.{digits}f}"


def numbers_markdown(runs: Sequence[RunData], step: int) -> str:
    """The per-step numbers of the side panel, in Markdown: one line per run."""
    lines = [f"**step {step}** (mm)", ""]
    for row in step_numbers(runs, step):
        lines.append(
            f"- **{row['label']}** k={row['step']}: deviation {_cell(row['deviation_mm'])},"
            f" tip error {_cell(row['tip_error_mm'])}, clearance {_cell(row['clearance_mm'])};"
            f" Error_path {_cell(row['error_mm'])}"
        )
    return "\n".join(lines)


class BrowserPage:
    """The life cycle of a viser page on the loopback interface, with a background loop.

    Subclasses draw the page in ``_build`` (``self._server`` is up) and run ``_loop`` in a
    thread until ``self._stopping`` is set; drawing holds ``self._lock``.

    Attributes:
        host: The interface served (loopback).
        port: The port, once started.
    """

    label = "contiplan viewer"

    def __init__(self) -> None:
        self._server: Any = None
        self._handles: dict[str, Any] = {}
        self._lock = threading.RLock()
        self._stopping = threading.Event()
        self._worker: threading.Thread | None = None
        self.host = "127.0.0.1"
        self.port: int | None = None

    def _build(self) -> None:
        raise NotImplementedError

    def _loop(self) -> None:
        raise NotImplementedError

    def start(self, port: int = DEFAULT_PORT, host: str = "127.0.0.1") -> Self:
        """Serve the page on ``host:port`` (loopback only; port 0 picks a free one).

        Raises:
            InvalidInputError: The port is in use, or the host is not a loopback address.
        """
        if self._server is not None:
            raise InvalidInputError("the viewer is already running")
        host = check_loopback(host)
        self._server = open_server(host, port, self.label)
        self.host, self.port = host, self._server.get_port()
        self._stopping.clear()
        self._handles.clear()
        self._build()
        self._worker = threading.Thread(target=self._loop, name=self.label, daemon=True)
        self._worker.start()
        return self

    @property
    def url(self) -> str:
        """The page's address (after :meth:`start`)."""
        return page_url(self.host, self.port)

    def stop(self) -> None:
        """Stop the loop and shut the server down (idempotent)."""
        self._stopping.set()
        if self._worker is not None:
            self._worker.join(timeout=5)
            self._worker = None
        with self._lock:  # no drawing (a button's callback) on a closing server
            server, self._server = self._server, None
        if server is not None:
            close_server(server)

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def wait(self) -> None:
        """Block until Ctrl-C or SIGTERM (or :meth:`stop` from another thread), then stop."""
        wait_for_signal(self._stopping, self.stop)


class Viewer(BrowserPage):
    """A browser viewer of one or several runs.

    Args:
        runs: The runs, drawn left to right.
        fps: Steps per second while playing.

    Attributes:
        runs: The runs.
        max_step: The slider's last step (the longest run's step count).
        step: The step shown.
    """

    def __init__(self, runs: Sequence[RunData], fps: float = 10.0) -> None:
        runs = list(runs)
        if not runs or not all(isinstance(r, RunData) for r in runs):
            raise InvalidInputError("the viewer needs at least one run")
        if not (np.isfinite(fps) and 0 < fps <= 60):
            raise InvalidInputError(f"fps must be in (0, 60], got {fps}")
        self.runs = runs
        self.fps = float(fps)
        self.max_step = max(run.steps for run in runs)
        self.step = self.max_step
        self._offsets = run_offsets(runs)
        self._playing = threading.Event()
        super().__init__()

    def stop(self) -> None:
        """Stop playing and shut the server down (idempotent)."""
        self._playing.clear()
        super().stop()

    # -- state ------------------------------------------------------------------------------

    def set_step(self, step: int) -> None:
        """Show step ``step`` (clamped to 0..max_step) in every connected browser."""
        step = int(min(max(int(step), 0), self.max_step))
        self._draw(step)
        slider = self._handles.get("slider")
        if slider is not None and int(slider.value) != step:
            slider.value = step  # its callback sees the step already drawn and does nothing

    def play(self) -> None:
        """Start advancing the step (from 0 when at the end)."""
        if self.step >= self.max_step:
            self.set_step(0)
        self._playing.set()
        self._sync_play_button()

    def pause(self) -> None:
        """Stop advancing the step."""
        self._playing.clear()
        self._sync_play_button()

    @property
    def playing(self) -> bool:
        """Whether the step is advancing."""
        return self._playing.is_set()

    # -- drawing ----------------------------------------------------------------------------

    def _build(self) -> None:
        server = self._server
        scale = SCENE_UNITS_PER_MM
        lower, upper = scene_bounds(self.runs)
        stage(server, lower + self._offsets.min(axis=0), upper + self._offsets.max(axis=0))
        for index, run in enumerate(self.runs):
            offset = self._offsets[index]
            prefix = f"/run{index}"
            path = np.vstack([run.body(0)[-1, -1], run.path_points])
            pairs = np.stack([path[:-1], path[1:]], axis=1)
            server.scene.add_line_segments(
                f"{prefix}/path", (pairs + offset) * scale, colors=_PATH_COLOR, thickness=2.0,
                thickness_units="screen",
            )  # fmt: skip
            self._handles |= draw_obstacles(server, prefix, run.obstacles, offset)
            # Labels above each run, every other one higher, so neighbours' names never overlap.
            run_lower, run_upper = scene_bounds([run])
            middle = (run_lower[:2] + run_upper[:2]) / 2 + offset[:2]
            height = run_upper[2] + 15.0 + 25.0 * (index % 2)
            server.scene.add_label(
                f"{prefix}/label", f"{run.label}: {run.error_mm:.2f} mm",
                position=(middle[0] * scale, middle[1] * scale, height * scale),
                anchor="bottom-center",
            )  # fmt: skip
        gui = server.gui
        gui.add_markdown(
            "**contiplan** — "
            + ", ".join(f"{r.label} on {r.robot.name}" for r in self.runs)
            + "  \nunits mm; blue: deviation region"
        )
        slider = gui.add_slider("step", min=0, max=max(self.max_step, 1), step=1,
                                initial_value=self.step)  # fmt: skip
        play = gui.add_button("Play")
        region = gui.add_checkbox("deviation region", True)
        loop = gui.add_checkbox("loop", False)
        numbers = gui.add_markdown(numbers_markdown(self.runs, self.step))
        self._handles.update(slider=slider, play=play, region=region, loop=loop, numbers=numbers)

        @slider.on_update
        def _(_event: Any) -> None:
            if int(slider.value) != self.step:
                self._draw(int(slider.value))

        @play.on_click
        def _(_event: Any) -> None:
            if self.playing:
                self.pause()
            else:
                self.play()

        @region.on_update
        def _(_event: Any) -> None:
            self._draw(self.step)

        self._draw(self.step)

    def _draw(self, step: int) -> None:
        """Put every run at ``step`` (a shorter run stays at its last step)."""
        with self._lock:
            server = self._server
            if server is None:
                return
            self.step = step
            scale = SCENE_UNITS_PER_MM
            show_region = bool(self._handles["region"].value) if "region" in self._handles else True
            for index, run in enumerate(self.runs):
                k = min(step, run.steps)
                offset = self._offsets[index]
                prefix = f"/run{index}"
                draw_body(server, prefix, run.robot, run.body(k, _TUBE_SAMPLES), offset)
                name = f"{prefix}/region"
                if show_region and k > 0:
                    quads = deviation_ribbon(run.body(k), run.track(k))
                    vertices = quads.reshape(-1, 3)
                    base = np.arange(len(quads))[:, None] * 4
                    faces = np.vstack([base + np.array([0, 1, 2]), base + np.array([0, 2, 3])])
                    self._handles[name] = server.scene.add_mesh_simple(
                        name, (vertices + offset) * scale, faces.astype(np.int32),
                        color=_rgb(REGION_COLOR), opacity=0.55, side="double",
                    )  # fmt: skip
                elif name in self._handles:
                    self._handles.pop(name).remove()
            if "numbers" in self._handles:
                self._handles["numbers"].content = numbers_markdown(self.runs, step)

    def _sync_play_button(self) -> None:
        button = self._handles.get("play")
        if button is not None:
            button.label = "Pause" if self.playing else "Play"

    def _loop(self) -> None:
        while not self._stopping.is_set():
            if not self._playing.wait(timeout=0.2):
                continue
            time.sleep(1.0 / self.fps)
            if not self._playing.is_set() or self._stopping.is_set():
                continue
            following = self.step + 1
            if following > self.max_step:
                if self._handles.get("loop") is not None and self._handles["loop"].value:
                    following = 0
                else:
                    self.pause()
                    continue
            self.set_step(following)


def serve(runs: Sequence[RunData], port: int = DEFAULT_PORT, fps: float = 10.0) -> Viewer:
    """Start a :class:`Viewer` of ``runs`` on ``127.0.0.1:port``; call ``stop()`` when done."""
    return Viewer(runs, fps=fps).start(port=port)
