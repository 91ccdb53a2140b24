"""Paper 1's closed loop on the simulated iCub: ``tableclean clean``, with no human in the loop.

One repetition r = 1, 2, ... (:meth:`CleaningPipeline.repetition`), on the table world
left by repetition r - 1:

1. render the robot camera image at the home posture (encoders ``q_home``; the simulator
   renders through the TRUE kinematics and lens of the scene's errors);
2. warp it into the virtual image with H(q) of the MODEL and the saved G (paper 1 eqs. 1-4);
   without a calibration file, G is computed first from the simulated marked table, as
   ``tableclean calibrate`` does (:func:`calibrate_scene`);
3. plan: the GMM planner's 5-component GMM over (t, x, y), then GMR, gives the 200-point
   path (x, y) [m] in frame O (paper 1, II-B). By default the planner sees the table only
   (``CleanConfig.table_only``): the virtual pixels off the table are set to black first;
4. time it from rest to rest within the sponge's speed and acceleration caps, never faster
   than the planner's own timing (:func:`~tableclean.control.path_timing.time_path`), and
   track it with the force-bounded placo tracker at the table height
   (:class:`~tableclean.control.TrajectoryTracker`): the joint trajectory is what the
   encoders are commanded to. The height is the table as the MODEL sees it: the plane
   through the marker positions the hand touched when G was calibrated, at the planned
   path's centre (:func:`model_table_height`). With the simulated iCub's default errors the
   model puts the table 1-1.5 cm above its true h_t; tracking at the true h_t would press
   the true sponge 1.6 cm into the table (16-19 N instead of the 2-10 N band);
5. execute in the simulator: the true sponge path is the TRUE forward kinematics of those
   joints (encoders + the scene's offsets), its contact force the tracker's spring model
   f_n = k_s (h_t - z_tool) at the true sponge height; the cleaning physics
   (:meth:`~tableclean.sim.TableWorld.wipe`) applies it to the ink and the lentils, over the
   wipe and the lift off its end (the sponge still touches the table at first). The motion
   ends at rest and goes back to ``q_home``, where the next image is taken;
6. measure: the robot camera image after the wipe is warped and segmented (m1, eq. 8, or m2,
   eq. 9, as the paper measures them) and put beside the simulator's ground truth; with the
   contact-force range, the tracking error (commanded versus reached by the model) and the
   wall time of the repetition. The image after repetition r is the image repetition r + 1
   plans from.

A table that looks clean is wiped again along the earlier paths (``CleanConfig.repeat_when_clean``):
when the segmentation sees no dirt (fewer than
:data:`~tableclean.sim.segmentation_metrics.MIN_DIRT_PIXELS` pixels) in the image a
repetition plans from, the loop takes the paths planned so far, in turn (the first, then
the second, ..., then the first again), instead of asking the planner. The planner never
saw a clean table (the teacher does not demonstrate on one), and the ink the camera no
longer sees lies under the earlier wipes, which left it: the first path was planned for the
whole stain, the later ones for what was still seen of it. Repeating only the last path,
a short stroke for a small remnant that the stroke itself has since wiped, left the faint
ink under the first wipe: on the seed-7 selection scenes of ``experiment paper1`` (15 marker
scenes, left arm, shipped planner) 1.8 +- 1.6 % of the marker stayed, against 1.1 +- 1.3 %
with the paths in turn, and 1.3 +- 1.4 % repeating the first. The rule is the loop's, for
both planners; asked anyway (``--replan-when-clean``), the scripted baseline repeats its last
path by itself.

The execution is kinematic: the tracker's joint trajectory, played back exactly, with the
spring-model force. The torque-level force QP in the 1 kHz contact simulation
(:func:`~tableclean.control.simulate_wipe`) takes far longer than the 1 s per repetition
this loop is meant for, so it is not used here.

Everything random is seeded by the scene: the sensor noise draws from
``numpy.random.default_rng(scene.seed)``, the physics from the scene's seed, so a scene, a
planner and a calibration give the same repetitions every time.
"""

from __future__ import annotations

import argparse
import json
import math
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple, Protocol, runtime_checkable

import numpy as np
import torch
from numpy.typing import NDArray

from tableclean.control.path_timing import PathSpeedLimits, time_path
from tableclean.control.trajectory_tracker import (
    CLOSED_LOOP_TRACKING,
    SpongeContact,
    TrackerConfig,
    TrajectoryTracker,
)
from tableclean.errors import (
    CalibrationFileError,
    CheckpointError,
    OutOfReachError,
    SceneError,
    TrajectoryInputError,
    UnknownArmError,
    UnknownRobotError,
)
from tableclean.learning.gmm_planner import GmmPlanner
from tableclean.learning.planner import Planner, PlanOptions, load
from tableclean.robots.icub import ARMS, ICUB_TABLE_HEIGHTS, ICubArmModel
from tableclean.sim.calibration_world import CalibrationWorld
from tableclean.sim.cleaning_physics import SpongePath, TableWorld
from tableclean.sim.ground_truth_metrics import world_metrics
from tableclean.sim.kinematic_errors import KinematicErrors
from tableclean.sim.scene import TableScene, load_scene
from tableclean.sim.scene_generators import random_lentil_scene, random_marker_scene
from tableclean.sim.scene_rendering import (
    SceneRenderer,
    SceneRenderSettings,
    scene_kinematic_errors,
    table_mask_virtual,
)
from tableclean.sim.segmentation_metrics import (
    MIN_DIRT_PIXELS,
    SegmentationMetrics,
    SegmentedMetrics,
    compare_with_ground_truth,
)
from tableclean.sim.wipe_demos import robot_errors_of
from tableclean.vision.atomic_files import (
    check_output_file,
    check_output_folder,
    write_figure_atomic,
    write_text_atomic,
)
from tableclean.vision.table_calibration import TableCalibration
from tableclean.vision.virtual_camera import VIRTUAL_FRAME

FloatArray = NDArray[np.float64]
ImageU8 = NDArray[np.uint8]

#: Path colours of the figures (RGB, 0-255), as in the papers: planned blue, executed green.
PLANNED_RGB8 = (40, 90, 230)
EXECUTED_RGB8 = (40, 200, 60)

#: The issue's targets after 5 repetitions: marker area left under 10 % (m1), lentils under
#: 0.06 m from corner o (m2).
TARGETS = {"marker": 10.0, "lentils": 0.06}

