"""Paper 2's task on the simulated KUKA LWR4+: ``tableclean sweep``, trash into the dustpan.

One sweep (:meth:`SweepPipeline.run`):

1. the fixed external camera renders the scene: the right 480 x 480 of the 640 x 480 frame,
   resized to the 200 x 200 network image (paper 2, III-A 1);
2. the Deep-DMP planner maps it to the forcing terms of the x, y and yaw DMPs (paper 2,
   III-A), rolled out (paper 2 eqs. 1-2) from the teacher's home pose to the goal pose over
   tau seconds. The home pose, the goal pose and the duration are those of the training
   motions (:data:`~tableclean.sim.sweep_demos.SWEEP_SETTINGS`);
3. **goal change** (``--goal X Y``): the dustpan is moved to (X, Y) in the scene, and the DMP
   goal moves with it, keeping the training goal's offset from the training pan (the brush
   ends 3 cm past the lip); a DMP converges to any goal (paper 2 eq. 2);
4. **temporal scaling** (``--tau``): the motion's duration is ``tau`` times the training
   duration (paper 2 eq. 1: the same path, slower or faster);
5. the KUKA tracker (:class:`~tableclean.control.TrajectoryTracker`, (N, 3) with the brush
   yaw) turns the motion into joint values from the neutral posture: approach, descent onto
   the table, the sweep, the lift off its end to rest, and back to the neutral posture; the
   executed brush poses (the sweep and the lift) are its forward kinematics, in contact
   where the spring model's force is > 0;
6. the pushing physics (:func:`~tableclean.sim.sweep`) moves the trash; the sweep succeeds
   when it ends inside the dustpan, and the final distance to the pan's centre is reported.

The simulated KUKA has no kinematic errors, so the model's forward kinematics are the truth.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
import warnings
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from tableclean.cleaning_pipeline import (
    EXECUTED_RGB8,
    PLANNED_RGB8,
    SHIPPED_MODELS,
    add_viewer_arguments,
    legend_lines,
    load_planner_of_kind,
    planner_checkpoint_help,
)
from tableclean.control.trajectory_tracker import (
    CLOSED_LOOP_TRACKING,
    TrackedTrajectory,
    TrajectoryTracker,
)
from tableclean.errors import CheckpointError, OutOfReachError, SceneError, TrajectoryInputError
from tableclean.learning.planner import Planner, PlanOptions
from tableclean.robots import load_robot
from tableclean.sim.cleaning_physics import BrushPath, sweep
from tableclean.sim.scene import SweepScene, load_scene
from tableclean.sim.scene_generators import DEFAULT_DUSTPAN, random_sweep_scene
from tableclean.sim.sweep_rendering import project_table_points, render_sweep_image
from tableclean.sim.sweep_teacher import SweepTeacherConfig
from tableclean.vision.atomic_files import (
    check_output_file,
    check_output_folder,
    write_figure_atomic,
    write_text_atomic,
)

FloatArray = NDArray[np.float64]
ImageU8 = NDArray[np.uint8]

#: The checkpoint ``tableclean sweep`` uses when none is given.
DEFAULT_DDMP_CHECKPOINT = SHIPPED_MODELS / "ddmp.pt"
#: Temporal scaling accepted [-]: paper 2 tests x0.5 and x2; beyond [0.25, 4] the KUKA's
#: velocity limits or the tracker's 1 s sample period bound it.
TAU_RANGE = (0.25, 4.0)
#: Farthest dustpan move from the training pan that ``experiment paper2`` tests with success
#: [m]: 24/24 sweeps with the pan moved 4-6 cm, 1-3/24 at 10-11 cm (the goal change shifts the
#: whole path, so the brush passes beside the object). ``tableclean sweep`` notes a larger move.
TESTED_GOAL_SHIFT = 0.06


def _teacher() -> SweepTeacherConfig:
    return SweepTeacherConfig()


@dataclass(frozen=True)
class SweepConfig:
    """Settings of one sweep.

    Attributes:
        tau: temporal scaling: the motion lasts ``tau`` times the training duration (9.58 s).
        goal: new dustpan position (x, y) [m], or None to keep the scene's.
    """

    tau: float = 1.0
    goal: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        lo, hi = TAU_RANGE
        if not (isinstance(self.tau, int | float) and math.isfinite(self.tau) and lo <= self.tau <= hi):
            raise TrajectoryInputError(
                f"tau must be a temporal scaling in [{lo:g}, {hi:g}] (paper 2 tests 0.5 and 2); "
                f"got {self.tau!r}"
            )
        if self.goal is not None:
            goal = tuple(float(v) for v in self.goal)
            if len(goal) != 2 or not all(math.isfinite(v) for v in goal):
                raise TrajectoryInputError(f"goal must be a finite (x, y) [m]; got {self.goal!r}")
            object.__setattr__(self, "goal", goal)


class SweepOutcome(NamedTuple):
    """What one sweep did.

    Attributes:
        success: the trash ends inside the dustpan.
        final_distance: from the trash's final centre to the dustpan's centre [m].
        final_position: (2,) the trash's final centre (x, y) [m].
        fell_off: the trash was pushed off the table.
        dustpan: (2,) the dustpan's centre (x, y) [m] (moved by ``goal``).
        dmp_goal: (3,) the DMP goal (x [m], y [m], yaw [rad]).
        tau: the temporal scaling used.
        duration: the planned motion's duration [s].
        executed_duration: the tracked sweep's duration, approach, descent and lift excluded [s].
        tracking_error_mean: mean brush position error over the sweep [m].
        tracking_error_max: the largest [m].
        yaw_error_max: largest brush yaw error over the sweep [rad].
        n_clipped: planned samples moved into the reach band.
        object_px: (2,) where the planner's soft-argmax found the object (column, row) [px].
        seconds: wall time of render, plan, track and physics [s].
        planned: (N, 3) the planned brush poses (x [m], y [m], yaw [rad]).
        executed: (M, 3) the executed brush poses over the sweep and the lift off its end.
        trash_path: (K, 2) the trash centre after each push [m].
        image: (200, 200, 3) uint8 the image the motion was planned from.
        scene: the scene swept (with the moved dustpan).
    """

    success: bool
    final_distance: float
    final_position: FloatArray
    fell_off: bool
    dustpan: FloatArray
    dmp_goal: FloatArray
    tau: float
    duration: float
    executed_duration: float
    tracking_error_mean: float
    tracking_error_max: float
    yaw_error_max: float
    n_clipped: int
    object_px: FloatArray
    seconds: float
    planned: FloatArray
    executed: FloatArray
    trash_path: FloatArray
    image: ImageU8
    scene: SweepScene

    def summary(self) -> dict[str, Any]:
        """The scalar fields and small vectors as JSON values, rounded for reading."""
        return {
            "success": self.success,
            "final_distance_m": round(self.final_distance, 4),
            "final_position_m": np.round(self.final_position, 4).tolist(),
            "fell_off": self.fell_off,
            "trash_start_m": list(self.scene.trash.position),
            "dustpan_m": np.round(self.dustpan, 4).tolist(),
            "dmp_goal": np.round(self.dmp_goal, 4).tolist(),
            "tau": self.tau,
            "duration_s": round(self.duration, 3),
            "executed_duration_s": round(self.executed_duration, 3),
            "end_pose": np.round(self.executed[-1], 4).tolist(),
            "tracking_error_mean_mm": round(1e3 * self.tracking_error_mean, 2),
            "tracking_error_max_mm": round(1e3 * self.tracking_error_max, 2),
            "yaw_error_max_rad": round(self.yaw_error_max, 4),
            "clipped_points": self.n_clipped,
            "object_px": np.round(self.object_px, 2).tolist(),
            "seconds": round(self.seconds, 3),
        }


def load_sweep_scene(path: str | Path) -> SweepScene:
    """Load a scene file for ``tableclean sweep``: it must be a KUKA sweep scene.

    Raises:
        SceneError: unreadable, invalid, or an iCub table scene.
    """
    scene = load_scene(path)
    if not isinstance(scene, SweepScene):
        raise SceneError(
            "robot",
            "this is an iCub table scene; `tableclean sweep` needs a KUKA sweep scene "
            "(use `tableclean clean`)",
            source=str(path),
        )
    return scene


def random_sweep_start(seed: int) -> SweepScene:
    """The seeded scene of ``tableclean sweep`` without ``--scene``: a training-region start with a marker.

    Raises:
        SceneError: a negative seed.
    """
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise SceneError("seed", f"expected an integer >= 0; got {seed!r}")
    return random_sweep_scene(seed, region="train", with_marker=True)


class SweepPipeline:
    """Paper 2's sweep on one scene with a Deep-DMP planner.

    Args:
        scene: the KUKA sweep scene.
        planner: a Deep-DMP planner.
        config: temporal scaling and goal change.

    Raises:
        CheckpointError: a planner that is not a Deep-DMP planner.
        SceneError: a new dustpan position off the table.
        OutOfReachError: a goal the brush cannot reach.
    """

    def __init__(self, scene: SweepScene, planner: Planner[Any], config: SweepConfig | None = None) -> None:
        if not isinstance(scene, SweepScene):
            raise SceneError("", f"a sweep needs a SweepScene; got {type(scene).__name__}")
        if planner.kind != "ddmp":
            raise CheckpointError(
                f"the sweep needs a ddmp planner; got a {planner.kind} planner. "
                f"To get one, {planner_checkpoint_help('ddmp')}"
            )
        self.config = config or SweepConfig()
        teacher = _teacher()
        if self.config.goal is not None:
            try:
                scene = replace(scene, dustpan=replace(scene.dustpan, position=self.config.goal))
            except SceneError as exc:
                raise SceneError("--goal", f"the dustpan at {self.config.goal} m: {exc}") from None
        self.scene = scene
        self.planner = planner
        self.robot = load_robot("kuka")
        offset = np.asarray(teacher.goal[:2]) - np.asarray(DEFAULT_DUSTPAN.position)
        goal_xy = np.asarray(scene.dustpan.position) + offset
        ws = self.robot.workspace
        if not (
            ws.reach_x[0] <= goal_xy[0] <= ws.reach_x[1] and ws.reach_y[0] <= goal_xy[1] <= ws.reach_y[1]
        ):
            raise OutOfReachError(
                f"with the dustpan at {np.round(scene.dustpan.position, 3).tolist()} m the brush would "
                f"end at "
                f"{np.round(goal_xy, 3).tolist()} m, outside the KUKA's reach band (x in {ws.reach_x}, "
                f"y in {ws.reach_y}) m; move the dustpan so that its centre minus "
                f"{np.round(-offset, 3).tolist()} m lies in that band"
            )
        self.start = np.asarray(teacher.home, dtype=float)
        self.goal = np.array([goal_xy[0], goal_xy[1], teacher.goal[2]])
        self.duration = self.config.tau * teacher.tau
        self.tracker = TrajectoryTracker(self.robot, config=CLOSED_LOOP_TRACKING)

    def track(self, planned: FloatArray) -> tuple[TrackedTrajectory, FloatArray]:
        """Track a planned brush path over the sweep's duration, on the table.

        Args:
            planned: (N, 3) brush path (x, y [m], yaw [rad]) at instants uniform over
                :attr:`duration`.

        Returns:
            The tracker's result, and the executed (M, 3) brush path (x, y, yaw) over its wipe
            and the lift off its end (``TrackedTrajectory.on_table``), from the forward kinematics
            of the tracked joints. The motion then goes back to the neutral posture it
            started from.

        Raises:
            TrackingError: the tracking QP failed.
            UnsafeCommandError: the tracked motion failed the safety check.
        """
        dt = self.duration / (len(planned) - 1)
        with warnings.catch_warnings():
            # points out of reach are clipped and counted in the result
            warnings.simplefilter("ignore", UserWarning)
            tracked = self.tracker.track(planned, self.scene.table.height, dt=dt, q_end=self.robot.neutral())
        poses = np.array([self.robot.tool_pose(q) for q in tracked.q[tracked.on_table]])
        executed = np.column_stack(
            [poses[:, 0, 3], poses[:, 1, 3], np.arctan2(poses[:, 1, 0], poses[:, 0, 0])]
        )
        return tracked, executed

    def run(self) -> SweepOutcome:
        """Render, plan, track and push (see the module docstring).

        Raises:
            TrackingError: the tracking QP failed.
            UnsafeCommandError: the tracked motion failed the safety check.
        """
        start_time = time.perf_counter()
        scene = self.scene
        image = render_sweep_image(scene)
        plan = self.planner.plan(image, PlanOptions(start=self.start, goal=self.goal, tau=self.duration))
        planned = np.asarray(plan.trajectory, dtype=float)
        tracked, executed = self.track(planned)
        wipe = tracked.wipe
        result = sweep(scene, BrushPath(executed, tracked.normal_forces[tracked.on_table] > 0))
        errors = tracked.position_errors[wipe]
        return SweepOutcome(
            success=result.success,
            final_distance=result.distance_to_dustpan,
            final_position=result.final_position,
            fell_off=result.fell_off,
            dustpan=np.asarray(scene.dustpan.position, dtype=float),
            dmp_goal=self.goal,
            tau=self.config.tau,
            duration=float(plan.times[-1] - plan.times[0]),
            executed_duration=float(tracked.t[tracked.wipe_end - 1] - tracked.t[tracked.wipe_start]),
            tracking_error_mean=float(errors.mean()),
            tracking_error_max=float(errors.max()),
            yaw_error_max=float(tracked.yaw_errors[wipe].max()),
            n_clipped=tracked.clip.n_clipped,
            object_px=np.asarray(plan.raw.position_px, dtype=float),
            seconds=time.perf_counter() - start_time,
            planned=planned,
            executed=executed,
            trash_path=result.positions,
            image=image,
            scene=scene,
        )


def load_ddmp_planner(path: str | Path | None) -> Planner[Any]:
    """The Deep-DMP planner of ``path``, or of :data:`DEFAULT_DDMP_CHECKPOINT` when None.

    Raises:
        CheckpointError: missing (the message says how to make one), corrupt, or a GMM planner.
    """
    return load_planner_of_kind(path, "ddmp", DEFAULT_DDMP_CHECKPOINT)


#: The trash's path in the sweep figures (RGB, 0-255): red.
TRASH_PATH_RGB8 = (220, 40, 40)


def sweep_overlay(outcome: SweepOutcome) -> ImageU8:
    """The network image, 3x, with the planned brush path in blue, the executed one in green,
    the trash's path in red.

    Returns:
        (600, 600, 3) uint8 RGB.
    """
    import cv2

    scale = 3
    image = cv2.resize(outcome.image, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)

    def polyline(xy: FloatArray, rgb: tuple[int, int, int]) -> None:
        if len(xy) < 2:
            return
        pixels = (project_table_points(outcome.scene, xy) + 0.5) * scale
        points = np.round(pixels * 4).astype(np.int32).reshape(-1, 1, 2)  # 2 fractional bits
        cv2.polylines(image, [points], False, rgb, 2, cv2.LINE_AA, shift=2)

    polyline(outcome.executed[:, :2], EXECUTED_RGB8)
    polyline(outcome.planned[:, :2], PLANNED_RGB8)
    polyline(outcome.trash_path, TRASH_PATH_RGB8)
    return np.asarray(image, dtype=np.uint8)


def plot_sweep(outcome: SweepOutcome, path: Path) -> Path:
    """Write the brush's x, y and yaw over time, planned and executed, as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(6, 6), dpi=110, sharex=True)
    t_plan = np.linspace(0.0, outcome.duration, len(outcome.planned))
    # the executed poses run at the plan's period: the sweep, then the lift off its end
    t_exec = np.arange(len(outcome.executed)) * (outcome.duration / (len(outcome.planned) - 1))
    spans = (0.02, 0.02, 0.2)  # the least range shown [m, m, rad]: a still axis stays flat
    for ax, k, label in zip(axes, range(3), ("x [m]", "y [m]", "yaw [rad]"), strict=True):
        ax.plot(t_plan, outcome.planned[:, k], color="tab:blue", label="planned")
        ax.plot(t_exec, outcome.executed[:, k], color="tab:green", linestyle="--", label="executed")
        low, high = ax.get_ylim()
        if high - low < spans[k]:
            middle = (low + high) / 2
            ax.set_ylim(middle - spans[k] / 2, middle + spans[k] / 2)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend()
    axes[-1].set_xlabel("t [s]")
    verdict = "success" if outcome.success else "miss"
    fig.suptitle(
        f"tau x{outcome.tau:g}: {verdict}, {outcome.final_distance * 100:.1f} cm from the pan centre"
    )
    fig.tight_layout()
    return write_figure_atomic(fig, path)


