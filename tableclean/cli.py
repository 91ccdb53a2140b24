"""The ``tableclean`` command line.

Commands:
    demo: the main job: load both robots and place each tool on its table, then clean a marker
        and a lentil scene with the iCub's left arm and sweep with the KUKA, with the shipped
        planners (models/); writes report.md, the figures and replay.html (``tableclean.demo``).
    calibrate: compute the virtual camera's G correction (paper 1 eq. 4) from
        ArUco markers on the table, from a camera image or the simulated world.
    train: train the GMM planner (paper 1) or the Deep-DMP planner (paper 2) on a data set,
        with checkpoints, resume, metrics.csv and curves.png (``tableclean.learning.train``).
    generate: make a demonstration data set (iCub wipes, paper 1, or KUKA sweeps, paper 2),
        resumable, with a progress bar and worker processes.
    merge: join data sets into one, each distinct demo once (DAgger's aggregation of rounds).
    evaluate-planner: measure a trained planner on a data set as the papers report it (paper 1
        MAE in cm with example plots; paper 2 Table I and the forcing terms of Fig. 9b).
    clean: paper 1's closed loop on the iCub, repetition after repetition with no human in the
        loop (``tableclean.cleaning_pipeline``).
    sweep: paper 2's sweep on the KUKA with the Deep-DMP planner, with goal change and temporal
        scaling (``tableclean.sweep_pipeline``).
    experiment paper1 / paper2: the papers' experiments in simulation, with tables and figures
        (``tableclean.cleaning_experiment``, ``tableclean.sweep_experiment``).
    view: a seeded clean or sweep in Meshcat, live or as a replay HTML (``tableclean.viewer``).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from tableclean.cleaning_experiment import add_experiment_paper1_arguments, run_experiment_paper1
from tableclean.cleaning_pipeline import (
    LearnedPathPlanner,
    add_clean_arguments,
    check_table_height,
    load_gmm_planner,
    run_clean,
)
from tableclean.control import ToolPlacer
from tableclean.demo import (
    DEMO_ARM,
    add_demo_arguments,
    results_table,
    run_demo_tasks,
    write_demo_outputs,
)
from tableclean.errors import (
    CalibrationError,
    CalibrationFileError,
    CheckpointError,
    DatasetError,
    GenerationError,
    ImageFormatError,
    JointValueError,
    OutOfReachError,
    TableCleanError,
    TrajectoryInputError,
)
from tableclean.learning.train import add_train_arguments, run_from_args
from tableclean.robots import ARMS, ICubArmModel, RobotModel, load_robot
from tableclean.sim.wipe_demos import MAX_EARLIER_PASSES
from tableclean.sim.wipe_teacher import TeacherConfig
from tableclean.sweep_experiment import add_experiment_paper2_arguments, run_experiment_paper2
from tableclean.sweep_pipeline import add_sweep_arguments, run_sweep
from tableclean.viewer import add_view_arguments, run_view
from tableclean.vision.atomic_files import check_output_file, check_output_folder

if TYPE_CHECKING:
    from tableclean.learning.ddmp_planner import DdmpPlanner
    from tableclean.learning.demo_dataset import DemoDataset, SplitName, SweepDemo, WipeDemo
    from tableclean.learning.gmm_planner import GmmPlanner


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
    if args.reps < 1:
        raise TrajectoryInputError(f"--reps must be >= 1; got {args.reps}")
    try:
        check_table_height(args.height)
    except OutOfReachError as exc:
        raise OutOfReachError(f"--height: {exc}") from None
    check_output_folder(args.out)
    placements = [_place_on_table(load_robot("icub", arm), args.height) for arm in ARMS]
    placements.append(_place_on_table(load_robot("kuka"), None))
    if not args.json:
        for r in placements:
            print(
                f"{r['robot']}: {r['tool_frame']} placed at {r['tool_position_m']} m "
                f"(target {r['target_m']}), error {r['position_error_mm']} mm "
                f"after {r['qp_steps']} placo QP steps"
            )
    if args.placement_only:
        if args.json:
            print(json.dumps(placements, indent=2))
        return 0
    if not args.json:
        print(f"\nshipped planners (models/), {DEMO_ARM} arm, {args.reps} repetitions per scene")
    results = run_demo_tasks(args.reps, args.seed, progress=not args.json, table_height=args.height)
    written = write_demo_outputs(results, args.out, placements)
    if args.json:
        print(json.dumps({"placements": placements, "files": [str(p) for p in written]}, indent=2))
        return 0
    print()
    print(results_table(results))
    print(f"\nwrote {Path(args.out) / 'report.md'}, {Path(args.out) / 'replay.html'} and the figures")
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


def _number_in(low: float, high: float) -> Callable[[str], float]:
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"expected a number in [{low:g}, {high:g}]; got {text!r}"
            ) from None
        if not low <= value <= high:  # also refuses NaN
            raise argparse.ArgumentTypeError(f"expected a number in [{low:g}, {high:g}]; got {value}")
        return value

    return parse


_fraction = _number_in(0.0, 1.0)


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

    if not Path(path).is_file():  # before OpenCV, which warns on stderr about a missing file
        raise ImageFormatError(f"cannot read the image {path}: no such file; give the path of a camera image")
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
    if not args.image and (args.q or args.markers):
        given = [o for o, v in (("--q", args.q), ("--markers", args.markers)) if v]
        verb = "describes" if len(given) == 1 else "describe"
        raise CalibrationError(
            f"{' and '.join(given)} {verb} the views given with --image, and there is no --image; "
            "without --image the simulated marked table is used. Give the images too, or drop "
            f"{' and '.join(given)}"
        )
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


def _followup_planner(args: argparse.Namespace) -> LearnedPathPlanner | None:
    """The planner of ``generate --followup-planner``, named by its weights' checksum, or None."""
    if args.followup_planner is None:
        return None
    if args.followups == 0.0:
        raise GenerationError(
            "--followup-planner makes the earlier passes of follow-up demos; also pass "
            "--followups F (the share of follow-ups, e.g. 0.5)"
        )
    return LearnedPathPlanner(load_gmm_planner(args.followup_planner), args.arm)