#: The shipped planners: ``models/`` of the source tree, found from any working folder
#: with the editable install of ``make``; a plain install has none, and the commands
#: then ask for ``--checkpoint``.
SHIPPED_MODELS = Path(__file__).resolve().parents[1] / "models"
#: The checkpoint ``tableclean clean`` uses when none is given.
DEFAULT_GMM_CHECKPOINT = SHIPPED_MODELS / "gmm_hypotheses.pt"
#: Robots ``tableclean clean`` runs on (paper 1 is the iCub's).
CLEAN_ROBOTS = ("icub",)
#: Tasks of a random scene: paper 1's two.
CLEAN_TASKS = ("marker", "lentils")


@runtime_checkable
class PathPlanner(Protocol):
    """A non-learned planner the closed loop can run instead of a GMM planner
    (e.g. :class:`~tableclean.scripted_baseline.ScriptedBaseline`)."""

    name: str

    def plan_path(self, image: ImageU8) -> FloatArray:
        """The (200, 2) path (x, y) [m] in frame O for a (240, 320, 3) uint8 virtual image."""
        ...


def planner_checkpoint_help(kind: str) -> str:
    """How to get a checkpoint of planner ``kind`` (``gmm`` or ``ddmp``), for error messages."""
    if kind == "gmm":
        return (
            "make one with `tableclean generate --task wipe --out wipe.h5` then "
            "`tableclean train --planner gmm --data wipe.h5 --out runs/gmm`, and pass "
            "--checkpoint runs/gmm/checkpoint.pt"
        )
    return (
        "make one with `tableclean generate --task sweep --out sweep.h5` then "
        "`tableclean train --planner ddmp --data sweep.h5 --out runs/ddmp`, and pass "
        "--checkpoint runs/ddmp/checkpoint.pt"
    )


def load_planner_of_kind(path: str | Path | None, kind: str, default: Path) -> Planner[Any]:
    """Load the planner of a checkpoint and check that it is of ``kind``.

    Args:
        path: the checkpoint; None for ``default``.
        kind: ``"gmm"`` or ``"ddmp"``.
        default: the shipped checkpoint used when ``path`` is None.

    Raises:
        CheckpointError: no file there (the message says how to make one), a corrupt file,
            or a planner of the other kind.
    """
    target = Path(default if path is None else path)
    if not target.is_file():
        which = "the default checkpoint" if path is None else "the checkpoint"
        raise CheckpointError(f"{which} {target} does not exist; {planner_checkpoint_help(kind)}")
    planner = load(target)
    if planner.kind != kind:
        raise CheckpointError(
            f"{target} holds a {planner.kind} planner; this command needs a {kind} planner. "
            f"To get one, {planner_checkpoint_help(kind)}"
        )
    return planner


def plan_for_arm(
    planner: Planner[Any], image: ImageU8, arm: str, planner_arm: str, task: str | None = None
) -> FloatArray:
    """A GMM planner's (200, 2) path (x, y) [m] for the virtual image of ``arm``.

    A planner trained on ``planner_arm``'s demonstrations sees the other arm's image
    mirrored (:meth:`~tableclean.vision.VirtualImageFrame.mirror_image`), and its path is
    mirrored back (y -> -y), as paper 1 runs the left arm on right-arm demonstrations.
    ``task`` (``"wipe-marker"`` or ``"wipe-lentils"``) is passed as ``PlanOptions.task``: a
    planner whose sets of outputs are split by task plans with a set of that task's own.
    """
    mirrored = arm != planner_arm
    seen = VIRTUAL_FRAME.mirror_image(image) if mirrored else image
    planned = np.asarray(planner.plan(seen, PlanOptions(task=task)).trajectory, dtype=float)
    return planned * np.array([1.0, -1.0]) if mirrored else planned


class LearnedPathPlanner:
    """A GMM planner as a :class:`PathPlanner` of one arm's virtual images.

    ``tableclean generate --followup-planner`` gives it to the demo workers, whose
    follow-up demos then start from the tables this planner leaves (DAgger). Unpickled
    in a worker process, it sets torch to one thread, as the workers share the cores.

    Args:
        planner: a GMM planner.
        arm: the arm of the images it is given.
        planner_arm: the arm of the demonstrations it learned from.

    Attributes:
        name: what names it in a data set's settings: ``"gmm weights sha256:<hex>"``
            (:meth:`~tableclean.learning.planner.Planner.weights_checksum`), the same for
            every checkpoint file of these weights; a planner with an input support
            (:attr:`~tableclean.learning.gmm_planner.GmmPlanner.input_support`) adds
            ``" input support sha256:<hex>"``, as the support changes its plans.

    Raises:
        CheckpointError: a planner that is not a GMM planner.
    """

    def __init__(self, planner: Planner[Any], arm: str, planner_arm: str = "right") -> None:
        if planner.kind != "gmm":
            raise CheckpointError(
                f"the follow-up planner must be a gmm planner; got a {planner.kind} planner. "
                f"To get one, {planner_checkpoint_help('gmm')}"
            )
        self.planner = planner
        self.arm = arm
        self.planner_arm = planner_arm
        self.name = f"{planner.kind} weights sha256:{planner.weights_checksum()}"
        support = planner.support_checksum() if isinstance(planner, GmmPlanner) else None
        if support is not None:
            self.name += f" input support sha256:{support}"

    def plan_path(self, image: ImageU8, task: str | None = None) -> FloatArray:
        """The planner's (200, 2) path (x, y) [m] for a (240, 320, 3) uint8 virtual image of :attr:`arm`,
        told ``task`` (``PlanOptions.task``) when given: the demo workers tell it each demo's."""
        return plan_for_arm(self.planner, image, self.arm, self.planner_arm, task)

    def __setstate__(self, state: dict[str, Any]) -> None:
        torch.set_num_threads(1)
        self.__dict__.update(state)