def plot_sweep_image(outcome: SweepOutcome, path: Path) -> Path:
    """Write the network image with the planned and executed brush paths and the trash's path,
    with a legend and the outcome, as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    fig, ax = plt.subplots(figsize=(5.6, 5.9), dpi=110)
    ax.imshow(sweep_overlay(outcome))
    ax.set_axis_off()
    ax.legend(
        handles=legend_lines(
            (
                (PLANNED_RGB8, "brush, planned"),
                (EXECUTED_RGB8, "brush, executed"),
                (TRASH_PATH_RGB8, "trash"),
            )
        ),
        loc="lower left",
        fontsize=8,
    )
    verdict = "in the dustpan" if outcome.success else "missed the dustpan"
    ax.set_title(
        f"sweep, tau x{outcome.tau:g}: the trash {verdict}, {outcome.final_distance * 100:.1f} cm from "
        "its centre\n(the camera image the Deep-DMP planned on)",
        fontsize=9,
    )
    fig.tight_layout()
    return write_figure_atomic(fig, path)


def write_sweep_outputs(outcome: SweepOutcome, out: str | Path) -> list[Path]:
    """Write ``sweep.png`` (:func:`plot_sweep_image`) and ``sweep_motion.png`` (:func:`plot_sweep`)
    into ``out``."""
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    return [
        plot_sweep_image(outcome, folder / "sweep.png"),
        plot_sweep(outcome, folder / "sweep_motion.png"),
    ]


# --------------------------------------------------------------------------- command line


def add_sweep_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of ``tableclean sweep`` to ``parser``."""
    parser.add_argument("--scene", help="KUKA sweep scene JSON (default: a seeded training-region scene)")
    parser.add_argument(
        "--goal",
        type=float,
        nargs=2,
        metavar=("X", "Y"),
        help="move the dustpan to (X, Y) [m]; the DMP goal follows",
    )
    parser.add_argument(
        "--tau", type=float, default=1.0, help="temporal scaling: the motion lasts tau x 9.58 s (default 1)"
    )
    parser.add_argument(
        "--checkpoint", help=f"Deep-DMP checkpoint of `tableclean train` (default {DEFAULT_DDMP_CHECKPOINT})"
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the random scene (default 0)")
    parser.add_argument("--out", help="folder for the figures and the results JSON")
    parser.add_argument("--json", action="store_true", help="print machine-readable JSON")
    add_viewer_arguments(parser)


def run_sweep(args: argparse.Namespace) -> int:
    """Run ``tableclean sweep`` from parsed options; prints the outcome. Returns 0."""
    if args.out:
        check_output_folder(args.out)
    if args.html:
        check_output_file(args.html, "--html")
    if args.view:
        from tableclean.viewer import check_port

        check_port(args.port)
    if args.scene:
        scene = load_sweep_scene(args.scene)
        source = args.scene
    else:
        scene = random_sweep_start(args.seed)
        source = f"random training-region scene, seed {args.seed}"
    config = SweepConfig(tau=args.tau, goal=None if args.goal is None else (args.goal[0], args.goal[1]))
    planner = load_ddmp_planner(args.checkpoint)
    pipeline = SweepPipeline(scene, planner, config)  # checks the goal first
    if config.goal is not None:
        shift = math.dist(config.goal, DEFAULT_DUSTPAN.position)
        if shift > TESTED_GOAL_SHIFT:
            print(
                f"note: the dustpan is {100 * shift:.0f} cm from the training pan "
                f"{list(DEFAULT_DUSTPAN.position)} m; experiment paper2 succeeds up to "
                f"{100 * TESTED_GOAL_SHIFT:.0f} cm and rarely at 10-11 cm: a DMP goal change shifts the "
                "whole path, and the brush may pass beside the trash",
                file=sys.stderr,
            )
    outcome = pipeline.run()
    report: dict[str, Any] = {
        "scene": source,
        "checkpoint": str(args.checkpoint or DEFAULT_DDMP_CHECKPOINT),
        **outcome.summary(),
        "outputs": [],
    }
    if args.view or args.html:
        from tableclean.viewer import replay_sweep

        replay = replay_sweep(outcome, html=args.html, live=args.view, port=args.port)
        if args.html:
            report["outputs"].append(str(args.html))
        replay.viewer.hold()  # waits for Enter on a terminal only; headless runs go on
        replay.viewer.close()
    if args.out:
        report["outputs"] = [str(p) for p in write_sweep_outputs(outcome, args.out)]
        results = Path(args.out) / "sweep.json"
        report["outputs"].append(str(results))
        write_text_atomic(results, json.dumps(report, indent=2) + "\n")
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    start = np.round(scene.trash.position, 3).tolist()
    verdict = "SUCCESS: in the dustpan" if outcome.success else "FAILED: not in the dustpan"
    if outcome.fell_off:
        verdict = "FAILED: pushed off the table"
    print(
        f"{source}: {scene.trash.shape} at {start} m -> {np.round(outcome.final_position, 3).tolist()} m; "
        f"{verdict}, {100 * outcome.final_distance:.1f} cm from the pan centre "
        f"{np.round(outcome.dustpan, 3).tolist()} m"
    )
    print(
        f"tau x{outcome.tau:g}: {outcome.duration:.2f} s; DMP goal {np.round(outcome.dmp_goal, 3).tolist()}, "
        f"brush ends at {np.round(outcome.executed[-1], 3).tolist()}; tracking error "
        f"{1e3 * outcome.tracking_error_mean:.2f} mm mean, {1e3 * outcome.tracking_error_max:.2f} mm max; "
        f"{outcome.seconds:.2f} s"
    )
    for path in report["outputs"]:
        print(f"wrote {path}")
    return 0