def _generate(args: argparse.Namespace) -> int:
    from tableclean.sim.sweep_demos import generate_sweep_dataset
    from tableclean.sim.wipe_demos import WipeDemoSettings, generate_wipe_dataset

    count = _DEFAULT_COUNTS[args.task] if args.count is None else args.count
    out = check_output_file(args.out or f"out/{args.task}_demos.h5", "--out")
    try:
        if args.task == "sweep" and args.followup_planner is not None:
            raise GenerationError("--followup-planner is for wipe demos; sweep demos have no follow-ups")
        if args.task == "sweep":
            report = generate_sweep_dataset(out, count, args.seed, progress=not args.no_progress)
        else:
            followup_planner = _followup_planner(args)
            settings = WipeDemoSettings(
                task=args.task,
                arm=args.arm,
                table_height=args.table_height,
                teacher=TeacherConfig(
                    variability=args.teacher_variability,
                    reverse_probability=args.reverse_probability,
                    lentil_strokes=args.lentil_strokes,
                    lentil_shortfall=args.lentil_shortfall,
                    fixed_axis_sign=args.fixed_axis_sign,
                    extra_strokes=args.extra_strokes,
                    gathered_to_corner=not args.gathered_drag_to_aim,
                ),
                followup_fraction=args.followups,
                followup_passes=args.followup_passes,
                followup_planner=None if followup_planner is None else followup_planner.name,
                table_only=args.table_only,
            )
            report = generate_wipe_dataset(
                out,
                count,
                args.seed,
                settings,
                workers=args.workers,
                progress=not args.no_progress,
                followup_planner=followup_planner,
            )
    except KeyboardInterrupt:
        kept = (
            f"{out} keeps every complete batch"
            if out.exists()
            else f"no batch was complete; {out} was not written"
        )
        print(
            f"tableclean generate: interrupted; {kept}. Run the same command again to resume.",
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


def _merge(args: argparse.Namespace) -> int:
    from tableclean.learning.demo_dataset import SweepDemo, WipeDemo, merge_datasets, read_kind

    check_output_file(args.out, "--out")
    kinds = {path: read_kind(path) for path in args.sources}
    if len(set(kinds.values())) > 1:
        listed = ", ".join(f"{path} ({kind})" for path, kind in kinds.items())
        raise DatasetError(f"the sets to merge must be of one kind, got {listed}")
    kind = next(iter(kinds.values()))
    tasks = _merge_task_filters(args.sources, args.keep_task or [])
    try:
        if kind == "wipe":
            report = merge_datasets(
                args.out, args.sources, WipeDemo, tasks=tasks, progress=not args.no_progress
            )
        else:
            report = merge_datasets(
                args.out, args.sources, SweepDemo, tasks=tasks, progress=not args.no_progress
            )
    except KeyboardInterrupt:
        merged = Path(args.out)
        kept = (
            f"{merged} keeps every complete batch"
            if merged.exists()
            else f"no batch was complete; {merged} was not written"
        )
        print(
            f"tableclean merge: interrupted; {kept}. Run the same command again to resume.",
            file=sys.stderr,
        )
        return 130
    summary = {
        "out": str(report.path),
        "kind": kind,
        "count": report.num_demos,
        "duplicates": report.duplicates,
        "filtered": report.filtered,
        "resumed_from": report.resumed_from,
        "train": len(report.split.train),
        "test": len(report.split.test),
    }
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    filtered = f", {report.filtered} of other tasks" if report.filtered else ""
    print(
        f"wrote {report.num_demos} {kind} demos of {len(args.sources)} sets to {report.path} "
        f"({report.duplicates} duplicates{filtered} left out); split {summary['train']} train / "
        f"{summary['test']} test"
    )
    return 0


def _merge_task_filters(sources: list[str], keep: list[list[str]]) -> list[list[str] | None] | None:
    """``merge --keep-task SET TASK`` pairs as one task list per source (None: all its demos)."""
    if not keep:
        return None
    tasks: list[list[str] | None] = [None] * len(sources)
    for source, task in keep:
        if source not in sources:
            raise DatasetError(
                f"--keep-task {source} {task}: {source} is not one of the sets to merge; name it as it is "
                f"listed ({', '.join(sources)})"
            )
        index = sources.index(source)
        tasks[index] = [*(tasks[index] or []), task]
    return tasks


def _teacher_spread(dataset: DemoDataset[WipeDemo], indices: np.ndarray) -> tuple[float, float]:
    """Teacher-to-teacher spread on a set's scenes: two fresh teacher samples per scene.

    Each scene is re-demonstrated twice by the set's scripted teacher with the generators
    (seed, 1) and (seed, 2) of the demo's seed; returns the mean over scenes of their MAE and
    of their mean point distance [m], the measures of ``planner_evaluation``.
    """
    from tableclean.learning.planner_evaluation import mean_point_distance, trajectory_mae
    from tableclean.sim.scene import TableScene, scene_from_json
    from tableclean.sim.wipe_teacher import TeacherConfig, demonstrate

    style: dict[str, Any] = {
        k: tuple(v) if isinstance(v, list) else v for k, v in dataset.settings.get("teacher", {}).items()
    }
    style.setdefault("gathered_to_corner", False)  # a set's teacher before the setting existed
    config = TeacherConfig(**style)
    first, second = [], []
    for index in indices:
        demo = dataset[int(index)]
        scene = scene_from_json(demo.scene_json)
        if not isinstance(scene, TableScene):
            raise GenerationError(f"{dataset.path}: demo {index} holds no table scene; regenerate the set")
        first.append(demonstrate(scene, np.random.default_rng([demo.seed, 1]), config).points)
        second.append(demonstrate(scene, np.random.default_rng([demo.seed, 2]), config).points)
    a, b = np.stack(first), np.stack(second)
    return float(trajectory_mae(a, b).mean()), float(mean_point_distance(a, b).mean())


def _real_object_views(dataset: DemoDataset[SweepDemo], indices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The set's sweep scenes rendered without the marker: (M, 200, 200, 3) images, (M, 2) centres [px]."""
    from dataclasses import replace

    from tableclean.sim.scene import SweepScene, scene_from_json
    from tableclean.sim.sweep_rendering import render_sweep_frame

    images, centres = [], []
    for index in indices:
        scene = scene_from_json(dataset[int(index)].scene_json)
        if not isinstance(scene, SweepScene):
            raise GenerationError(f"{dataset.path}: demo {index} holds no sweep scene; regenerate the set")
        view = render_sweep_frame(replace(scene, marker=None))
        images.append(view.image)
        centres.append(view.object_px)
    return np.stack(images), np.stack(centres)


def _evaluate_gmm(
    planner: GmmPlanner, dataset: DemoDataset[WipeDemo], args: argparse.Namespace
) -> dict[str, object]:
    from tableclean.learning.planner_evaluation import (
        evaluate_gmm,
        gmm_split_metrics,
        load_split,
        path_length,
        path_spread,
        plot_gmm_examples,
        uncovered,
    )

    report: dict[str, object] = {"planner": "gmm", "arch": planner.config.arch}
    plans = {}
    for split in ("train", "test"):
        result = gmm_split_metrics(planner, dataset, split)
        plans[split] = result.planned
        report[f"{split}_mae_cm"] = round(100 * result.mae, 3)
        report[f"{split}_distance_cm"] = round(100 * result.distance, 3)
        report[f"{split}_count"] = len(result.mae_m)
    paths = {s: load_split(dataset, s, ("trajectory",))["trajectory"] for s in ("train", "test")}
    tasks = np.array(dataset.tasks())[dataset.split("test")]
    for task in sorted(set(tasks.tolist())):
        planned, shown = plans["test"][tasks == task], paths["test"][tasks == task]
        for name, measure in (("spread", path_spread), ("length", path_length)):
            ratio = measure(planned).sum() / measure(shown).sum()
            report[f"test_{task}_{name}_ratio"] = round(float(ratio), 3)
        report[f"test_{task}_uncovered_cm"] = round(100 * float(np.sqrt(uncovered(planned, shown).mean())), 3)
    mean_path = np.abs(paths["test"] - paths["train"].mean(axis=0))
    report["mean_path_mae_cm"] = round(100 * float(mean_path.mean()), 3)
    report["mean_path_distance_cm"] = round(100 * float(np.linalg.norm(mean_path, axis=-1).mean()), 3)
    if not args.no_spread:
        spread_mae, spread_distance = _teacher_spread(dataset, dataset.split("test"))
        report["teacher_spread_mae_cm"] = round(100 * spread_mae, 3)
        report["teacher_spread_distance_cm"] = round(100 * spread_distance, 3)
    if args.examples:
        chosen = dataset.split("test")[: args.examples]
        frames = np.stack([dataset.read_fields(int(i), ("virtual_image",))["virtual_image"] for i in chosen])
        demos = np.stack([dataset.read_fields(int(i), ("trajectory",))["trajectory"] for i in chosen])
        every = dataset.tasks()
        planned = evaluate_gmm(planner, frames, demos, [every[int(i)] for i in chosen]).planned
        errors = 100 * np.abs(planned - demos).mean(axis=(1, 2))
        titles = [f"test demo {i}: MAE {e:.1f} cm" for i, e in zip(chosen, errors, strict=True)]
        figure = plot_gmm_examples(frames, planned, demos, Path(args.out) / "gmm_examples.png", titles)
        report["figure"] = str(figure)
    return report


def _evaluate_ddmp(
    planner: DdmpPlanner, dataset: DemoDataset[SweepDemo], args: argparse.Namespace
) -> dict[str, object]:
    from tableclean.learning.planner_evaluation import (
        ddmp_split_metrics,
        evaluate_ddmp,
        format_table_i,
        load_split,
        plot_forcing_terms,
    )

    report: dict[str, object] = {"planner": "ddmp"}
    table = {}
    splits: tuple[tuple[SplitName, str], ...] = (("train", "Training"), ("test", "Validation"))
    for split, name in splits:
        marker = ddmp_split_metrics(planner, dataset, split)
        row = {"Marker": marker.position}
        if not args.no_real_objects:
            images, centres = _real_object_views(dataset, dataset.split(split))
            row["Real objects"] = evaluate_ddmp(planner, images, centres).position
        table[name] = row
        for obj, accuracy in row.items():
            key = f"{split}_{'marker' if obj == 'Marker' else 'objects'}"
            report[f"{key}_error_px"] = [round(float(v), 3) for v in accuracy.error_px]
            report[f"{key}_accuracy_pct"] = [round(float(v), 2) for v in accuracy.accuracy_pct]
        if marker.forcing_nrms is not None:
            report[f"{split}_forcing_nrms_pct"] = [round(100 * float(v), 3) for v in marker.forcing_nrms]
        report[f"{split}_count"] = marker.position.images
    report["table_i"] = format_table_i(table)
    # paper 2 Fig. 9b: the first test motions' forcing terms beside the teacher's
    count = max(args.examples, 1)
    fields = ("image", "object_px", "clock", "forcing_terms")
    shown = {k: v[:count] for k, v in load_split(dataset, "test", fields).items()}
    result = evaluate_ddmp(
        planner, shown["image"], shown["object_px"], shown["clock"], shown["forcing_terms"]
    )
    if result.forcing_terms is not None:
        out = Path(args.out) / "forcing_terms.png"
        report["figure"] = str(
            plot_forcing_terms(shown["clock"], result.forcing_terms, shown["forcing_terms"], out)
        )
    return report


def _evaluate_planner(args: argparse.Namespace) -> int:
    from tableclean.learning.ddmp_planner import DdmpPlanner
    from tableclean.learning.demo_dataset import DemoDataset, SweepDemo, WipeDemo
    from tableclean.learning.gmm_planner import GmmPlanner
    from tableclean.learning.planner import load

    check_output_folder(args.out)  # the figure is written after the whole evaluation
    planner = load(args.checkpoint)
    if isinstance(planner, GmmPlanner):
        report = _evaluate_gmm(planner, DemoDataset(args.data, WipeDemo), args)
    elif isinstance(planner, DdmpPlanner):
        report = _evaluate_ddmp(planner, DemoDataset(args.data, SweepDemo), args)
    else:
        raise CheckpointError(f"{args.checkpoint}: a {planner.kind!r} planner cannot be evaluated")
    report = {"checkpoint": str(args.checkpoint), "data": str(args.data), **report}
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    print(f"{report['planner']} planner {args.checkpoint} on {args.data}")
    if report["planner"] == "gmm":
        print(f"{'':34}{'MAE [cm]':>10}{'mean point distance [cm]':>27}")
        rows = [
            (f"train ({report['train_count']} demos, stored images)", "train"),
            (f"test ({report['test_count']} demos)", "test"),
            ("mean training path on test", "mean_path"),
            ("teacher vs teacher, test scenes", "teacher_spread"),
        ]
        for label, key in rows:
            if f"{key}_mae_cm" in report:
                print(f"{label:<34}{report[f'{key}_mae_cm']:>10.2f}{report[f'{key}_distance_cm']:>27.2f}")
        print("paper 1 (Fig. 6, 250 epochs): 3 cm train, 7 cm test MAE")
        ratios = [(k.split("_")[1], v) for k, v in report.items() if k.endswith("_spread_ratio")]
        shown = ", ".join(f"{task} {ratio:.2f}" for task, ratio in ratios)
        print(f"path spread about its centre, planned / demonstrated (test): {shown}")
        lengths = [(k.split("_")[1], v) for k, v in report.items() if k.endswith("_length_ratio")]
        shown = ", ".join(f"{task} {ratio:.2f}" for task, ratio in lengths)
        print(f"path length, planned / demonstrated (test): {shown}")
        gaps = [(k.split("_")[1], v) for k, v in report.items() if k.endswith("_uncovered_cm")]
        shown = ", ".join(f"{task} {gap:.2f} cm" for task, gap in gaps)
        print(f"demonstrated points' RMS distance to the nearest planned point (test): {shown}")
    else:
        print("soft-argmax position errors (px) and accuracies (%, paper 2 eq. 5), as paper 2 Table I:")
        print(report["table_i"])
        print("paper 2: marker 1.87 / 4.56 px (training), real objects 3.23 / 8.28 px")
        for split, name in (("train", "training"), ("test", "validation")):
            nrms = report.get(f"{split}_forcing_nrms_pct")
            if isinstance(nrms, list):
                shown = ", ".join(f"{dof} {v:.2f} %" for dof, v in zip(("x", "y", "yaw"), nrms, strict=True))
                print(f"forcing terms vs TP-DMP ({name}): NRMS {shown}")
    if "figure" in report:
        print(f"wrote {report['figure']}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``tableclean``."""
    parser = argparse.ArgumentParser(
        prog="tableclean",
        description="Teach a robot to clean a table from demonstrations: paper 1 (iCub wiping) and "
        "paper 2 (KUKA sweeping) in simulation.",
    )
    commands = parser.add_subparsers(dest="command", required=True)
    demo = commands.add_parser(
        "demo", help="place both robots' tools, then clean and sweep with the shipped planners"
    )
    add_demo_arguments(demo)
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
    cal.add_argument("--seed", type=_at_least(0), default=0, help="seed of the simulated world (default 0)")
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
    gen.add_argument(
        "--followups",
        type=_fraction,
        default=0.0,
        help="share of wipe demos that start from a table an earlier, imperfect pass has partly "
        "cleaned, so the planner learns the repetitions after the first (default 0: fresh tables)",
    )
    gen.add_argument(
        "--followup-passes",
        type=int,
        choices=range(1, MAX_EARLIER_PASSES + 1),
        metavar=f"{{1..{MAX_EARLIER_PASSES}}}",
        default=1,
        help="most earlier passes before a follow-up demo, each follow-up drawing 1 to this many, so "
        "the images show the tables of later repetitions too (default 1)",
    )
    gen.add_argument(
        "--followup-planner",
        metavar="CHECKPOINT",
        help="a GMM checkpoint whose own paths make the follow-ups' earlier passes, with no offset: the "
        "teacher then demonstrates on the tables that planner leaves (DAgger); default: the teacher's "
        "path moved at random",
    )
    gen.add_argument(
        "--teacher-variability",
        type=_number_in(0.0, 3.0),
        default=TeacherConfig().variability,
        metavar="V",
        help="scale of every random choice of the wipe teacher, in [0, 3] (default 1: human-like; "
        "0: the nominal demonstration, the scripted baseline's own rules)",
    )
    gen.add_argument(
        "--reverse-probability",
        type=_fraction,
        default=TeacherConfig().reverse_probability,
        help="the wipe teacher's chance of starting a wipe from the other end, and of stepping toward "
        "the other side (default 0.5: no habit; 0: a teacher with a habit, whose demos a planner "
        "that regresses to their mean can follow)",
    )
    gen.add_argument(
        "--lentil-strokes",
        type=int,
        choices=(1, 2),
        default=TeacherConfig().lentil_strokes,
        help="most strokes in one lentil drag (default 2: a wide cluster, and at random a narrow one, "
        "in two side by side; 1: a teacher with a habit who always drags in one stroke)",
    )
    gen.add_argument(
        "--lentil-shortfall",
        type=float,
        metavar="METRES",
        default=TeacherConfig().lentil_shortfall,
        help="a lentil drag stops up to this much short of its end at random (default 0.02; 0: a "
        "teacher who always drags to the end, so the demos' mean is not short of it)",
    )
    gen.add_argument(
        "--fixed-axis-sign",
        action="store_true",
        help="the wipe teacher's strokes run along the stain's long axis pointed to +x, so every wipe "
        "starts at the stain's end of lesser x (default: the sign the SVD gives, which across scenes "
        "picks either end as if at random)",
    )
    gen.add_argument(
        "--extra-strokes",
        type=int,
        metavar="N",
        default=TeacherConfig().extra_strokes,
        help="the wipe teacher adds up to N marker strokes at random beyond the fewest that cover the "
        "stain (default 2; 0: a teacher with a habit, who always wipes with the fewest)",
    )
    gen.add_argument(
        "--gathered-drag-to-aim",
        action="store_true",
        help="the lentil teacher of the shipped data sets: it dragged lentils already nearer corner o "
        "than the hand's stop toward that stop, out of the corner (default: toward o)",
    )
    gen.add_argument(
        "--table-only",
        action="store_true",
        help="store the wipes' virtual images with the pixels off the table black, as `clean` shows "
        "them to the planner",
    )
    gen.add_argument("--no-progress", action="store_true", help="no progress bar")
    gen.add_argument("--json", action="store_true", help="print machine-readable JSON")
    gen.set_defaults(run=_generate)

    merge = commands.add_parser(
        "merge",
        help="join data sets into one, each distinct demo once (DAgger's aggregation)",
        description="Write the demos of two or more finalised sets of one kind, in order, to a new set. A "
        "demo whose checksum an earlier one has is left out (the fresh demos two DAgger rounds of one seed "
        "share), and each demo keeps its train or test split in the first set that holds it. The new set's "
        "settings record the sources. Re-running on the same --out with the same sources resumes an "
        "interrupted merge.",
    )
    merge.add_argument("sources", nargs="+", metavar="SET", help="HDF5 sets of `tableclean generate`")
    merge.add_argument("--out", required=True, help="the merged HDF5 file")
    merge.add_argument(
        "--keep-task",
        nargs=2,
        action="append",
        metavar=("SET", "TASK"),
        help="take only the demos of TASK (wipe-marker or wipe-lentils) from the wipe set SET, one of the "
        "sets listed; repeat it for more tasks or sets (default: every demo of every set)",
    )
    merge.add_argument("--no-progress", action="store_true", help="no progress bar")
    merge.add_argument("--json", action="store_true", help="print machine-readable JSON")
    merge.set_defaults(run=_merge)

    ev = commands.add_parser(
        "evaluate-planner",
        help="measure a trained planner on a data set (paper 1 MAE, paper 2 Table I and Fig. 9b)",
        description="Load a checkpoint and measure it on the stored images of a data set's train and test "
        "splits, without augmentation. GMM planner (wipe set): train and test MAE in cm as paper 1, beside "
        "the mean training path and the teacher-to-teacher spread on the test scenes, and a PNG of planned "
        "(blue) and demonstrated (green) paths. Deep-DMP (sweep set): soft-argmax errors in px and paper 2 "
        "eq. 5 accuracies as its Table I, for the marker and for the same scenes rendered without the "
        "marker (real objects), the forcing terms' normalised RMS against the TP-DMP teacher, and a PNG "
        "like paper 2 Fig. 9b.",
    )
    ev.add_argument("--checkpoint", required=True, help="checkpoint of `tableclean train` (or models/*.pt)")
    ev.add_argument("--data", required=True, help="HDF5 set of `tableclean generate` (wipe or sweep)")
    ev.add_argument("--out", default="out/evaluation", help="folder of the figures (default out/evaluation)")
    ev.add_argument("--examples", type=_at_least(0), default=6, help="test demos in the figures (default 6)")
    ev.add_argument("--no-spread", action="store_true", help="GMM: skip the teacher-to-teacher spread")
    ev.add_argument("--no-real-objects", action="store_true", help="D-DMP: skip the marker-free renders")
    ev.add_argument("--json", action="store_true", help="print machine-readable JSON")
    ev.set_defaults(run=_evaluate_planner)

    clean = commands.add_parser(
        "clean",
        help="paper 1's closed loop: clean an iCub table scene, repetition after repetition",
        description="Each repetition renders the robot camera image, warps it into the virtual image with "
        "H(q) and G (calibrated first unless --calibration is given), plans with the GMM planner and GMR, "
        "tracks the path with the force-bounded tracker, wipes in the simulator, and measures m1 or m2 "
        "by segmentation beside the ground truth, the contact-force range, the tracking error and the time.",
    )
    add_clean_arguments(clean)
    clean.set_defaults(run=run_clean)

    sweep = commands.add_parser(
        "sweep",
        help="paper 2's sweep: the KUKA pushes the trash into the dustpan with the Deep-DMP planner",
        description="Render the fixed camera's 200 x 200 image, plan the x, y and yaw DMPs with the Deep-DMP "
        "planner (--goal moves the dustpan and the DMP goal, --tau scales the duration), track with the "
        "KUKA tracker, push the trash in the simulator, and report success and the final distance.",
    )
    add_sweep_arguments(sweep)
    sweep.set_defaults(run=run_sweep)

    experiment = commands.add_parser(
        "experiment",
        help="reproduce a paper's experiments in simulation (paper1: iCub cleaning, paper2: KUKA sweeping)",
    )
    papers = experiment.add_subparsers(dest="paper", required=True)
    paper1 = papers.add_parser(
        "paper1",
        help="paper 1 IV-B: 15 marker and 15 lentil experiments, left arm, 5 repetitions, with baseline",
        description="Paper 1's protocol: 5 marker and 5 lentil scenes at each table height (-5, -10, -15 cm) "
        "cleaned with the LEFT arm by the planner trained on right-arm demonstrations (G re-calibrated for "
        "the left arm at each height), 5 repetitions each; the same scenes cleaned by a segment-then-script "
        "baseline, and both again with distractors (Fig. 11). Writes report.md (the table beside paper 1's "
        "numbers), results.json and figures like Figs. 7-11 into --out.",
    )
    add_experiment_paper1_arguments(paper1)
    paper1.set_defaults(run=run_experiment_paper1)
    paper2 = papers.add_parser(
        "paper2",
        help="paper 2's evaluation: sweep success rates inside and outside the training region, unseen "
        "object, moved dustpan, tau x0.5 and x2, a moving hand in the image",
        description="Paper 2's evaluation on the simulated KUKA with the Deep-DMP planner, beside the "
        "scripted TP-DMP teacher on the same scenes: success rates with Wilson intervals and final "
        "distances per condition; writes results.md, results.json and figures like Figs. 9-12 into --out.",
    )
    add_experiment_paper2_arguments(paper2)
    paper2.set_defaults(run=run_experiment_paper2)

    view = commands.add_parser(
        "view",
        help="replay a seeded clean or sweep in Meshcat: live on 127.0.0.1 or as a self-contained HTML",
        description="Run a seeded scene with the shipped planners (iCub marker or lentils, or the KUKA "
        "sweep) and show it in Meshcat: the robot meshes, the table with its dirt updated after every "
        "repetition, the lentils or the trash, the planned path in blue and the executed one in green, "
        "and the arm's animation. --live serves it on loopback (another port if the one asked is taken); "
        "--html writes a replay that opens in a browser with no server.",
    )
    add_view_arguments(view)
    view.set_defaults(run=run_view)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status."""
    args = build_parser().parse_args(argv)
    try:
        return int(args.run(args))
    except TableCleanError as exc:
        print(f"tableclean {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # a path the run could not read or write, found where it was used
        where = f" {exc.filename}:" if exc.filename else ""
        print(
            f"tableclean {args.command}: error:{where} {exc.strerror or exc}; check the path and its "
            "permissions",
            file=sys.stderr,
        )
        return 2
    except KeyboardInterrupt:  # generate, merge and train say more themselves and resume
        print(
            f"tableclean {args.command}: interrupted; every file written so far is complete (each is "
            "written whole or not at all), the rest was not written",
            file=sys.stderr,
        )
        return 130