@dataclass(frozen=True)
class CleanConfig:
    """Settings of the closed loop.

    Attributes:
        repetitions: cleaning repetitions, >= 1 (paper 1 runs 5).
        eye: the camera the robot looks with; None (the default) takes the eye that mirrors the
            planner's set-up onto the arm (:meth:`eye_for`): paper 1's right eye for the right
            arm, the left eye for the left arm.
        wipe_speed: mean sponge speed the planned path is timed at [m/s]; 0.12 m/s, the
            middle of the teacher's 10-18 cm/s, so the tracker sees demo-like speeds.
        min_duration: shortest wipe [s]; 2 s keeps a short path gentle.
        max_duration: longest wipe [s]; 12 s bounds the time of a looping path.
        wipe_limits: the planned samples, uniform over that duration, are then timed from
            rest to rest within these sponge speed and acceleration caps, never faster than
            the planner's own timing (:func:`~tableclean.control.path_timing.time_path`).
        calibration_views: simulated views of the marked table G is fitted on (when no
            calibration file is given); 3, as the data sets do.
        calibration_seed: seed of that marked table and its views.
        planner_arm: the arm whose demonstrations the planner learned from (paper 1: the
            right). Another arm plans through the sagittal mirror: the iCub's arms are
            mirror images (to 4e-16 m), so the virtual image is mirrored (y -> -y,
            :meth:`~tableclean.vision.VirtualImageFrame.mirror_image`), planned, and the path
            mirrored back. Each arm keeps its own kinematic errors, which its own G corrects.
        table_only: show a learned planner the table only: virtual pixels whose centre is off
            the table (the scene's rectangle, where G puts it) are set to black before planning.
            The lower the table, the wider the band of floor the camera sees around it in the
            virtual image, and a planner trained at the recording height (-0.01 m) plans off
            that floor: with a GMM trained on whole images, on 8 scenes at -0.10 m, the marker
            area left after 5 repetitions was 44 % with the floor in view and 8.5 % without
            it. The shipped GMM is trained on table-only images too (``generate
            --table-only``). It also hides whatever lies off the table (paper 1 Fig. 11's red
            patch) from the planner. The scripted baseline segments the table itself and is
            not affected.
        repeat_when_clean: when the segmentation sees no dirt in the image a repetition plans
            from, wipe along the paths planned so far, in turn, instead of planning (see the
            module docstring).
            On the marker scenes of ``experiment paper1`` a wipe often leaves faint ink
            that the segmentation no longer sees; shown what looks like a clean table, the
            planner wiped elsewhere, and that ink stayed. False always plans.
    """

    repetitions: int = 5
    eye: str | None = None
    wipe_speed: float = 0.12
    min_duration: float = 2.0
    max_duration: float = 12.0
    wipe_limits: PathSpeedLimits = field(default_factory=PathSpeedLimits)
    calibration_views: int = 3
    calibration_seed: int = 0
    planner_arm: str = "right"
    table_only: bool = True
    repeat_when_clean: bool = True

    def eye_for(self, arm: str) -> str:
        """The camera used with ``arm``: :attr:`eye`, or if None the planner's right eye mirrored
        with the arm (the planner learned from the right eye, paper 1)."""
        if self.eye is not None:
            return self.eye
        return "right" if arm == self.planner_arm else "left"

    def __post_init__(self) -> None:
        if (
            isinstance(self.repetitions, bool)
            or not isinstance(self.repetitions, int)
            or self.repetitions < 1
        ):
            raise TrajectoryInputError(f"repetitions must be an integer >= 1; got {self.repetitions!r}")
        if self.planner_arm not in ARMS:
            raise UnknownArmError(f"planner_arm must be one of {', '.join(ARMS)}; got {self.planner_arm!r}")
        if self.eye is not None and self.eye not in ARMS:
            raise UnknownArmError(f"eye must be one of {', '.join(ARMS)}; got {self.eye!r}")
        if not (math.isfinite(self.wipe_speed) and 0.01 <= self.wipe_speed <= 0.5):
            raise TrajectoryInputError(f"wipe_speed must be in [0.01, 0.5] m/s; got {self.wipe_speed!r}")
        if not 0.5 <= self.min_duration <= self.max_duration <= 60.0:
            raise TrajectoryInputError(
                "durations must satisfy 0.5 <= min_duration <= max_duration <= 60 s; got "
                f"{self.min_duration!r}, {self.max_duration!r}"
            )
        if not isinstance(self.wipe_limits, PathSpeedLimits):
            raise TrajectoryInputError(
                f"wipe_limits must be a PathSpeedLimits; got {type(self.wipe_limits).__name__}"
            )
        if not 1 <= self.calibration_views <= 20 or self.calibration_seed < 0:
            raise TrajectoryInputError(
                "calibration_views must be in [1, 20] and calibration_seed >= 0; got "
                f"{self.calibration_views!r}, {self.calibration_seed!r}"
            )


class Repetition(NamedTuple):
    """What one cleaning repetition did and measured.

    Attributes:
        number: the repetition number r, from 1.
        m1_segmented: dirty area left by segmentation [%] (paper 1 eq. 8); NaN without marker ink.
        m1_visible: the ground truth at the segmenter's visibility threshold [%], what a perfect
            segmentation would read; NaN without marker ink.
        m1_true: the ground truth, ink-weighted [%]; NaN without marker ink.
        m2_segmented: lentil centroid to corner o by segmentation [m] (paper 1 eq. 9); NaN
            without lentils (or none seen).
        m2_true: the ground truth [m]; NaN without lentils on the table.
        lentils_fallen: lentils pushed off the table so far.
        force_min: smallest true contact force over the wipe samples in contact [N] (the spring
            model at the true sponge height on the true table); NaN if none.
        force_max: largest true contact force over the wipe [N]; NaN if no sample touched.
        tracked_height: the table height the tracker aimed at, as the model sees it [m].
        in_contact: fraction of the wipe samples with the sponge on the table.
        tracking_error_mean: mean distance between the commanded and the reached sponge
            position (model kinematics) over the wipe [m].
        tracking_error_max: the largest [m].
        execution_error_max: largest distance of the true sponge path from the model's over
            the wipe [m]: the robot's kinematic error, which G does not remove from the hand.
        n_clipped: planned points moved into the reach band by the tracker.
        repeated: the path is an earlier repetition's, because the table looked clean
            (``CleanConfig.repeat_when_clean``).
        duration: the wipe's duration as tracked, timed within ``CleanConfig.wipe_limits`` [s].
        sample_period: the period of the tracked samples [s]: the planned samples' period
            over the duration planned from the path's length.
        planned_times: (200,) the instants of the planned samples in the timed wipe [s].
        seconds: wall time of the repetition: render, warp, plan, track, physics, measure [s].
        planned: (200, 2) the planned path (x, y) [m] in frame O.
        executed: (M, 2) the true sponge path over the wipe and the lift off its end (x, y)
            [m]: what the cleaning physics executed.
        virtual_image: (240, 320, 3) uint8 the virtual image the path was planned from.
    """

    number: int
    m1_segmented: float
    m1_visible: float
    m1_true: float
    m2_segmented: float
    m2_true: float
    lentils_fallen: int
    force_min: float
    force_max: float
    tracked_height: float
    in_contact: float
    tracking_error_mean: float
    tracking_error_max: float
    execution_error_max: float
    n_clipped: int
    repeated: bool
    duration: float
    sample_period: float
    planned_times: FloatArray
    seconds: float
    planned: FloatArray
    executed: FloatArray
    virtual_image: ImageU8

    def summary(self) -> dict[str, float | int | None]:
        """The scalar fields as JSON values (NaN as None), rounded for reading."""

        def value(x: float, digits: int) -> float | None:
            return None if not math.isfinite(x) else round(float(x), digits)

        return {
            "repetition": self.number,
            "m1_segmented_pct": value(self.m1_segmented, 2),
            "m1_visible_pct": value(self.m1_visible, 2),
            "m1_true_pct": value(self.m1_true, 2),
            "m2_segmented_m": value(self.m2_segmented, 4),
            "m2_true_m": value(self.m2_true, 4),
            "lentils_fallen": self.lentils_fallen,
            "force_min_n": value(self.force_min, 2),
            "force_max_n": value(self.force_max, 2),
            "tracked_height_m": value(self.tracked_height, 4),
            "in_contact": value(self.in_contact, 3),
            "tracking_error_mean_mm": value(1e3 * self.tracking_error_mean, 2),
            "tracking_error_max_mm": value(1e3 * self.tracking_error_max, 2),
            "execution_error_max_mm": value(1e3 * self.execution_error_max, 2),
            "clipped_points": self.n_clipped,
            "repeated_path": self.repeated,
            "duration_s": value(self.duration, 2),
            "seconds": value(self.seconds, 3),
        }


