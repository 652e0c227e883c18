"""Clearance against large meshes: step times against the triangle count, load times, memory.

sim3 tracks Path3 (step 2 mm) past a ball of radius 15 mm placed where plain PAHF's body
bulges out of the track at the last step, 2 mm from the body (``safe_distance`` 5 mm, so the
posture adjustment works on every run). The ball is given once as a sphere primitive and then
as closed icosphere meshes (320 to 1,310,720 triangles, subdivisions 2 to 8) written to STL
files and loaded through a scene file: first without a cache (the index is built and cached
next to the file), then again from the cache. For each scene, in this one run: PAHF with the
posture adjustment and pahf-refine, median and p99 single-step times over ``--repeats`` runs,
reported also as ratios to the primitive's, and the p99 over steps of each step's best time
over the repeats (the shared machine preempts single steps by milliseconds; a preempted step is
rarely slow in every repeat); the index's memory against the mesh's own triangle array. Then
the same mesh with a sampled distance grid (``sdf = {spacing, band}``, docs/obstacles.md), in the
same run: its build time (the first load, the index then coming from its cache), its load from
the cache, its memory, the step times with it, and the CPU time of one point's distance near the
surface, grid against tree.

Goals (issue 17) at 1.3 M triangles: PAHF + adjustment median <= 50 us and p99 <= 300 us,
pahf-refine median <= 150 us, load <= 30 s first and <= 3 s from the cache, index memory
<= 10x the mesh's arrays. Writes ``docs/img/mesh_step_time.png``.

    .venv/bin/python benchmarks/bench_mesh.py [--max-subdivisions 8] [--repeats 5] [--dir D]
        [--sdf-spacing 0.5] [--sdf-band 12]
"""

from __future__ import annotations

import argparse
import io
import sys
import tempfile
import time
from pathlib import Path as FilePath

import numpy as np

from contiplan.experiments.tables import markdown_table
from contiplan.io import atomic_write_bytes
from contiplan.kinematics.pcc import backbone_points
from contiplan.kinematics.robot import load_robot
from contiplan.metrics import SAMPLES_PER_SEGMENT, reference_track
from contiplan.obstacles import Scene, Sphere, load_scene, point_distances
from contiplan.obstacles.bvh import cache_path
from contiplan.obstacles.sdf import sdf_cache_path
from contiplan.paths.path import Path
from contiplan.paths.polyline import nearest_points
from contiplan.planners.pahf import PAHF
from contiplan.planners.pahf_refine import PAHFRefine
from contiplan.scenarios import SIM3_PATHS

BALL_RADIUS_MM = 15.0
GAP_MM = 2.0
SAFE_MM = 5.0
STEP_MM = 2.0
GOALS = {"pahf_median_us": 50.0, "pahf_p99_us": 300.0, "refine_median_us": 150.0,
         "load_first_s": 30.0, "load_cached_s": 3.0, "memory_ratio": 10.0}  # fmt: skip
FIGURE = FilePath(__file__).resolve().parent.parent / "docs" / "img" / "mesh_step_time.png"


def place_ball(robot, path: Path) -> np.ndarray:
    """Centre of the ball: on the far side of the plain body's sample farthest from the track."""
    plain = PAHF(robot).track(path)
    samples = backbone_points(plain.configs[-1], SAMPLES_PER_SEGMENT)
    track, start = reference_track(plain.configs[0], path.points)
    _, away = nearest_points(samples, track[: start + len(path)])
    s = int(np.argmax(np.linalg.norm(away, axis=1)))
    direction = away[s] / np.linalg.norm(away[s])
    return samples[s] + direction * (float(robot.radius.max()) + GAP_MM + BALL_RADIUS_MM)


def write_mesh_scene(
    folder: FilePath, subdivisions: int, centre: np.ndarray, sdf: str = ""
) -> FilePath:
    """An icosphere STL (inscribed in the ball) and a scene file naming it (with ``sdf``, an
    inline table, its grid; then the STL is the one already written)."""
    import trimesh

    stl = folder / f"ball{subdivisions}.stl"
    if not sdf:
        trimesh.creation.icosphere(subdivisions=subdivisions, radius=BALL_RADIUS_MM).export(stl)
        cache_path(stl).unlink(missing_ok=True)
    sdf_cache_path(stl).unlink(missing_ok=True)
    scene = folder / f"ball{subdivisions}{'-sdf' if sdf else ''}.toml"
    scene.write_text(
        f'safe_distance = {SAFE_MM}\nname = "ball{subdivisions}"\n[[mesh]]\n'
        f'file = "{stl.name}"\nsolid = true\ntranslate = {[float(v) for v in centre]}\n'
        + (f"sdf = {sdf}\n" if sdf else ""),
        encoding="utf-8",
    )
    return scene


