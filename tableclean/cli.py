"""The ``tableclean`` command line.

Commands:
    demo: load both robots and place each tool on its table (the main job until
        the end-to-end pipeline lands).
    calibrate: compute the virtual camera's G correction (paper 1 eq. 4) from
        ArUco markers on the table, from a camera image or the simulated world.
    train: train the GMM planner (paper 1) or the Deep-DMP planner (paper 2) on a data set,
        with checkpoints, resume, metrics.csv and curves.png (``tableclean.learning.train``).
    generate: make a demonstration data set (iCub wipes, paper 1, or KUKA sweeps, paper 2),
        resumable, with a progress bar and worker processes.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from tableclean.control import ToolPlacer
from tableclean.errors import (
    CalibrationFileError,
    GenerationError,
    ImageFormatError,
    JointValueError,
    TableCleanError,
)
from tableclean.learning.train import add_train_arguments, run_from_args
from tableclean.robots import ARMS, ICubArmModel, RobotModel, load_robot

if TYPE_CHECKING:
    from tableclean.sim.wipe_demos import GenerationReport


def _place_on_table(robot: RobotModel, height: float | None) -> dict[str, object]:
    ws = robot.workspace
    z = ws.heights[0] if height is None else height
    target = np.array([np.mean(ws.reach_x), np.mean(ws.reach_y), z])
    result = ToolPlacer(robot).place(target, require_convergence=True)
    return {
        "robot": robot.name,
        "free_joints": list(robot.joint_names),
        "tool_frame": robot.tool_frame,
        "target_m": target.round(4).tolist(),
        "tool_position_m": result.tool_pose[:3, 3].round(4).tolist(),
        "tool_z_axis": result.tool_pose[:3, 2].round(4).tolist(),
        "position_error_mm": round(result.position_error * 1e3, 3),
        "orientation_error_rad": round(result.orientation_error, 5),
        "qp_steps": result.iterations,
        "q_deg": np.rad2deg(result.q).round(2).tolist(),
    }


def _demo(args: argparse.Namespace) -> int:
    reports = [_place_on_table(load_robot("icub", arm), args.height) for arm in args.arms]
    reports.append(_place_on_table(load_robot("kuka"), None))
    if args.json:
        print(json.dumps(reports, indent=2))
        return 0
    for r in reports:
        print(f"{r['robot']}: {len(r['free_joints'])} free joints ({', '.join(r['free_joints'])})")  # type: ignore[arg-type]
        print(
            f"  {r['tool_frame']} placed on the table at {r['tool_position_m']} m "
            f"(target {r['target_m']}), tool z {r['tool_z_axis']}"
        )
        print(
            f"  error {r['position_error_mm']} mm, {r['orientation_error_rad']} rad "
            f"after {r['qp_steps']} placo QP steps; q = {r['q_deg']} deg"
        )
    return 0


def _at_least(minimum: int) -> Callable[[str], int]:
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer >= {minimum}; got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"expected an integer >= {minimum}; got {value}")
        return value

    return parse


def _parse_q_deg(text: str, robot: RobotModel) -> np.ndarray:
    try:
        values = [float(v) for v in text.replace(",", " ").split()]
    except ValueError:
        raise JointValueError(f"--q must be {robot.nq} numbers in degrees; got {text!r}") from None
    return robot.check_q(np.deg2rad(values), within_limits=False, name="--q")


def _parse_head(text: str) -> dict[str, float]:
    locked: dict[str, float] = {}
    for item in text.replace(" ", "").split(","):
        name, _, value = item.partition("=")
        try:
            locked[name] = float(np.deg2rad(float(value)))
        except ValueError:
            raise JointValueError(
                f"--head must be joint=degrees pairs like neck_pitch=-35,eyes_tilt=-25; got {text!r}"
            ) from None
    return locked


def _read_image(path: str) -> np.ndarray:
    import cv2

    bgr = cv2.imread(path, cv2.IMREAD_COLOR)
    if bgr is None:
        raise ImageFormatError(f"cannot read the image {path}: missing, or not an image OpenCV can decode")
    return np.asarray(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))


def _read_marker_positions(path: str) -> dict[int, np.ndarray]:
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
        ids, positions = data["ids"], np.array(data["positions_m"], dtype=float)
        if positions.shape != (len(ids), 3) or not np.isfinite(positions).all():
            raise ValueError(f"positions_m must be {len(ids)} finite [x, y, z]")
        return {int(i): p for i, p in zip(ids, positions, strict=True)}
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise CalibrationFileError(
            f"cannot read the marker positions {path} ({exc}); expected JSON "
            '{"ids": [0, 1, ...], "positions_m": [[x, y, z], ...]} in frame O [m]'
        ) from exc


def _calibrate(args: argparse.Namespace) -> int:
    from tableclean.sim import CalibrationWorld, KinematicErrors
    from tableclean.vision import (
        LEFT_SECTION,
        RIGHT_SECTION,
        MarkerView,
        PinholeCamera,
        TableMarkers,
        VirtualCamera,
        calibrate_table,
        calibration_figure,
        marker_errors,
        save_png,
    )

    robot = ICubArmModel(args.arm, _parse_head(args.head) if args.head else None)
    section = RIGHT_SECTION if args.eye == "right" else LEFT_SECTION
    camera = PinholeCamera.load_ini(args.camera, section) if args.camera else PinholeCamera()
    virtual = VirtualCamera(robot, camera, args.table_height, eye=args.eye)
    check_views: list[MarkerView] = []
    if args.image:
        if args.q and len(args.q) != len(args.image):
            raise JointValueError(
                f"give one --q per --image; got {len(args.q)} --q for {len(args.image)} images"
            )
        qs = [_parse_q_deg(t, robot) for t in args.q] if args.q else [robot.neutral()] * len(args.image)
        views = [MarkerView(q, _read_image(p)) for q, p in zip(qs, args.image, strict=True)]
        if args.markers:
            positions = _read_marker_positions(args.markers)
        else:  # the default layout, assumed placed exactly
            layout = TableMarkers.grid(robot.workspace)
            positions = {
                i: np.append(c, args.table_height) for i, c in zip(layout.ids, layout.centres, strict=True)
            }
        source = f"{len(views)} image(s)"
    else:
        errors = KinematicErrors.none() if args.no_errors else KinematicErrors.default_for(args.arm)
        world = CalibrationWorld(
            robot, args.table_height, errors=errors, camera=camera, eye=args.eye, seed=args.seed
        )
        measured = world.measure_markers()
        positions = dict(zip(measured.ids, measured.positions, strict=True))
        qs = [robot.neutral(), *world.postures(args.views - 1, seed=args.seed, spread=0.5)]
        views = [MarkerView(q, world.capture(q)) for q in qs]
        check_views = [
            MarkerView(q, world.capture(q)) for q in world.postures(args.check, seed=args.seed + 1)
        ]
        source = "the simulated world, " + ("error-free" if args.no_errors else "with kinematic errors")

    calibration = calibrate_table(virtual, views, positions)
    figure = calibration_figure(calibration, virtual, views[0].image)
    checked = None
    if check_views:
        before, after = marker_errors(calibration.virtual_camera(robot), check_views, positions)
        checked = (float(np.mean(before)), float(np.mean(after))) if len(before) else None
    out = Path(args.out or f"out/calibration_{args.arm}.json")
    png = Path(args.png or out.with_suffix(".png"))
    calibration.save(out)
    save_png(png, figure)

    inl = calibration.inliers
    report = {
        "robot": robot.name,
        "eye": args.eye,
        "table_height_m": args.table_height,
        "source": source,
        "views": len(views),
        "markers": list(calibration.marker_ids),
        "outliers": calibration.outlier_ids,
        "error_before_px": round(calibration.mean_error_before, 3),
        "error_after_px": round(calibration.mean_error_after, 3),
        "max_error_after_px": round(float(np.max(calibration.error_after[inl])), 3),
        "other_postures_error_px": None if checked is None else [round(v, 3) for v in checked],
        "calibration": str(out),
        "figure": str(png),
    }
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    print(
        f"{robot.name}, {args.eye} camera, table at h_t = {args.table_height:+.3f} m: "
        f"{len(calibration.marker_ids)} ArUco markers in {len(views)} view(s) from {source}"
    )
    print(
        f"marker error: {calibration.mean_error_before:.1f} px -> {calibration.mean_error_after:.1f} px "
        f"(mean over {int(inl.sum())} observations; max after "
        f"{report['max_error_after_px']:.2f} px; outliers: {calibration.outlier_ids or 'none'})"
    )
    if checked is not None:
        print(f"{len(check_views)} other postures, same G: {checked[0]:.1f} px -> {checked[1]:.1f} px")
    print(f"wrote {out}")
    print(f"wrote {png}")
    return 0


#: Default demonstration counts: paper 1 recorded 659 wipes, paper 2 generated 50 sweeps.
_DEFAULT_COUNTS = {"wipe-marker": 659, "wipe-lentils": 659, "wipe": 659, "sweep": 50}


def _generate_sweep(out: Path, count: int, seed: int, progress: bool) -> GenerationReport:
    """Write ``count`` sweep motions to ``out`` in atomic batches, resuming what the file holds."""
    import math
    import time

    from tqdm import tqdm

    from tableclean.learning.demo_dataset import DatasetWriter, SplitConfig, SweepDemo
    from tableclean.sim.sweep_demos import SWEEP_SETTINGS, make_sweep_demos
    from tableclean.sim.wipe_demos import GenerationReport, default_batch_size

    start = time.perf_counter()
    batch = default_batch_size(count)
    with DatasetWriter(out, SweepDemo, settings=SWEEP_SETTINGS, seed=seed) as writer:
        done = writer.existing_count()
        if done > count:
            raise GenerationError(f"{out} already holds {done} sweeps, more than the {count} asked for")
        made = time.perf_counter()
        with tqdm(total=count, initial=done, desc="sweep demos", unit="demo", disable=not progress) as bar:
            for first in range(done, count, batch):
                demos = make_sweep_demos(min(batch, count - first), seed, first=first)
                writer.append_batch(demos)
                bar.update(len(demos))
        made = time.perf_counter() - made
        split = writer.finalise(SplitConfig(0.7, seed=seed))
        total = writer.existing_count()
    per_demo = made / (count - done) if count > done else math.nan
    return GenerationReport(out, total, done, time.perf_counter() - start, per_demo, split)


def _generate(args: argparse.Namespace) -> int:
    from tableclean.sim.wipe_demos import WipeDemoSettings, generate_wipe_dataset

    count = _DEFAULT_COUNTS[args.task] if args.count is None else args.count
    out = Path(args.out or f"out/{args.task}_demos.h5")
    try:
        if args.task == "sweep":
            report = _generate_sweep(out, count, args.seed, not args.no_progress)
        else:
            settings = WipeDemoSettings(task=args.task, arm=args.arm, table_height=args.table_height)
            report = generate_wipe_dataset(
                out, count, args.seed, settings, workers=args.workers, progress=not args.no_progress
            )
    except KeyboardInterrupt:
        print(
            f"tableclean generate: interrupted; {out} keeps every complete batch. "
            "Run the same command again to resume.",
            file=sys.stderr,
        )
        return 130
    summary = {
        "task": args.task,
        "out": str(report.path),
        "count": report.num_demos,
        "resumed_from": report.resumed_from,
        "seconds": round(report.seconds, 2),
        "ms_per_demo": None if np.isnan(report.demo_seconds) else round(1e3 * report.demo_seconds, 1),
        "train": len(report.split.train),
        "test": len(report.split.test),
    }
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    resumed = f", resumed after {report.resumed_from}" if report.resumed_from else ""
    per_demo = "" if summary["ms_per_demo"] is None else f", {summary['ms_per_demo']} ms per demo"
    print(
        f"wrote {report.num_demos} {args.task} demos to {report.path} in {report.seconds:.1f} s"
        f"{per_demo}{resumed}; split {summary['train']} train / {summary['test']} test"
    )
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``tableclean``."""
    parser = argparse.ArgumentParser(prog="tableclean", description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest="command", required=True)
    demo = commands.add_parser("demo", help="load both robots and place each tool on its table")
    demo.add_argument("--arms", nargs="+", choices=ARMS, default=list(ARMS), help="iCub arms to place")
    demo.add_argument("--height", type=float, default=-0.10, help="iCub table height h_t [m] (default -0.10)")
    demo.add_argument("--json", action="store_true", help="print machine-readable JSON")
    demo.set_defaults(run=_demo)

    cal = commands.add_parser(
        "calibrate",
        help="compute G (paper 1 eq. 4) from ArUco markers on the table",
        description="Detect the table markers, fit G onto the hand-measured marker positions, print the "
        "marker error before and after, write the calibration JSON and a before/after PNG. Without --image "
        "the marked table is rendered from the simulated world, whose robot has kinematic errors.",
    )
    cal.add_argument("--arm", choices=ARMS, default="right", help="iCub arm (default right)")
    cal.add_argument("--table-height", type=float, default=-0.10, help="table height h_t [m] (default -0.10)")
    cal.add_argument("--eye", choices=ARMS, default="right", help="camera (default right, as in paper 1)")
    cal.add_argument(
        "--image", action="append", help="camera image of the marked table (repeat for more views)"
    )
    cal.add_argument("--q", action="append", help="joint values of the arm model [deg], one per --image")
    cal.add_argument(
        "--head",
        help="locked head joints [deg] as the robot holds them, "
        "e.g. neck_pitch=-35,eyes_tilt=-25 (the default)",
    )
    cal.add_argument("--markers", help="JSON of measured marker positions {ids, positions_m} (with --image)")
    cal.add_argument(
        "--camera", help="icubEyes.ini with the camera calibration (default: typical iCub values)"
    )
    cal.add_argument(
        "--views", type=_at_least(1), default=1, help="simulated views to calibrate from (default 1)"
    )
    cal.add_argument(
        "--check", type=_at_least(0), default=5, help="simulated other postures to check G on (default 5)"
    )
    cal.add_argument("--no-errors", action="store_true", help="simulate a robot without kinematic errors")
    cal.add_argument("--seed", type=int, default=0, help="seed of the simulated world (default 0)")
    cal.add_argument("--out", help="calibration file (default out/calibration_<arm>.json)")
    cal.add_argument("--png", help="before/after figure (default: the calibration file with .png)")
    cal.add_argument("--json", action="store_true", help="print machine-readable JSON")
    cal.set_defaults(run=_calibrate)

    train = commands.add_parser(
        "train",
        help="train a planner (gmm: paper 1, ddmp: paper 2) on a data set",
        description="Train a planner with progress, an atomic checkpoint every epoch (--resume continues "
        "after any interruption), metrics.csv and curves.png. For several processes or machines run "
        "`torchrun --nproc-per-node N -m tableclean.learning.train` with the same options.",
    )
    add_train_arguments(train)
    train.set_defaults(run=run_from_args)

    gen = commands.add_parser(
        "generate",
        help="make a demonstration data set (wipe: paper 1 iCub, sweep: paper 2 KUKA)",
        description="Generate demonstrations with the scripted teachers, executed through the tracker, into "
        "one HDF5 file (tableclean.learning.demo_dataset) with a 70/30 split. Re-running on the same --out "
        "with the same options resumes where an interrupted run stopped.",
    )
    gen.add_argument(
        "--task",
        choices=tuple(_DEFAULT_COUNTS),
        default="wipe",
        help="wipe-marker, wipe-lentils, wipe (both, alternating) or sweep (default wipe)",
    )
    gen.add_argument(
        "--count", type=_at_least(1), help="demos in the set (default 659 for wipe, as paper 1; 50 for sweep)"
    )
    gen.add_argument("--seed", type=_at_least(0), default=0, help="data-set seed (default 0)")
    gen.add_argument("--out", help="HDF5 file (default out/<task>_demos.h5)")
    gen.add_argument(
        "--workers", type=_at_least(1), default=2, help="worker processes for wipe demos (default 2)"
    )
    gen.add_argument("--arm", choices=ARMS, default="right", help="iCub arm of wipe demos (default right)")
    gen.add_argument(
        "--table-height",
        type=float,
        default=-0.01,
        help="recording table height h_t of wipe demos [m] (default -0.01, as paper 1)",
    )
    gen.add_argument("--no-progress", action="store_true", help="no progress bar")
    gen.add_argument("--json", action="store_true", help="print machine-readable JSON")
    gen.set_defaults(run=_generate)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status."""
    args = build_parser().parse_args(argv)
    try:
        return int(args.run(args))
    except TableCleanError as exc:
        print(f"tableclean {args.command}: error: {exc}", file=sys.stderr)
        return 2