class CleaningRun(NamedTuple):
    """A whole closed-loop run.

    Attributes:
        scene: the scene before cleaning.
        task: ``"marker"`` (m1) or ``"lentils"`` (m2), from the scene's dirt (marker if both).
        calibration: the G correction used.
        calibration_source: the calibration file, or ``"computed"``.
        initial_m2_true: m2 before cleaning [m] (NaN without lentils); m1 starts at 100 %.
        initial_m2_segmented: m2 of the first image by segmentation [m].
        repetitions: one result per repetition, in order.
    """

    scene: TableScene
    task: str
    calibration: TableCalibration
    calibration_source: str
    initial_m2_true: float
    initial_m2_segmented: float
    repetitions: tuple[Repetition, ...]


def check_table_height(height: float, margin: float = TrackerConfig().height_margin) -> float:
    """h_t [m] if the iCub reaches it (paper 1's heights, ``margin`` either side).

    Raises:
        OutOfReachError: a table height the arm cannot wipe at.
    """
    lo, hi = min(ICUB_TABLE_HEIGHTS) - margin, max(ICUB_TABLE_HEIGHTS) + margin
    if not (math.isfinite(height) and lo <= height <= hi):
        raise OutOfReachError(
            f"table height {height!r} m is outside what the iCub reaches ([{lo:.3f}, {hi:.3f}] m; "
            f"paper 1 uses {', '.join(f'{h:g}' for h in ICUB_TABLE_HEIGHTS)} m); give a table in that range"
        )
    return float(height)