def load_twice(scene_file: FilePath) -> tuple[Scene, float, float]:
    """The scene, the time of its first load and of its second (from the caches), s."""
    tic = time.perf_counter()
    load_scene(scene_file)
    first = time.perf_counter() - tic
    tic = time.perf_counter()
    scene = load_scene(scene_file)
    return scene, first, time.perf_counter() - tic


def step_times(planner_type, robot, path: Path, scene: Scene, repeats: int) -> np.ndarray:
    """Single-step times (us) of ``repeats`` runs after one warm-up run, shape (repeats, k)."""
    planner = planner_type(robot, scene=scene)
    planner.track(path)  # compile and warm
    return np.array([planner.track(path).step_time_s for _ in range(repeats)]) * 1e6


def measure(robot, path: Path, scene: Scene, repeats: int) -> dict[str, float]:
    pahf = step_times(PAHF, robot, path, scene, repeats)
    refine = step_times(PAHFRefine, robot, path, scene, repeats)
    result = PAHF(robot, scene=scene).track(path, scene=scene)
    # the best of the repeats for each step: a step the shared machine preempted in one run
    # is not slow in all of them
    return {
        "pahf_median_us": float(np.median(pahf)),
        "pahf_p99_us": float(np.percentile(pahf, 99)),
        "pahf_best_p99_us": float(np.percentile(pahf.min(axis=0), 99)),
        "refine_median_us": float(np.median(refine)),
        "refine_p99_us": float(np.percentile(refine, 99)),
        "min_clearance_mm": float(result.extra["min_clearance_mm"]),
        "adjusted_steps": int(result.extra["adjusted_steps"]),
    }


