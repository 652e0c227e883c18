"""Head-following motion planning for extensible, bendable continuum robots.

Each subcommand parses its arguments, calls the library and prints; it holds no logic.

Every ``ContiplanError`` (bad input, unreadable file) ends the program with one line on stderr
and exit status 2; nothing is written in that case.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from collections.abc import Sequence
from pathlib import Path as FilePath

from contiplan import __version__
from contiplan.errors import ContiplanError, InvalidInputError, PlannerError, one_line
from contiplan.safe_io import check_output_dir, check_output_file


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line and exit status 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {one_line(message)}\n")


def _parse_numbers(text: str, count: int, what: str) -> list[float]:
    if not isinstance(text, str):  # argparse turns a value of "--" into a list
        raise InvalidInputError(f"{what} must be {count} comma-separated numbers")
    fields = [f.strip() for f in text.split(",")]
    try:
        values = [float(f) for f in fields]
    except ValueError:
        raise InvalidInputError(
            f"{what} must be {count} comma-separated numbers, got {text!r}"
        ) from None
    if len(values) != count:
        raise InvalidInputError(f"{what} must be exactly {count} numbers, got {len(values)}")
    if not all(math.isfinite(v) for v in values):
        raise InvalidInputError(f"{what} must be finite numbers, got {text!r}")
    return values


def _parse_param(text: str) -> tuple[str, object]:
    """``KEY=VALUE`` with VALUE an int, a float, true/false, comma-separated numbers or a word."""
    if not isinstance(text, str):  # argparse turns a value of "--" into a list
        raise InvalidInputError("--param must be KEY=VALUE")
    key, sep, value = text.partition("=")
    if not sep or not key.strip().isidentifier():
        raise InvalidInputError(f"--param must be KEY=VALUE, got {text!r}")
    value = value.strip()
    if "," in value:
        fields = value.split(",")
        return key.strip(), _parse_numbers(value, len(fields), f"--param {key.strip()}")
    for convert in (int, float):
        try:
            number = convert(value)
        except ValueError:
            continue
        if isinstance(number, float) and not math.isfinite(number):
            raise InvalidInputError(f"--param {key}: must be finite, got {value!r}")
        return key.strip(), number
    if value.lower() in ("true", "false"):
        return key.strip(), value.lower() == "true"
    return key.strip(), value


def _cmd_track(args: argparse.Namespace) -> int:
    from contiplan.io import write_result
    from contiplan.kinematics.robot import load_robot
    from contiplan.learning import planner_iv
    from contiplan.paths.path import load_path
    from contiplan.planners.registry import make_planner, planner_class

    check_output_file(args.out, "result file")
    robot = load_robot(args.robot)
    cls = planner_class(args.planner)  # unknown names fail before any work
    params: dict[str, object] = dict(_parse_param(text) for text in args.param)
    iv = None if args.iv is None else _parse_numbers(args.iv, 3, "--iv")
    if "iv" in params and cls.inputs.iv:
        if iv is not None:
            raise PlannerError("give --iv or --param iv=..., not both")
        iv = params.pop("iv")
    path = load_path(args.path, robot, args.step)
    # a given IV, else the network's for a PCC path (if the planner asks), else the default
    choice = planner_iv(cls, robot, path, iv, args.iv_model)
    if choice is not None:
        params.update(choice.pahf_options)
        if choice.notice:
            print(f"contiplan: note: {choice.notice}", file=sys.stderr)
    scene = None
    if args.obstacles is not None:
        from contiplan.obstacles.loading import load_scene
        from contiplan.obstacles.report import clearance_summary

        scene = load_scene(args.obstacles)
        if cls.inputs.scene:
            params["scene"] = scene  # pahf adjusts its posture, optimal keeps clear
    planner = make_planner(args.planner, robot, **params)
    result = planner.track(path, progress=sys.stderr.isatty(), scene=scene)
    write_result(args.out, result)
    timing = result.step_time_summary
    print(
        f"{planner.name} on {robot.name}: {len(result.deviation_mm)}/{len(path)} steps, "
        f"error {result.error_mm:.3f} mm, mean deviation {result.mean_deviation_mm:.3f} mm, "
        f"median step {timing['median'] * 1e6:.1f} us"
        f"{'' if scene is None else clearance_summary(result)}; status: {result.status}; "
        f"wrote {args.out}"
    )
    return 0


def _cmd_demo(args: argparse.Namespace) -> int:
    from contiplan.experiments.demo import run_demo, summary_rows
    from contiplan.experiments.tables import markdown_table
    from contiplan.io import atomic_write_text, write_result

    out = check_output_dir(args.out)
    results = run_demo(args.planner, args.step)
    for name, result in results.items():
        write_result(out / f"{name}.json", result)
    table = markdown_table(summary_rows(results))
    atomic_write_text(out / "summary.md", table)
    print(f"{args.planner} on sim3, step {args.step:g} mm:\n")
    print(table)
    print(f"wrote {', '.join(f'{n}.json' for n in results)} and summary.md to {out}/")
    return 0


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from contiplan.experiments.registry import reproduce

    check_output_dir(args.out)
    print(reproduce(args.name, args.out, progress=sys.stderr.isatty()))
    return 0


def _cmd_dataset(args: argparse.Namespace) -> int:
    from contiplan.kinematics.robot import load_robot
    from contiplan.learning.dataset import generate_dataset, load_dataset

    robot = load_robot(args.robot)
    out = generate_dataset(
        robot, args.paths, args.seed, args.out, step_mm=args.step, workers=args.workers,
        scheduler=args.scheduler, progress=args.progress or sys.stderr.isatty(),
    )  # fmt: skip
    data = load_dataset(out)
    print(
        f"dataset for {robot.name}: {len(data.c_path)} paths x {len(data.ivs)} IVs, "
        f"{int(data.feasible.sum())} feasible, best IV on the grid edge for "
        f"{100 * data.edge_fraction():.1f}%; wrote {out}"
    )
    return 0


def _cmd_train(args: argparse.Namespace) -> int:
    from contiplan.learning.training import TrainingOptions, train_model

    check_output_file(args.out, "model file")
    options = TrainingOptions(output=args.output)
    model = train_model(args.data, args.out, options=options, seed=args.seed)
    print(model.summary())
    return 0


def _cmd_evaluate_model(args: argparse.Namespace) -> int:
    from contiplan.learning.evaluation import evaluate_model

    report = evaluate_model(args.model, args.paths, args.seed, progress=sys.stderr.isatty())
    print(report.markdown())
    return 0


def _cmd_plot(args: argparse.Namespace) -> int:
    from contiplan.export import TRAJECTORY_FORMAT, json_format
    from contiplan.viz._deps import check_dpi
    from contiplan.viz.figures import plot_result
    from contiplan.viz.run import load_run

    check_output_file(args.out, "figure file")
    check_dpi(args.dpi)
    if json_format(args.result) == TRAJECTORY_FORMAT:
        return _plot_trajectory(args)
    run = load_run(args.result)
    out = plot_result(run, args.out, snapshots=args.snapshots, dpi=args.dpi)
    print(f"{run.label}: Error_path {run.error_mm:.3f} mm over {run.steps} steps; wrote {out}")
    return 0


def _plot_trajectory(args: argparse.Namespace) -> int:
    from contiplan.export import read_trajectory
    from contiplan.viz.trajectory import plot_trajectory

    data = read_trajectory(args.result)
    out = plot_trajectory(data, args.out, dpi=args.dpi)
    print(
        f"{len(data['joint_names'])} actuators over {data.get('duration_s', 0):.3f} s; wrote {out}"
    )
    return 0


def _read_recordings(
    args: argparse.Namespace, names: Sequence[str], *paths: str | None, tips: bool
):
    from contiplan.calibration import read_recording
    from contiplan.calibration.recording import parse_columns

    columns = parse_columns(args.columns or "")
    flip = [f.strip() for f in (args.flip or "").split(",") if f.strip()]
    return [
        None if p is None else read_recording(p, names, columns=columns, flip=flip, tips=tips)
        for p in paths
    ]


def _cmd_calibrate(args: argparse.Namespace) -> int:
    from contiplan.actuators import ActuatorMap
    from contiplan.calibration import calibrate, parse_groups, plot_calibration, report_dict
    from contiplan.calibration.model import TendonModel
    from contiplan.calibration.report import calibrated_toml, check_figure_file, summary
    from contiplan.io import atomic_write_text, write_json
    from contiplan.kinematics.robot import load_robot

    for out, what in ((args.out, "robot file"), (args.report, "report"), (args.plot, "figure")):
        if out is not None:
            check_output_file(out, what)
    robot = load_robot(args.robot)
    names = ActuatorMap.from_robot(robot).names
    TendonModel.from_robot(robot)  # a robot the model cannot describe fails before reading
    groups = parse_groups(args.groups)
    train, validation = _read_recordings(args, names, args.data, args.validate, tips=True)
    if args.plot is not None:
        check_figure_file(args.plot)
    result = calibrate(
        robot, train, validation=validation, groups=groups, ablation=not args.no_ablation
    )
    if args.plot is not None:
        plot_calibration(result, train, validation, args.plot)
    if args.report is not None:
        sources = {"robot": args.robot, "train": args.data, "validation": args.validate}
        write_json(args.report, report_dict(result, sources))
    atomic_write_text(args.out, calibrated_toml(result, args.data))
    print(f"{summary(result)}\nwrote {args.out}")
    return 0


def _cmd_forward(args: argparse.Namespace) -> int:
    from contiplan.actuators import ActuatorMap
    from contiplan.calibration import predict, write_tips
    from contiplan.kinematics.robot import load_robot

    check_output_file(args.out, "tips file")
    robot = load_robot(args.robot)
    names = ActuatorMap.from_robot(robot).names
    (recording,) = _read_recordings(args, names, args.actuators, tips=False)
    prediction = predict(robot, recording.positions)
    write_tips(args.out, recording, prediction.tips, prediction.joints if args.joints else None)
    print(f"{robot.name}: {len(recording.time_s)} rows; wrote {args.out}")
    return 0


def _cmd_trajectory(args: argparse.Namespace) -> int:
    from contiplan.export import write_trajectory
    from contiplan.export.files import check_suffix
    from contiplan.io import read_result
    from contiplan.kinematics.robot import load_robot
    from contiplan.timing import trajectory_from_result

    check_suffix(args.out)
    check_output_file(args.out, "trajectory file")
    robot = load_robot(args.robot)
    result = read_result(args.result)
    trajectory = trajectory_from_result(
        result, robot, args.rate, source=f"result file {args.result}"
    )
    planner = result.get("planner", {})
    source = {"result": str(args.result), "planner": planner.get("name")}
    write_trajectory(args.out, trajectory, robot, args.rate, source)
    t = trajectory
    print(
        f"{robot.name}: {len(t.step_times_s)} planned configurations, {len(t.joint_names)} "
        f"actuators, {t.duration_s:.3f} s (travel bound {t.travel_bound_s:.3f} s), peak "
        f"velocity {t.peak_velocity_fraction.max():.3f} and acceleration "
        f"{t.peak_acceleration_fraction.max():.3f} of the limits, {len(t.time_s)} samples; "
        f"wrote {args.out}"
    )
    if not t.completed:
        print(f"note: {t.status}")
    return 0


def _cmd_animate(args: argparse.Namespace) -> int:
    from contiplan.viz._deps import check_dpi
    from contiplan.viz.animation import animate_result
    from contiplan.viz.run import load_run

    check_output_file(args.out, "animation file")
    check_dpi(args.dpi)
    run = load_run(args.result)
    out = animate_result(
        run, args.out, fps=args.fps, max_frames=args.max_frames, dpi=args.dpi,
        progress=sys.stderr.isatty(),
    )  # fmt: skip
    print(f"{run.label}: {run.steps} steps animated; wrote {out}")
    return 0


def _cmd_view_live(args: argparse.Namespace) -> int:
    from contiplan.serving.session import Session
    from contiplan.viz.live import LiveViewer

    session = Session(**_session_options(args))
    viewer = LiveViewer(session, rate_hz=args.rate, record_path=args.out).start(port=args.port)
    print(
        f"live {session.planner.name} on {session.robot.name} at {viewer.url}; Record writes "
        f"{args.out} (Ctrl-C to stop)",
        flush=True,
    )
    viewer.wait()
    return 0


def _cmd_view(args: argparse.Namespace) -> int:
    from contiplan.viz.run import load_run
    from contiplan.viz.viewer import serve

    live_only = [f"--{n}" for n in ("robot", "obstacles") if getattr(args, n) is not None]
    if args.live:
        if args.results:
            raise InvalidInputError("view --live takes no result files")
        if args.robot is None:
            raise InvalidInputError("view --live needs --robot")
        return _cmd_view_live(args)
    if not args.results:
        raise InvalidInputError("view needs result file(s), or --live --robot R")
    if live_only or args.param:
        raise InvalidInputError(f"{', '.join(live_only or ['--param'])} applies to view --live")
    runs = [load_run(path) for path in args.results]
    viewer = serve(runs, port=args.port)
    print(f"viewer of {len(runs)} run(s) at {viewer.url} (Ctrl-C to stop)", flush=True)
    viewer.wait()
    return 0


def _cmd_serve(args: argparse.Namespace) -> int:
    from contiplan.serving.server import CurveKeys, Server

    curve = None
    if args.curve_secret is not None or args.curve_clients is not None:
        if args.curve_secret is None or args.curve_clients is None:
            raise InvalidInputError("CURVE needs both --curve-secret and --curve-clients")
        curve = CurveKeys(FilePath(args.curve_secret), FilePath(args.curve_clients))
    server = Server(
        **_session_options(args), bind=args.bind, idle_timeout_s=args.idle_timeout,
        allow_remote=args.allow_remote, curve=curve, cycle_s=args.cycle,
        target_period_s=args.target_period, busy_poll_s=args.busy_poll_ms / 1000.0,
        record_dir=args.record_dir, realtime_priority=args.realtime_priority,
        cpu_latency_us=args.cpu_latency_us,
    )  # fmt: skip

    def announce(endpoint: str) -> None:
        print(f"serving {args.planner} on {endpoint} (SIGTERM or Ctrl-C to stop)", flush=True)

    server.serve_until_signalled(announce)
    return 0


def _session_arguments(parser: argparse.ArgumentParser, note: str, robot_required: bool) -> None:
    """The options of a steering session (serve, view --live)."""
    parser.add_argument("--robot", required=robot_required, help=f"{note}sim3, proto2 or a TOML")
    parser.add_argument("--planner", default="pahf-refine", help=f"{note}planner (pahf-refine)")
    parser.add_argument(
        "--param", action="append", default=[], metavar="KEY=VALUE",
        help=f"{note}planner option (repeatable)",
    )  # fmt: skip
    parser.add_argument("--obstacles", help=f"{note}scene TOML file")
    parser.add_argument("--step", type=float, default=2.0, help=f"{note}path step in mm (2)")


def _session_options(args: argparse.Namespace) -> dict[str, object]:
    """Session keyword arguments (robot, planner, scene, params, step_mm) from the options."""
    scene = None
    if args.obstacles is not None:
        from contiplan.obstacles.loading import load_scene

        scene = load_scene(args.obstacles)
    params = dict(_parse_param(text) for text in args.param)
    return {"robot": args.robot, "planner": args.planner, "scene": scene, "params": params,
            "step_mm": args.step}  # fmt: skip


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``contiplan`` command."""
    from contiplan.planners.registry import planner_names

    parser = _Parser(prog="contiplan", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"contiplan {__version__}")
    commands = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    track = commands.add_parser("track", help="follow a path with a planner, write RESULT.json")
    track.add_argument("--robot", required=True, help="sim3, proto2 or a robot TOML file")
    track.add_argument(
        "--path", required=True, help="pcc:L1,..,Ln,phi1,..,phin,theta1,..,thetan or a CSV file"
    )
    track.add_argument("--planner", required=True, help=f"one of {', '.join(planner_names())}")
    track.add_argument("--iv", help="PAHF's auxiliary-point parameters kL,theta_rot,theta_y")
    track.add_argument("--iv-model", help="IV model file to predict the IV (planners taking one)")
    track.add_argument(
        "--param", action="append", default=[], metavar="KEY=VALUE",
        help="planner option, e.g. particles=50 or tolerance_mm=1e-4 (repeatable)",
    )  # fmt: skip
    track.add_argument("--step", type=float, default=2.0, help="path step in mm (default 2)")
    track.add_argument("--obstacles", help="scene TOML file")
    track.add_argument("--out", required=True, help="result JSON file")
    track.set_defaults(func=_cmd_track)

    demo = commands.add_parser("demo", help="PAHF on Paths 1-3 of sim3; prints a table")
    demo.add_argument("--out", default="demo-out", help="output folder (default demo-out)")
    demo.add_argument("--planner", default="pahf", help="planner name (default pahf)")
    demo.add_argument("--step", type=float, default=2.0, help="path step in mm (default 2)")
    demo.set_defaults(func=_cmd_demo)

    dataset = commands.add_parser("dataset", help="IV dataset: random paths x grid IVs, IV_best")
    dataset.add_argument("--robot", required=True, help="sim3, proto2 or a robot TOML file")
    dataset.add_argument("--paths", type=int, required=True, help="number of random paths")
    dataset.add_argument("--seed", type=int, default=0, help="sampler seed (default 0)")
    dataset.add_argument("--out", required=True, help="dataset .npz file (resumes if unfinished)")
    dataset.add_argument("--step", type=float, default=2.0, help="path step in mm (default 2)")
    dataset.add_argument("--workers", type=int, default=1, help="local worker processes")
    dataset.add_argument("--scheduler", help="Dask scheduler address tcp://HOST:PORT")
    dataset.add_argument("--progress", action="store_true", help="progress bar even if not a tty")
    dataset.set_defaults(func=_cmd_dataset)

    train = commands.add_parser("train", help="train the IV network on a dataset")
    train.add_argument("data", help="dataset .npz file")
    train.add_argument("--out", required=True, help="model .npz file")
    train.add_argument("--seed", type=int, default=0, help="split and initialisation seed")
    train.add_argument(
        "--output", default="grid_scores", choices=["grid_scores", "offset"],
        help="network output: a score per grid IV (default) or direct IV regression",
    )  # fmt: skip
    train.set_defaults(func=_cmd_train)

    evaluate = commands.add_parser(
        "evaluate-model", help="predicted IV vs grid oracle and IV1-IV3 on fresh paths"
    )
    evaluate.add_argument("model", help="model .npz file")
    evaluate.add_argument("--paths", type=int, default=200, help="number of fresh paths")
    evaluate.add_argument("--seed", type=int, default=0, help="seed of the evaluation paths")
    evaluate.set_defaults(func=_cmd_evaluate_model)

    plot = commands.add_parser(
        "plot", help="figure of a run (3D and top views, deviation) or of a trajectory"
    )
    plot.add_argument("result", help="contiplan.track/1 or contiplan.trajectory/1 JSON file")
    plot.add_argument("--out", required=True, help="figure file: .png, .svg, .pdf or .jpg")
    plot.add_argument("--snapshots", type=int, default=5, help="robot postures drawn (default 5)")
    plot.add_argument("--dpi", type=float, default=100.0, help="resolution (default 100)")
    plot.set_defaults(func=_cmd_plot)

    trajectory = commands.add_parser(
        "trajectory", help="time-optimal actuator trajectory of a result, within the limits"
    )
    trajectory.add_argument("result", help="result JSON file (contiplan.track/1)")
    trajectory.add_argument(
        "--robot", required=True, help="robot TOML with [segment.actuation] and [segment.limits]"
    )
    trajectory.add_argument("--out", required=True, help="trajectory file: .json, .csv or .mcap")
    trajectory.add_argument(
        "--rate", type=float, default=100.0, help="samples per second (default 100)"
    )
    trajectory.set_defaults(func=_cmd_trajectory)

    recording_help = {
        "--columns": "rename recording columns first, OLD=NEW,OLD=NEW",
        "--flip": "comma-separated columns whose sign is flipped (after renaming); "
        "'actuators' flips every actuator column",
    }
    calibrate = commands.add_parser(
        "calibrate", help="fit the robot's model to recorded actuator positions and tips"
    )
    calibrate.add_argument("--robot", required=True, help="nominal robot TOML with actuation")
    calibrate.add_argument("--data", required=True, help="training recording CSV")
    calibrate.add_argument("--out", required=True, help="calibrated robot TOML to write")
    calibrate.add_argument("--validate", help="recording CSV to evaluate on (never fitted)")
    calibrate.add_argument("--report", help="contiplan.calibration/1 JSON report to write")
    calibrate.add_argument("--plot", help="figure to write: .png, .svg, .pdf or .jpg")
    calibrate.add_argument(
        "--groups",
        help="parameter groups to fit, comma-separated, or 'all' (default: frame, "
        "offset, deviation, distance, slack, stiffness; see docs/calibration.md)",
    )
    calibrate.add_argument(
        "--no-ablation", action="store_true", help="skip the per-group refits of the report"
    )
    forward = commands.add_parser(
        "forward", help="predicted tips of a recording's actuator positions, row by row"
    )
    forward.add_argument("--robot", required=True, help="robot TOML (calibrated or nominal)")
    forward.add_argument("--actuators", required=True, help="recording CSV (tips optional)")
    forward.add_argument("--out", required=True, help="CSV of predicted tips to write")
    forward.add_argument("--joints", action="store_true", help="add the joint points p0..pn")
    for command in (calibrate, forward):
        for option, text in recording_help.items():
            command.add_argument(option, help=text)
    calibrate.set_defaults(func=_cmd_calibrate)
    forward.set_defaults(func=_cmd_forward)

    animate = commands.add_parser("animate", help="animation of a run (.gif, or .mp4 with ffmpeg)")
    animate.add_argument("result", help="result JSON file (contiplan.track/1)")
    animate.add_argument("--out", required=True, help="animation file: .gif or .mp4")
    animate.add_argument("--fps", type=float, default=10.0, help="frames per second (default 10)")
    animate.add_argument("--max-frames", type=int, default=120, help="most frames (default 120)")
    animate.add_argument("--dpi", type=float, default=80.0, help="resolution (default 80)")
    animate.set_defaults(func=_cmd_animate)

    view = commands.add_parser("view", help="interactive 3D viewer in the browser (localhost)")
    view.add_argument("results", nargs="*", help="result JSON file(s), shown side by side")
    view.add_argument("--port", type=int, default=8080, help="port on 127.0.0.1 (default 8080)")
    view.add_argument("--live", action="store_true", help="steer a robot: drag the target")
    _session_arguments(view, "--live: ", robot_required=False)
    view.add_argument("--rate", type=float, default=20.0, help="--live: path points a second")
    view.add_argument("--out", default="live-run.json", help="--live: file Record writes")
    view.set_defaults(func=_cmd_view)

    serve = commands.add_parser(
        "serve", help="steer a robot over ZeroMQ: a session a client (docs/serving.md)"
    )
    _session_arguments(serve, "", robot_required=True)
    serve.add_argument("--bind", default="tcp://127.0.0.1:5555", help="ZeroMQ endpoint")
    serve.add_argument(
        "--idle-timeout", type=float, default=60.0, help="free a silent client's session (s)"
    )
    serve.add_argument(
        "--allow-remote", action="store_true", help="allow a non-loopback --bind (CURVE only)"
    )
    serve.add_argument("--curve-secret", help="the server's .key_secret file (zmq.auth)")
    serve.add_argument("--curve-clients", help="folder of allowed clients' .key files")
    serve.add_argument(
        "--record-dir",
        help="record writes only here, by names relative to it (needed for record with "
        "--allow-remote)",
    )
    serve.add_argument("--cycle", type=float, default=0.001, help="set-point cycle in s (0.001)")
    serve.add_argument("--target-period", type=float, help="s between a client's steps")
    serve.add_argument(
        "--busy-poll-ms", type=float, default=0.0,
        help="after each request, poll without sleeping this long (ms): lower latency, a busy core",
    )  # fmt: skip
    serve.add_argument(
        "--realtime-priority", type=int, metavar="N",
        help="serve at SCHED_FIFO priority N (1-99; root or CAP_SYS_NICE): a shorter tail on a "
        "loaded machine, but the server's work then preempts ordinary processes",
    )  # fmt: skip
    serve.add_argument(
        "--cpu-latency-us", type=int, metavar="US",
        help="hold every CPU to wake within US us while serving (Linux CPU latency QoS; root): "
        "0 keeps idle CPUs polling, a faster round trip, but busy CPUs machine-wide",
    )  # fmt: skip
    serve.set_defaults(func=_cmd_serve)

    reproduce = commands.add_parser("reproduce", help="reproduce a table or figure of the paper")
    reproduce.add_argument("name", help="table2, table3, table4, fig7, fig8 or fig9")
    reproduce.add_argument("--out", required=True, help="output folder")
    reproduce.set_defaults(func=_cmd_reproduce)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except ContiplanError as exc:
        print(f"contiplan: error: {one_line(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("contiplan: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:
        # Not bad input but a bug: say so in one line (CONTIPLAN_TRACEBACK=1 shows where).
        if os.environ.get("CONTIPLAN_TRACEBACK"):
            raise
        print(
            f"contiplan: internal error (a bug; please report it with this line): "
            f"{type(exc).__name__}: {exc}",
            file=sys.stderr,
        )
        return 1


if __name__ == "__main__":
    sys.exit(main())