def random_table_scene(
    seed: int, task: str = "marker", arm: str = "right", table_height: float = -0.10
) -> TableScene:
    """The seeded random scene of ``tableclean clean`` without ``--scene``.

    A marker or lentil scene in the arm's reach band, with the simulated iCub's default
    kinematic errors (:meth:`KinematicErrors.default_for`), which G corrects.

    Args:
        seed: the scene's seed, >= 0.
        task: ``"marker"`` or ``"lentils"``.
        arm: ``"right"`` or ``"left"``.
        table_height: h_t [m].

    Raises:
        SceneError: an unknown task or a negative seed.
        UnknownArmError: an unknown arm.
        OutOfReachError: a table height the arm cannot reach.
    """
    if task not in CLEAN_TASKS:
        raise SceneError("task", f"expected one of {', '.join(CLEAN_TASKS)}; got {task!r}")
    if arm not in ARMS:
        raise UnknownArmError(f"arm must be one of {', '.join(ARMS)}; got {arm!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise SceneError("seed", f"expected an integer >= 0; got {seed!r}")
    errors = robot_errors_of(KinematicErrors.default_for(arm))
    make = random_marker_scene if task == "marker" else random_lentil_scene
    return make(seed, arm, check_table_height(table_height), errors)


def load_table_scene(path: str | Path) -> TableScene:
    """Load a scene file for ``tableclean clean``: it must be an iCub table scene.

    Raises:
        SceneError: unreadable, invalid, a sweep scene, or a scene without dirt.
    """
    scene = load_scene(path)
    if not isinstance(scene, TableScene):
        raise SceneError(
            "robot",
            "this is a KUKA sweep scene; `tableclean clean` needs an iCub table scene "
            "(use `tableclean sweep` for it)",
            source=str(path),
        )
    if not scene.dirt:
        raise SceneError("dirt", "the scene has no marker strokes or lentils to clean", source=str(path))
    return scene


def calibrate_scene(
    robot: ICubArmModel, scene: TableScene, eye: str = "right", views: int = 3, seed: int = 0
) -> TableCalibration:
    """G (paper 1 eq. 4) for the scene's robot and table, as ``tableclean calibrate`` computes it.

    The simulated marked table at the scene's height, seen by a robot with the scene's
    kinematic errors; the hand measures the markers through the model's kinematics
    (:class:`~tableclean.sim.CalibrationWorld`), and G is fitted on ``views`` images (the
    home posture and torso-moved ones) by :func:`~tableclean.vision.calibrate_table`.

    Args:
        robot: the arm model.
        scene: the table scene (height, errors).
        eye: the camera.
        views: views of the marked table, >= 1.
        seed: seed of the table's grain and of the views.
    """
    errors = scene_kinematic_errors(scene.kinematic_errors)
    camera = SceneRenderSettings().camera
    world = CalibrationWorld(robot, scene.table.height, errors=errors, camera=camera, eye=eye, seed=seed)
    return world.calibrate(views, seed=seed)


def model_table_height(calibration: TableCalibration, xy: FloatArray) -> float:
    """The table height [m] under ``xy`` as the robot's model sees it.

    The least-squares plane z = a + b x + c y through the marker positions the hand measured
    (through the model's forward kinematics) during calibration, at the mean of ``xy`` (N, 2)
    [m]. With fewer than 3 markers, or markers on a line, their mean height.
    """
    markers = calibration.marker_positions
    centre = np.asarray(xy, dtype=float).reshape(-1, 2).mean(axis=0)
    design = np.column_stack([np.ones(len(markers)), markers[:, :2]])
    if len(markers) < 3 or np.linalg.matrix_rank(design) < 3:
        return float(markers[:, 2].mean())
    coef = np.linalg.lstsq(design, markers[:, 2], rcond=None)[0]
    return float(coef[0] + coef[1:] @ centre)


def load_calibration(path: str | Path, scene: TableScene, eye: str = "right") -> TableCalibration:
    """Read a calibration file and check it is for this arm, camera and table height.

    Raises:
        CalibrationFileError: unreadable, invalid, or of another arm, eye or height.
    """
    calibration = TableCalibration.load(path)
    height = scene.table.height
    if calibration.arm != scene.arm or calibration.eye != eye:
        raise CalibrationFileError(
            f"{path} is for the {calibration.arm} arm and {calibration.eye} eye; this run uses the "
            f"{scene.arm} arm and {eye} eye. Run `tableclean calibrate --arm {scene.arm} "
            f"--table-height {height:g}`"
        )
    if abs(calibration.table_height - height) > 1e-6:
        raise CalibrationFileError(
            f"{path} was computed at table height {calibration.table_height:g} m; the scene's table is "
            f"at {height:g} m, and G holds for one height only. Run `tableclean calibrate --arm "
            f"{scene.arm} --table-height {height:g}`, or leave --calibration out to calibrate first"
        )
    return calibration


class CleaningPipeline:
    """The closed loop of paper 1 on one scene; build once, then :meth:`run` or :meth:`repetition`.

    Args:
        scene: the iCub table scene; it fixes the arm and the table height h_t.
        planner: a GMM planner (paper 1), or a :class:`PathPlanner` (the scripted baseline).
        calibration: the G correction; None computes it first (:func:`calibrate_scene`).
        config: repetitions, camera, wipe timing.
        robot: ``"icub"``, the only robot of paper 1.
        arm: the arm to clean with; None takes the scene's, another arm than the scene's is refused.

    Raises:
        UnknownRobotError: another robot than the iCub.
        UnknownArmError: an arm that is not the scene's.
        OutOfReachError: a table height the iCub cannot reach.
        CheckpointError: a planner that is not a GMM planner.
        CalibrationFileError: a calibration of another arm, eye or height.
    """

    def __init__(
        self,
        scene: TableScene,
        planner: Planner[Any] | PathPlanner,
        calibration: TableCalibration | None = None,
        config: CleanConfig | None = None,
        *,
        robot: str = "icub",
        arm: str | None = None,
    ) -> None:
        if robot not in CLEAN_ROBOTS:
            raise UnknownRobotError(
                f"`clean` runs paper 1 on the iCub; got robot {robot!r}. Available: {', '.join(CLEAN_ROBOTS)}"
            )
        if not isinstance(scene, TableScene):
            raise SceneError("", f"the closed loop needs a TableScene; got {type(scene).__name__}")
        if arm is not None and arm not in ARMS:
            raise UnknownArmError(f"arm must be one of {', '.join(ARMS)}; got {arm!r}")
        if arm is not None and arm != scene.arm:
            raise UnknownArmError(
                f"the scene is laid out for the {scene.arm} arm (its dirt lies in that arm's reach); "
                f"got --arm {arm}. Use --arm {scene.arm}, or a scene of the {arm} arm"
            )
        if not isinstance(planner, PathPlanner) and planner.kind != "gmm":
            raise CheckpointError(
                f"the closed loop needs a gmm planner; got a {planner.kind} planner. "
                f"To get one, {planner_checkpoint_help('gmm')}"
            )
        self.config = config or CleanConfig()
        self.eye = self.config.eye_for(scene.arm)
        self.scene = scene
        self.table_height = check_table_height(scene.table.height)
        self.planner = planner
        self.robot = ICubArmModel(scene.arm)
        self.contact = SpongeContact()
        self.tracker = TrajectoryTracker(self.robot, self.contact, CLOSED_LOOP_TRACKING)
        self.renderer = SceneRenderer(scene, model=self.robot)
        self._on_table = table_mask_virtual(scene.table, inset_px=0.0)
        if calibration is None:
            cfg = self.config
            calibration = calibrate_scene(
                self.robot, scene, self.eye, cfg.calibration_views, cfg.calibration_seed
            )
        elif (
            calibration.arm != scene.arm
            or calibration.eye != self.eye
            or abs(calibration.table_height - self.table_height) > 1e-6
        ):
            raise CalibrationFileError(
                f"the calibration is for the {calibration.arm} arm and {calibration.eye} eye at h_t = "
                f"{calibration.table_height:g} m; the scene needs the {scene.arm} arm and {self.eye} eye "
                f"at {self.table_height:g} m"
            )
        self.calibration = calibration
        self.virtual = calibration.virtual_camera(self.robot)
        self.truth = self.renderer.truth
        self.q_home = self.robot.neutral()
        self.task = "marker" if scene.strokes else "lentils"
        self.reset()
        self.metrics = SegmentationMetrics(scene, self.image)

    def reset(self) -> None:
        """Put the table back to the scene as given (dirt, noise and physics seeds, count)."""
        self._rng = np.random.default_rng(self.scene.seed)
        self.world = TableWorld.from_scene(self.scene)
        self.image = self._observe()
        self._count = 0
        self._planned: list[FloatArray] = []  # the paths the planner planned, in order
        self._repeats = 0  # repetitions that took an earlier path
        self._seen: SegmentedMetrics | None = None  # the segmentation of self.image, once measured

    def _observe(self) -> ImageU8:
        """The warped robot image of the world now, at the home posture."""
        raw = self.renderer.robot_image(self.q_home, self.world, eye=self.eye, rng=self._rng)
        return self.virtual.warp(raw, self.q_home)

    def _duration(self, path: FloatArray) -> float:
        cfg = self.config
        length = float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)))
        return float(np.clip(length / cfg.wipe_speed, cfg.min_duration, cfg.max_duration))

    def plan(self, image: ImageU8) -> FloatArray:
        """The planner's (200, 2) path (x, y) [m] for a virtual image, mirrored for the other arm.

        The planner is told the scene's task (``PlanOptions.task``), as the scripted baseline
        and the scoring are: the loop is asked to wipe marker or to gather lentils.
        """
        if isinstance(self.planner, PathPlanner):
            return np.asarray(self.planner.plan_path(image), dtype=float)
        if self.config.table_only:
            image = np.where(self._on_table[:, :, None], image, np.uint8(0))
        return plan_for_arm(self.planner, image, self.scene.arm, self.config.planner_arm, f"wipe-{self.task}")

    def looks_clean(self) -> bool:
        """Whether the segmentation sees no dirt (of the scene's task) in the current image."""
        if self._seen is None:
            self._seen = self.metrics.measure(self.image)
        seen = self._seen
        points = seen.marker_points if self.task == "marker" else seen.lentil_points
        return len(points) < MIN_DIRT_PIXELS

    def repetition(self) -> Repetition:
        """Run the next repetition on the current world (see the module docstring).

        Raises:
            TrackingError: the tracking QP failed (the arm stops at its last safe posture).
            UnsafeCommandError: the tracked motion failed the safety check.
        """
        start = time.perf_counter()
        image = self.image
        if self._planned and self.config.repeat_when_clean and self.looks_clean():
            planned, repeated = self._planned[self._repeats % len(self._planned)], True
            self._repeats += 1
        else:
            planned, repeated = self.plan(image), False
            self._planned.append(planned)
        timed = time_path(planned, self._duration(planned) / (len(planned) - 1), self.config.wipe_limits)
        height = check_table_height(model_table_height(self.calibration, planned))
        with warnings.catch_warnings():
            # points out of reach are clipped and counted in the result
            warnings.simplefilter("ignore", UserWarning)
            tracked = self.tracker.track(
                timed.samples, height, dt=timed.dt, q_start=self.q_home, q_end=self.q_home
            )
        wipe = tracked.wipe
        n_wipe = wipe.stop - wipe.start
        # the wipe and the lift off its end touch the table; the metrics are the wipe's
        true_tool = np.array([self.truth.tool_pose(q)[:3, 3] for q in tracked.q[tracked.on_table]])
        force = self.contact.normal_force(self.table_height, true_tool[:, 2])  # the true table
        self.world.wipe(SpongePath(true_tool[:, :2], force))
        self.image = self._observe()
        self._seen = self.metrics.measure(self.image)
        compared = compare_with_ground_truth(self._seen, self.world)
        weighted = world_metrics(self.world)
        self._count += 1
        touching = force[:n_wipe][force[:n_wipe] > 0]
        errors = tracked.position_errors[wipe]
        truth = compared.ground_truth
        nan = math.nan
        return Repetition(
            number=self._count,
            m1_segmented=compared.segmented.m1,
            m1_visible=truth.marker.m1 if truth.marker is not None else nan,
            m1_true=weighted.marker.m1 if weighted.marker is not None else nan,
            m2_segmented=compared.segmented.m2,
            m2_true=truth.lentils.m2 if truth.lentils is not None else nan,
            lentils_fallen=truth.lentils.n_fallen if truth.lentils is not None else 0,
            force_min=float(touching.min()) if len(touching) else nan,
            force_max=float(touching.max()) if len(touching) else nan,
            tracked_height=height,
            in_contact=float(len(touching) / n_wipe),
            tracking_error_mean=float(errors.mean()),
            tracking_error_max=float(errors.max()),
            execution_error_max=float(
                np.max(np.linalg.norm(true_tool[:n_wipe] - tracked.tool_positions[wipe], axis=1))
            ),
            n_clipped=tracked.clip.n_clipped,
            repeated=repeated,
            duration=timed.duration,
            sample_period=timed.dt,
            planned_times=timed.times,
            seconds=time.perf_counter() - start,
            planned=planned,
            executed=true_tool[:, :2],
            virtual_image=image,
        )

    def run(
        self,
        calibration_source: str = "computed",
        on_repetition: Callable[[Repetition], None] | None = None,
    ) -> CleaningRun:
        """Run ``config.repetitions`` repetitions from the scene as given (:meth:`reset` first).

        Args:
            calibration_source: where G came from, for the record.
            on_repetition: called with each repetition's result as soon as it is done.
        """
        self.reset()
        first = self._seen = self.metrics.measure(self.image)
        initial = world_metrics(self.world)
        reps = []
        for _ in range(self.config.repetitions):
            reps.append(self.repetition())
            if on_repetition is not None:
                on_repetition(reps[-1])
        return CleaningRun(
            scene=self.scene,
            task=self.task,
            calibration=self.calibration,
            calibration_source=calibration_source,
            initial_m2_true=initial.lentils.m2 if initial.lentils is not None else math.nan,
            initial_m2_segmented=first.m2,
            repetitions=tuple(reps),
        )