def query_us(scene: Scene, centre: np.ndarray, band: float, repeats: int) -> float:
    """Median CPU time (us) of one point's signed distance (no bound) over 20,000 points 0 to
    ``band - 2 mm`` outside the ball's surface (the grid's range, where bodies come near)."""
    rng = np.random.default_rng(0)
    direction = rng.normal(size=(20_000, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    points = centre + direction * (BALL_RADIUS_MM + rng.uniform(0, band - 2.0, (20_000, 1)))
    point_distances(scene, points[:10])  # compile
    times = []
    for _ in range(repeats):
        tic = time.process_time()
        point_distances(scene, points)
        times.append((time.process_time() - tic) / len(points) * 1e6)
    return float(np.median(times))


def write_figure(rows: list[dict], primitive: dict[str, float], out: FilePath) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    triangles = [r["triangles"] for r in rows]
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for key, label, colour in (("pahf_median_us", "PAHF + adjustment, median", "C0"),
                               ("pahf_p99_us", "PAHF + adjustment, p99", "C0"),
                               ("pahf_best_p99_us", "PAHF + adjustment, p99 of per-step best",
                                "C2"),
                               ("refine_median_us", "pahf-refine, median", "C1")):  # fmt: skip
        style = "-." if "best" in key else "--" if "p99" in key else "-"
        ax.plot(triangles, [r[key] for r in rows], style, marker="o", color=colour, label=label)
        ax.axhline(primitive[key], color=colour, lw=0.8, ls=":", alpha=0.8)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("triangles in the mesh")
    ax.set_ylabel("single-step time (us)")
    ax.set_title("sim3, Path3, closed icosphere near the body\n"
                 "(dotted: the same ball as a sphere primitive, same run)", fontsize=9)  # fmt: skip
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=120)
    plt.close(fig)
    atomic_write_bytes(out, buffer.getvalue())


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--max-subdivisions", type=int, default=8)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--dir", type=FilePath, default=None, help="folder for the meshes")
    parser.add_argument("--figure", type=FilePath, default=FIGURE)
    parser.add_argument("--sdf-spacing", type=float, default=0.5, help="mm; 0: no grid runs")
    parser.add_argument("--sdf-band", type=float, default=12.0, help="mm")
    args = parser.parse_args(argv)
    robot = load_robot("sim3")
    path = Path.from_pcc(robot, SIM3_PATHS["Path3"], STEP_MM)
    centre = place_ball(robot, path)
    started = time.perf_counter()
    primitive = measure(
        robot, path, Scene((Sphere(centre, BALL_RADIUS_MM),), SAFE_MM), args.repeats
    )
    rows: list[dict] = []
    sdf_rows: list[dict] = []
    with tempfile.TemporaryDirectory() as temporary:
        folder = args.dir or FilePath(temporary)
        folder.mkdir(parents=True, exist_ok=True)
        for subdivisions in range(2, args.max_subdivisions + 1):
            scene, first, cached = load_twice(write_mesh_scene(folder, subdivisions, centre))
            mesh = scene.obstacles[0]
            row = {"triangles": len(mesh.triangles), "load_first_s": first,
                   "load_cached_s": cached,
                   "memory_ratio": mesh.index.nbytes / mesh.triangles.nbytes}  # fmt: skip
            row.update(measure(robot, path, scene, args.repeats))
            row["query_us"] = query_us(scene, centre, args.sdf_band, args.repeats)
            rows.append(row)
            print(f"{row['triangles']:>9} triangles: PAHF {row['pahf_median_us']:.0f} us, "
                  f"refine {row['refine_median_us']:.0f} us", file=sys.stderr)  # fmt: skip
            if args.sdf_spacing > 0:
                sdf = f"{{spacing = {args.sdf_spacing}, band = {args.sdf_band}}}"
                scene, first, cached = load_twice(
                    write_mesh_scene(folder, subdivisions, centre, sdf)
                )
                grid = scene.obstacles[0].sdf
                row = {"triangles": len(mesh.triangles), "grid": grid.values.shape,
                       "error_mm": grid.error, "grid_build_s": first, "grid_cached_s": cached,
                       "grid_mib": grid.values.nbytes / 2**20}  # fmt: skip
                row.update(measure(robot, path, scene, args.repeats))
                row["query_us"] = query_us(scene, centre, args.sdf_band, args.repeats)
                sdf_rows.append(row)
    table = [{"triangles": "sphere primitive", "load first (s)": "-", "load cached (s)": "-",
              "index memory": "-", "PAHF median / primitive's": "1.00x",
              "PAHF median (us)": f"{primitive['pahf_median_us']:.1f}",
              "PAHF p99 (us)": f"{primitive['pahf_p99_us']:.0f}",
              "PAHF p99 best of repeats (us)": f"{primitive['pahf_best_p99_us']:.0f}",
              "refine median (us)": f"{primitive['refine_median_us']:.1f}",
              "refine p99 (us)": f"{primitive['refine_p99_us']:.0f}",
              "adjusted steps": primitive["adjusted_steps"],
              "min clearance (mm)": f"{primitive['min_clearance_mm']:.3f}"}]  # fmt: skip
    for r in rows:
        table.append({"triangles": f"{r['triangles']:,}",
                      "load first (s)": f"{r['load_first_s']:.2f}",
                      "load cached (s)": f"{r['load_cached_s']:.2f}",
                      "index memory": f"{r['memory_ratio']:.1f}x",
                      "PAHF median / primitive's":
                          f"{r['pahf_median_us'] / primitive['pahf_median_us']:.2f}x",
                      "PAHF median (us)": f"{r['pahf_median_us']:.1f}",
                      "PAHF p99 (us)": f"{r['pahf_p99_us']:.0f}",
                      "PAHF p99 best of repeats (us)": f"{r['pahf_best_p99_us']:.0f}",
                      "refine median (us)": f"{r['refine_median_us']:.1f}",
                      "refine p99 (us)": f"{r['refine_p99_us']:.0f}",
                      "adjusted steps": r["adjusted_steps"],
                      "min clearance (mm)": f"{r['min_clearance_mm']:.3f}"})  # fmt: skip
    print(markdown_table(table))
    if sdf_rows:
        print(f"\nWith a sampled distance grid (spacing {args.sdf_spacing} mm, band "
              f"{args.sdf_band} mm), same run; the exact tree's medians beside:")  # fmt: skip
        exact = {r["triangles"]: r for r in rows}
        print(markdown_table([
            {"triangles": f"{r['triangles']:,}", "grid nodes": "x".join(map(str, r["grid"])),
             "error bound (mm)": f"{r['error_mm']:.3f}",
             "grid build (s)": f"{r['grid_build_s']:.2f}",
             "grid cached load (s)": f"{r['grid_cached_s']:.2f}",
             "grid memory (MiB)": f"{r['grid_mib']:.1f}",
             "point query near the surface, grid / tree (us)":
                 f"{r['query_us']:.3f} / {exact[r['triangles']]['query_us']:.3f}",
             "PAHF median (us)": f"{r['pahf_median_us']:.1f}",
             "PAHF median, tree (us)": f"{exact[r['triangles']]['pahf_median_us']:.1f}",
             "PAHF p99 (us)": f"{r['pahf_p99_us']:.0f}",
             "PAHF p99 best of repeats (us)": f"{r['pahf_best_p99_us']:.0f}",
             "refine median (us)": f"{r['refine_median_us']:.1f}",
             "refine median, tree (us)": f"{exact[r['triangles']]['refine_median_us']:.1f}",
             "refine p99 (us)": f"{r['refine_p99_us']:.0f}",
             "adjusted steps": r["adjusted_steps"],
             "min clearance (mm)": f"{r['min_clearance_mm']:.3f}"}
            for r in sdf_rows
        ]))  # fmt: skip
    largest = rows[-1]
    print(f"\nGoals at {largest['triangles']:,} triangles:")
    for key, goal in GOALS.items():
        verdict = "met" if largest[key] <= goal else "MISSED"
        print(f"- {key}: {largest[key]:.3g} (goal <= {goal:g}) {verdict}")
    write_figure(rows, primitive, args.figure)
    print(f"\nFigure: {args.figure}; {time.perf_counter() - started:.0f} s in all.")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