# --------------------------------------------------------------------------- outputs


def path_overlay(repetition: Repetition) -> ImageU8:
    """The virtual image of a repetition with the planned path in blue, the executed one in green.

    Returns:
        (480, 640, 3) uint8 RGB, the virtual image scaled 2x (the papers' figure colours).
    """
    import cv2

    scale = 2
    image = cv2.resize(repetition.virtual_image, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)

    def polyline(xy: FloatArray, rgb: tuple[int, int, int]) -> None:
        if len(xy) < 2:
            return
        pixels = np.asarray(VIRTUAL_FRAME.table_to_pixels(xy), dtype=float) * scale
        points = np.round(pixels * 4).astype(np.int32).reshape(-1, 1, 2)  # 2 fractional bits
        cv2.polylines(image, [points], False, rgb, 2, cv2.LINE_AA, shift=2)

    polyline(repetition.executed, EXECUTED_RGB8)
    polyline(repetition.planned, PLANNED_RGB8)
    return np.asarray(image, dtype=np.uint8)


def legend_lines(entries: Sequence[tuple[tuple[int, int, int], str]]) -> list[Any]:
    """Legend handles for paths drawn into images: a 2-pixel line of each (RGB 0-255, label)."""
    from matplotlib.lines import Line2D

    return [
        Line2D([], [], color=(r / 255, g / 255, b / 255), lw=2, label=label) for (r, g, b), label in entries
    ]


def plot_metrics(run: CleaningRun, path: Path) -> Path:
    """Write m1 (or m2) per repetition, segmented beside the ground truth, as a PNG (paper 1 Figs. 7, 9)."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    reps = run.repetitions
    r = np.arange(len(reps) + 1)
    fig, ax = plt.subplots(figsize=(5, 3.5), dpi=120)
    if run.task == "marker":
        series = {
            "segmented": [100.0, *(x.m1_segmented for x in reps)],
            "truth (visible ink)": [100.0, *(x.m1_visible for x in reps)],
            "truth (ink-weighted)": [100.0, *(x.m1_true for x in reps)],
        }
        ax.set_ylabel("m1: dirty area left [%]")
    else:
        series = {
            "segmented": [run.initial_m2_segmented, *(x.m2_segmented for x in reps)],
            "truth": [run.initial_m2_true, *(x.m2_true for x in reps)],
        }
        ax.set_ylabel("m2: lentils to corner [m]")
    for label, values in series.items():
        ax.plot(r, values, marker="o", label=label)
    unit = "%" if run.task == "marker" else "m"
    ax.axhline(TARGETS[run.task], color="red", ls=":", lw=1, label=f"target < {TARGETS[run.task]:g} {unit}")
    ax.set_ylim(bottom=0.0)
    ax.set_xlabel("repetition (0: before cleaning)")
    ax.set_xticks(r)
    ax.grid(alpha=0.3)
    ax.legend()
    ax.set_title(f"{run.scene.arm} arm, h_t = {run.scene.table.height:g} m")
    fig.tight_layout()
    return write_figure_atomic(fig, path)


def table_crop(image: ImageU8, scene: TableScene, scale: int = 2, margin_px: int = 12) -> ImageU8:
    """A virtual image, scaled ``scale`` x (a :func:`path_overlay` is 2x), cut to the table
    rectangle with ``margin_px`` virtual pixels around it."""
    corners = np.array(
        [[scene.table.x_range[0], scene.table.y_range[0]], [scene.table.x_range[1], scene.table.y_range[1]]]
    )
    pixels = np.asarray(VIRTUAL_FRAME.table_to_pixels(corners), dtype=float)
    (c0, c1), (r0, r1) = np.sort(pixels[:, 0]), np.sort(pixels[:, 1])
    r0, c0 = max(int(scale * (r0 - margin_px)), 0), max(int(scale * (c0 - margin_px)), 0)
    r1, c1 = int(scale * (r1 + margin_px)), int(scale * (c1 + margin_px))
    return np.ascontiguousarray(image[r0:r1, c0:c1])


def _scores_around(run: CleaningRun, index: int) -> str:
    """'before -> after' of repetition ``index`` (0-based), segmented and true, with units."""
    reps = run.repetitions
    rep = reps[index]
    if run.task == "marker":
        before = (100.0, 100.0) if index == 0 else (reps[index - 1].m1_segmented, reps[index - 1].m1_true)
        return (
            f"m1 segmented {before[0]:.1f} -> {rep.m1_segmented:.1f} %, "
            f"truth {before[1]:.2f} -> {rep.m1_true:.2f} %"
        )
    if index == 0:
        before = (run.initial_m2_segmented, run.initial_m2_true)
    else:
        before = (reps[index - 1].m2_segmented, reps[index - 1].m2_true)
    return (
        f"m2 segmented {before[0]:.3f} -> {rep.m2_segmented:.3f} m, "
        f"truth {before[1]:.3f} -> {rep.m2_true:.3f} m"
    )


def plot_repetition(run: CleaningRun, index: int, path: Path) -> Path:
    """Write repetition ``index`` (0-based) as a PNG: the virtual image before it, cut to
    the table, alone and with the planned (blue) and executed (green) paths, titled with the
    scores before and after it."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    rep = run.repetitions[index]
    seen = table_crop(np.repeat(np.repeat(rep.virtual_image, 2, axis=0), 2, axis=1), run.scene)
    paths = table_crop(path_overlay(rep), run.scene)
    fig, axes = plt.subplots(1, 2, figsize=(8.4, 4.2), dpi=110)
    axes[0].imshow(seen)
    axes[0].set_title("the virtual view before this repetition", fontsize=9)
    axes[1].imshow(paths)
    axes[1].set_title("planned and executed sponge paths", fontsize=9)
    for ax in axes:
        ax.set_axis_off()
    axes[1].legend(
        handles=legend_lines(((PLANNED_RGB8, "planned"), (EXECUTED_RGB8, "executed"))),
        loc="lower right",
        fontsize=8,
    )
    how = "an earlier path again (the table looked clean)" if rep.repeated else "planned on this view"
    fig.suptitle(
        f"{run.task}, {run.scene.arm} arm, h_t = {run.scene.table.height:g} m, repetition {rep.number}: "
        f"{how}\n{_scores_around(run, index)}",
        fontsize=9,
    )
    fig.tight_layout()
    return write_figure_atomic(fig, path)


def write_outputs(run: CleaningRun, out: str | Path) -> list[Path]:
    """Write a run's figures into ``out``: ``rep_<r>.png`` (:func:`plot_repetition`) and
    ``metrics.png`` (:func:`plot_metrics`).

    Returns:
        The files written.
    """
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    written = [
        plot_repetition(run, k, folder / f"rep_{rep.number}.png") for k, rep in enumerate(run.repetitions)
    ]
    written.append(plot_metrics(run, folder / "metrics.png"))
    return written


# --------------------------------------------------------------------------- command line


def load_gmm_planner(path: str | Path | None) -> Planner[Any]:
    """The GMM planner of ``path``, or of :data:`DEFAULT_GMM_CHECKPOINT` when None.

    Raises:
        CheckpointError: missing (the message says how to make one), corrupt, or a Deep-DMP planner.
    """
    return load_planner_of_kind(path, "gmm", DEFAULT_GMM_CHECKPOINT)


def add_clean_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of ``tableclean clean`` to ``parser``."""
    parser.add_argument("--scene", help="iCub table scene JSON (default: a seeded random scene)")
    parser.add_argument("--reps", type=int, default=5, help="cleaning repetitions (default 5, as paper 1)")
    parser.add_argument("--arm", help="right or left (default: the scene's arm; right for a random scene)")
    parser.add_argument("--robot", default="icub", help="the robot (icub, the robot of paper 1)")
    parser.add_argument(
        "--checkpoint",
        help=f"GMM planner checkpoint of `tableclean train` (default {DEFAULT_GMM_CHECKPOINT})",
    )
    parser.add_argument(
        "--calibration", help="G calibration JSON of `tableclean calibrate` (default: calibrate first)"
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the random scene (default 0)")
    parser.add_argument(
        "--task", choices=CLEAN_TASKS, help="dirt of the random scene (default marker; not with --scene)"
    )
    parser.add_argument(
        "--table-height", type=float, help="h_t of the random scene [m] (default -0.10; not with --scene)"
    )
    parser.add_argument("--out", help="folder for the figures, the results JSON and the calibration")
    parser.add_argument("--json", action="store_true", help="print machine-readable JSON")
    add_replan_argument(parser)
    add_viewer_arguments(parser)


def add_replan_argument(parser: argparse.ArgumentParser) -> None:
    """Add ``--replan-when-clean`` (``CleanConfig.repeat_when_clean`` off) to ``parser``."""
    parser.add_argument(
        "--replan-when-clean",
        action="store_true",
        help="ask the planner even when the table looks clean (default: a table the segmentation "
        "sees as clean is wiped again along the paths planned so far, in turn, where the faint ink "
        "they left lies)",
    )


def add_viewer_arguments(parser: argparse.ArgumentParser) -> None:
    """``--view`` (live Meshcat on 127.0.0.1), ``--html FILE`` (a replay) and ``--port``."""
    parser.add_argument(
        "--view", action="store_true", help="show the run live in Meshcat (the URL is printed on stderr)"
    )
    parser.add_argument("--html", help="write a self-contained Meshcat replay HTML here")
    parser.add_argument(
        "--port", type=int, default=7000, help="first port the live viewer tries (default 7000)"
    )


def _format_repetition(rep: Repetition, task: str) -> str:
    if task == "marker":
        metric = (
            f"m1 {rep.m1_segmented:5.1f} % segmented, {rep.m1_true:5.1f} % true "
            f"({rep.m1_visible:5.1f} % visible ink)"
        )
    else:
        metric = (
            f"m2 {rep.m2_segmented:.3f} m segmented, {rep.m2_true:.3f} m true ({rep.lentils_fallen} fell off)"
        )
    force = (
        "no contact"
        if not math.isfinite(rep.force_min)
        else f"force {rep.force_min:4.1f}-{rep.force_max:4.1f} N ({100 * rep.in_contact:.0f} % in contact)"
    )
    clipped = f", {rep.n_clipped} points clipped into reach" if rep.n_clipped else ""
    repeated = ", an earlier path again (the table looked clean)" if rep.repeated else ""
    return (
        f"rep {rep.number}: {metric} | {force} | tracking error {1e3 * rep.tracking_error_mean:.2f} mm mean, "
        f"{1e3 * rep.tracking_error_max:.2f} mm max | {rep.seconds:.2f} s{clipped}{repeated}"
    )


def run_clean(args: argparse.Namespace) -> int:
    """Run ``tableclean clean`` from parsed options; prints one line per repetition. Returns 0."""
    if args.reps < 1:
        raise TrajectoryInputError(f"--reps must be >= 1; got {args.reps}")
    if args.out:
        check_output_folder(args.out)
    if args.html:
        check_output_file(args.html, "--html")
    if args.view:
        from tableclean.viewer import check_port

        check_port(args.port)  # before the calibration writes anything
    if args.scene:
        given = [
            option
            for option, value in (("--task", args.task), ("--table-height", args.table_height))
            if value is not None
        ]
        if given:
            raise SceneError(
                " and ".join(given),
                "only sets the random scene; the scene file has its own task and table. "
                "Drop it or drop --scene",
            )
        scene = load_table_scene(args.scene)
        source = args.scene
    else:
        task = args.task or "marker"
        height = -0.10 if args.table_height is None else args.table_height
        scene = random_table_scene(args.seed, task, args.arm or "right", height)
        source = f"random {task} scene, seed {args.seed}"
    if args.robot not in CLEAN_ROBOTS:
        raise UnknownRobotError(
            f"`clean` runs paper 1 on the iCub; got --robot {args.robot!r}. "
            f"Available: {', '.join(CLEAN_ROBOTS)}"
        )
    check_table_height(scene.table.height)
    planner = load_gmm_planner(args.checkpoint)
    config = CleanConfig(repetitions=args.reps, repeat_when_clean=not args.replan_when_clean)
    eye = config.eye_for(scene.arm)
    calibration = load_calibration(args.calibration, scene, eye) if args.calibration else None
    pipeline = CleaningPipeline(scene, planner, calibration, config, robot=args.robot, arm=args.arm)
    calibration_source = args.calibration or "computed from the simulated marked table"
    outputs: list[str] = []
    if args.out and not args.calibration:
        saved = pipeline.calibration.save(Path(args.out) / f"calibration_{scene.arm}.json")
        outputs.append(str(saved))
    if not args.json:
        cal = pipeline.calibration
        print(
            f"{source}: {pipeline.task}, {scene.arm} arm, table at h_t = {scene.table.height:+.3f} m; "
            f"G {calibration_source} (marker error {cal.mean_error_before:.1f} px -> "
            f"{cal.mean_error_after:.1f} px)"
        )

    def show(rep: Repetition) -> None:
        if not args.json:
            print(_format_repetition(rep, pipeline.task), flush=True)

    if args.view or args.html:
        from tableclean.viewer import replay_cleaning

        run, replay = replay_cleaning(
            pipeline,
            html=args.html,
            live=args.view,
            port=args.port,
            calibration_source=calibration_source,
            on_repetition=show,
        )
        if args.html:
            outputs.append(str(args.html))
        replay.viewer.hold()  # waits for Enter on a terminal only; headless runs go on
        replay.viewer.close()
    else:
        run = pipeline.run(calibration_source, on_repetition=show)
    reps = run.repetitions
    report: dict[str, Any] = {
        "scene": source,
        "task": run.task,
        "robot": args.robot,
        "arm": scene.arm,
        "table_height_m": scene.table.height,
        "checkpoint": str(args.checkpoint or DEFAULT_GMM_CHECKPOINT),
        "calibration": calibration_source,
        "marker_error_px": [
            round(run.calibration.mean_error_before, 3),
            round(run.calibration.mean_error_after, 3),
        ],
        "initial_m2_true_m": None
        if not math.isfinite(run.initial_m2_true)
        else round(run.initial_m2_true, 4),
        "repeat_when_clean": config.repeat_when_clean,
        "repetitions": [rep.summary() for rep in run.repetitions],
        "mean_seconds_per_repetition": round(float(np.mean([r.seconds for r in reps])), 3),
        "outputs": outputs,
    }
    if args.out:
        outputs.extend(str(p) for p in write_outputs(run, args.out))
        results = Path(args.out) / "clean.json"
        outputs.append(str(results))
        write_text_atomic(results, json.dumps(report, indent=2) + "\n")
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    print(f"mean {report['mean_seconds_per_repetition']:.2f} s per repetition")
    for path in outputs:
        print(f"wrote {path}")
    return 0
