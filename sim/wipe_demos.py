"""iCub wiping demonstrations as paper 1 recorded them, and the data-set generator of ``tableclean generate``.

One demonstration (:meth:`WipeDemoMaker.record`), for data-set seed S and index i:

1. a random scene (:func:`~tableclean.sim.scene_generators.random_marker_scene` or
   :func:`~tableclean.sim.scene_generators.random_lentil_scene`) with the robot's
   kinematic errors, at the recording table height (paper 1: h_t = -0.01 m);
2. the robot camera image at the start posture (the neutral posture with the torso
   leant and turned a little at random): :meth:`SceneRenderer.robot_image` with the
   encoder reading, so through the TRUE kinematics and lens;
3. the virtual image: :class:`~tableclean.vision.VirtualCamera` warps it with H(q)
   of the MODEL and the data set's G (paper 1 eqs. 1-4);
4. the teacher's path (:func:`~tableclean.sim.wipe_teacher.demonstrate`), where the
   person guides the real hand: resampled to the recording rate, it is tracked
   (:class:`~tableclean.control.TrajectoryTracker`) from the true start posture, so
   the tracker's joints are the TRUE joint values and its tool path the true sponge
   path with its contact force (what the cleaning physics takes);
5. what the robot records: the encoders, q_encoder = q_true - offsets, over the whole
   motion, and the MODEL's forward kinematics of the encoders over the wipe (the
   contact part), resampled uniformly in time to 200 points (paper 1 resizes to 200).

Follow-up demos (``followup_fraction`` > 0): the robot cleans its table in
repetitions, and from the second one on it looks at a table an earlier pass has
partly cleaned. Demonstrations on fresh dirt only never show that, and a planner
trained on them repeats one path over the remnants. So a fraction of the demos
starts from a table an earlier, imperfect pass has wiped: the teacher's own path
moved by a random offset (``followup_offset``, a planner's error), applied to the
cleaning physics at :data:`EARLIER_PASS_FORCE`. The image shows that state, and the
teacher demonstrates on the dirt that is left: the ink the segmenter can still see
(:data:`VISIBLE_INK`), or the lentils still on the table. The stored scene is the
one the teacher saw (the remnant ink as one stroke of its cells, or the moved
lentils). When too little is left the demo is a fresh one. This is noise injection
in the demonstrator's loop (DART, Laskey et al. 2017) with the simulator as the
table.

With a follow-up planner (``followup_planner``, a trained planner given to
:func:`generate_wipe_dataset`), the earlier passes are that planner's own paths for
the image of the table it would see, with no offset: the teacher labels the tables
the learner leaves, its own mistakes and all (DAgger, Ross et al. 2011, one
iteration). A planner trained on the teacher's passes alone meets tables in its
closed loop that no demo showed.

Because G is fitted to marker positions the hand measured through the same model
forward kinematics (``tableclean calibrate``), the stain in the virtual image lies
under the recorded trajectory, kinematic errors and all. G is computed once per
data set (arm, table height, errors) by :func:`dataset_calibration`, from the
simulated marked table, and reused for every demo.

Everything random in demo i draws from ``numpy.random.default_rng(demo_seed(S, i))``,
so a demo depends on (S, i) and the settings only: the same for any number of
worker processes, and the same when a run resumes.

:func:`generate_wipe_dataset` is the batch driver: worker processes (``spawn``,
each with its own robot, tracker and renderers), a tqdm progress bar, batches
appended atomically with :class:`~tableclean.learning.demo_dataset.DatasetWriter`,
and resumption from :meth:`DatasetWriter.existing_count` when re-run on the same
file with the same settings and seed.
"""

from __future__ import annotations

import copy
import math
import multiprocessing
import pickle
import signal
import sys
import tempfile
import threading
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, NamedTuple, Protocol

import numpy as np
from numpy.typing import NDArray
from tqdm import tqdm

from tableclean.control.trajectory_tracker import TrackedTrajectory, TrajectoryTracker
from tableclean.errors import GenerationError, TableCleanError
from tableclean.learning.demo_dataset import (
    TRAJECTORY_POINTS,
    WIPE_TASKS,
    DatasetWriter,
    DemoSplit,
    SplitConfig,
    WipeDemo,
)
from tableclean.robots.icub import ICUB_TABLE_HEIGHTS, ICubArmModel, check_arm
from tableclean.sim.calibration_world import CalibrationWorld
from tableclean.sim.cleaning_physics import SpongePath, TableWorld
from tableclean.sim.kinematic_errors import KinematicErrors, TrueKinematics
from tableclean.sim.scene import LentilSet, MarkerStroke, RobotErrors, TableScene, scene_to_json
from tableclean.sim.scene_generators import random_lentil_scene, random_marker_scene
from tableclean.sim.scene_rendering import SceneRenderer, SceneRenderSettings, table_mask_virtual
from tableclean.sim.wipe_teacher import TeacherConfig, TeacherPath, demonstrate
from tableclean.vision.table_calibration import TableCalibration
from tableclean.vision.virtual_camera import VirtualCamera

FloatArray = NDArray[np.float64]


class FollowupPlanner(Protocol):
    """A planner that makes the earlier passes of follow-up demos (DAgger's learner)."""

    def plan_path(self, image: NDArray[np.uint8], task: str) -> FloatArray:
        """The (200, 2) hand path (x, y) [m] for a (240, 320, 3) virtual image of the data set's arm,
        told the demo's task (``"wipe-marker"`` or ``"wipe-lentils"``), as the closed loop is."""
        ...


#: Name and version of this generator, stored in every data set's settings.
GENERATOR = "tableclean.sim.wipe_demos"
#: 2: follow-up demos (``followup_fraction``, ``followup_offset``) and table-only images
#: (``table_only``); with neither a set holds the same demos as version 1. 3: the table's near
#: edge at the reach band's (x -0.20 m), and lentil drags that stop before the lentils fall off.
#: 4: lentil drags leave the lentils already in corner o, sweep the swath that holds most of the
#: rest, and stop when the lentils ahead of the sponge's middle half reach the table's margin.
GENERATOR_VERSION = 4
#: What ``task`` may be: one of paper 1's two tasks, or ``"wipe"`` for both (even indices
#: marker, odd indices lentils, so any prefix of a set is balanced).
TASK_CHOICES = (*WIPE_TASKS, "wipe")
#: Paper 1 records its demonstrations on a table at h_t = -0.01 m.
RECORDING_HEIGHT = -0.01
#: Torso lean and turn at the start posture at ``start_spread`` = 1 [deg]: pitch from 0 to
#: this, roll and yaw within +- these. A person standing the robot up never leaves it exactly
#: upright; the camera moves with the torso, which H(q) must absorb.
START_TORSO_DEG = (4.0, 2.0, 4.0)
#: Normal force of the earlier pass of a follow-up demo [N]: the tracker's wiping force.
EARLIER_PASS_FORCE = 6.0
#: Ink a cell must keep for the teacher to see it: the colour segmenter misses ink under ~29 %.
VISIBLE_INK = 0.3
#: Fewest visible 2 x 2 mm ink blocks, or lentils on the table, for a follow-up demo.
FOLLOWUP_MIN_INK_BLOCKS = 10
FOLLOWUP_MIN_LENTILS = 10
#: Most earlier passes of a follow-up demo (``followup_passes``): paper 1's loop runs 5 repetitions.
MAX_EARLIER_PASSES = 4
#: The data-set seed and the demo index are mixed by numpy's SeedSequence into a 63-bit seed.
_SEED_BITS = 63


@dataclass(frozen=True)
class WipeDemoSettings:
    """How a wipe data set is generated; stored in the file, and equal settings are needed to resume.

    Attributes:
        task: ``"wipe-marker"``, ``"wipe-lentils"`` or ``"wipe"`` (both, alternating).
        arm: ``"right"`` or ``"left"``; the scenes of the left arm are mirrored.
        table_height: recording table height h_t [m]; paper 1 records at -0.01 m.
        eye: the camera of the images.
        recording_rate: encoder sampling rate of the recording [Hz]; 50 Hz, above what a
            200-point, few-second wipe needs.
        start_spread: scale of the random torso lean at the start posture (:data:`START_TORSO_DEG`);
            0 starts every demo at the neutral posture.
        kinematic_errors: give the robot the default kinematic errors
            (:meth:`KinematicErrors.default_for` the arm), corrected by G; False for a perfect robot.
        calibration_views: simulated views of the marked table G is fitted on.
        calibration_seed: seed of the marked table's grain and of those views.
        teacher: the teacher's style and variability.
        followup_fraction: share of the demos that are follow-ups (see the module docstring);
            0, the default, gives fresh tables only, as paper 1 recorded.
        followup_offset: standard deviation of the earlier pass's offset, per axis [m].
        followup_passes: most earlier passes before a follow-up demo; each follow-up draws
            1 to this many, so the images show the tables of later repetitions too (1, the
            default, gives the same demos as before this setting).
        followup_planner: what names the planner that makes the earlier passes (the
            SHA-256 of its weights), given to :func:`generate_wipe_dataset` as a
            :class:`FollowupPlanner`; None, the default, moves the teacher's path instead.
        table_only: store the virtual images as a table-only planner sees them
            (``CleanConfig.table_only``): the pixels whose centre is off the table black. The
            raw camera images are stored whole.
    """

    task: str = "wipe"
    arm: str = "right"
    table_height: float = RECORDING_HEIGHT
    eye: str = "right"
    recording_rate: float = 50.0
    start_spread: float = 1.0
    kinematic_errors: bool = True
    calibration_views: int = 3
    calibration_seed: int = 0
    teacher: TeacherConfig = field(default_factory=TeacherConfig)
    followup_fraction: float = 0.0
    followup_offset: float = 0.03
    followup_passes: int = 1
    followup_planner: str | None = None
    table_only: bool = False

    def __post_init__(self) -> None:
        if self.task not in TASK_CHOICES:
            raise GenerationError(f"task must be one of {', '.join(TASK_CHOICES)}; got {self.task!r}")
        check_arm(self.arm)
        check_arm(self.eye)
        lo, hi = min(ICUB_TABLE_HEIGHTS) - 0.02, max(ICUB_TABLE_HEIGHTS) + 0.02
        if not (math.isfinite(self.table_height) and lo <= self.table_height <= hi):
            raise GenerationError(
                f"table_height must be in [{lo:.2f}, {hi:.2f}] m, where the iCub reaches; "
                f"got {self.table_height!r}"
            )
        if not (math.isfinite(self.recording_rate) and 10.0 <= self.recording_rate <= 1000.0):
            raise GenerationError(f"recording_rate must be in [10, 1000] Hz; got {self.recording_rate!r}")
        if not (math.isfinite(self.start_spread) and 0.0 <= self.start_spread <= 3.0):
            raise GenerationError(f"start_spread must be in [0, 3]; got {self.start_spread!r}")
        if not 1 <= self.calibration_views <= 20 or self.calibration_seed < 0:
            raise GenerationError(
                f"calibration_views must be in [1, 20] and calibration_seed >= 0; got "
                f"{self.calibration_views}, {self.calibration_seed}"
            )
        if not (math.isfinite(self.followup_fraction) and 0.0 <= self.followup_fraction <= 1.0):
            raise GenerationError(f"followup_fraction must be in [0, 1]; got {self.followup_fraction!r}")
        if not (math.isfinite(self.followup_offset) and 0.0 <= self.followup_offset <= 0.1):
            raise GenerationError(f"followup_offset must be in [0, 0.1] m; got {self.followup_offset!r}")
        if not (isinstance(self.followup_passes, int) and 1 <= self.followup_passes <= MAX_EARLIER_PASSES):
            raise GenerationError(
                f"followup_passes must be an integer in [1, {MAX_EARLIER_PASSES}]; "
                f"got {self.followup_passes!r}"
            )
        if self.followup_planner is not None and not (
            isinstance(self.followup_planner, str) and self.followup_planner.strip()
        ):
            raise GenerationError(
                "followup_planner must name the planner (the checksum of its weights); "
                f"got {self.followup_planner!r}"
            )
        if not isinstance(self.teacher, TeacherConfig):
            raise GenerationError(f"teacher must be a TeacherConfig; got {type(self.teacher).__name__}")

    def errors(self) -> KinematicErrors:
        """The robot's kinematic errors over the data set."""
        return KinematicErrors.default_for(self.arm) if self.kinematic_errors else KinematicErrors.none()

    def to_dict(self) -> dict[str, Any]:
        """The settings as JSON values, with the generator's name and version and the errors used."""
        values = asdict(self)
        values["teacher"] = {k: list(v) if isinstance(v, tuple) else v for k, v in values["teacher"].items()}
        # Settings at their defaults from before they existed are left out, so older sets resume.
        if values["followup_planner"] is None:
            del values["followup_planner"]
        if values["teacher"]["lentil_shortfall"] == TeacherConfig().lentil_shortfall:
            del values["teacher"]["lentil_shortfall"]
        if not values["teacher"]["fixed_axis_sign"]:
            del values["teacher"]["fixed_axis_sign"]
        if not values["teacher"]["gathered_to_corner"]:  # the teacher before the setting existed
            del values["teacher"]["gathered_to_corner"]
        return {
            "generator": GENERATOR,
            "generator_version": GENERATOR_VERSION,
            **values,
            "robot_errors": self.errors().to_dict(),
        }


class DemoRecord(NamedTuple):
    """One demonstration and what made it.

    Attributes:
        demo: what the data set stores.
        scene: the scene the teacher demonstrated on: as generated, or for a follow-up demo
            what the earlier pass left.
        teacher: the teacher's path, before the robot executed it.
        tracked: the executed motion on the TRUE robot: true joint values, the true sponge path
            and its contact force (feed ``SpongePath.from_tracked(tracked)`` to the physics).
        q_start: (n,) encoder reading at the start posture, where the image was taken [rad].
    """

    demo: WipeDemo
    scene: TableScene
    teacher: TeacherPath
    tracked: TrackedTrajectory
    q_start: FloatArray


def demo_seed(dataset_seed: int, index: int) -> int:
    """The seed of demo ``index`` of a data set: SeedSequence((dataset_seed, index)), 63 bits."""
    if dataset_seed < 0 or index < 0:
        raise GenerationError(f"seeds and indices must be >= 0; got seed {dataset_seed}, index {index}")
    state = np.random.SeedSequence((int(dataset_seed), int(index))).generate_state(2, np.uint32)
    return int((int(state[0]) << 32 | int(state[1])) >> (64 - _SEED_BITS))


def demo_task(settings: WipeDemoSettings, index: int) -> str:
    """The task of demo ``index``: the settings' task; under ``wipe``, marker if even, lentils if odd."""
    if settings.task != "wipe":
        return settings.task
    return WIPE_TASKS[index % 2]


def robot_errors_of(errors: KinematicErrors) -> RobotErrors:
    """The scene description of the simulator's kinematic errors (inverse of ``scene_kinematic_errors``)."""
    return RobotErrors(
        dict(errors.joint_offsets),
        fx_scale=1.0 + errors.fx_error,
        fy_scale=1.0 + errors.fy_error,
        cx_shift=errors.cx_error,
        cy_shift=errors.cy_error,
    )


def dataset_calibration(settings: WipeDemoSettings, robot: ICubArmModel | None = None) -> TableCalibration:
    """G for a data set, as ``tableclean calibrate`` computes it, from the simulated marked table.

    The hand measures the markers through the model's forward kinematics; G is fitted on
    ``calibration_views`` images (the neutral posture and torso-moved ones) by
    :func:`~tableclean.vision.calibrate_table`.

    Args:
        settings: arm, eye, table height, errors, views and seed.
        robot: the arm model; built if not given.
    """
    model = robot if robot is not None else ICubArmModel(settings.arm)
    world = CalibrationWorld(
        model,
        settings.table_height,
        errors=settings.errors(),
        camera=SceneRenderSettings().camera,
        eye=settings.eye,
        seed=settings.calibration_seed,
    )
    return world.calibrate(settings.calibration_views, seed=settings.calibration_seed)


def resample_in_time(values: FloatArray, count: int = TRAJECTORY_POINTS) -> FloatArray:
    """Samples (M, d) uniform in time resampled to ``count`` instants uniform over the same span.

    Linear interpolation; the first and last samples are kept exactly.
    """
    m = len(values)
    if m < 2:
        raise GenerationError(f"cannot resample {m} sample(s) to {count}; a recording needs at least 2")
    source = np.linspace(0.0, 1.0, m)
    target = np.linspace(0.0, 1.0, count)
    return np.column_stack([np.interp(target, source, values[:, j]) for j in range(values.shape[1])])


class WipeDemoMaker:
    """Makes the demonstrations of one data set; one per process, reused for every demo.

    Args:
        settings: the data set's settings.
        G: (3, 3) the data set's eq. 4 correction (:func:`dataset_calibration`).
        robot: the arm model; built if not given.
        planner: the planner of the earlier passes; needed when, and only when, the settings
            name one (``followup_planner``).

    Raises:
        GenerationError: a planner without ``followup_planner`` in the settings, or the reverse.
    """

    def __init__(
        self,
        settings: WipeDemoSettings,
        G: FloatArray,
        robot: ICubArmModel | None = None,
        planner: FollowupPlanner | None = None,
    ) -> None:
        check_followup_planner(settings, planner)
        self.settings = settings
        self.planner = planner
        self.robot = robot if robot is not None else ICubArmModel(settings.arm)
        self.errors = settings.errors()
        self.truth = TrueKinematics(self.robot, self.errors)
        self.tracker = TrajectoryTracker(self.robot)
        self.render_settings = SceneRenderSettings()
        self.virtual = VirtualCamera(
            self.robot,
            self.render_settings.camera,
            settings.table_height,
            eye=settings.eye,
            G=G,
            cache_size=2,
        )

    def scene(self, index: int, rng: np.random.Generator) -> TableScene:
        """The scene of demo ``index``, drawn from ``rng``."""
        s = self.settings
        make = random_marker_scene if demo_task(s, index) == "wipe-marker" else random_lentil_scene
        return make(rng, s.arm, s.table_height, robot_errors_of(self.errors))

    def start_posture(self, rng: np.random.Generator) -> FloatArray:
        """(n,) encoder reading at the start: neutral, the torso leant and turned at random [rad]."""
        q = self.robot.neutral()
        pitch, roll, yaw = (self.settings.start_spread * v for v in START_TORSO_DEG)
        q[:3] = np.deg2rad([rng.uniform(0.0, pitch), rng.uniform(-roll, roll), rng.uniform(-yaw, yaw)])
        return np.asarray(np.clip(q, self.robot.limits.lower, self.robot.limits.upper))

    def record(self, index: int, dataset_seed: int) -> DemoRecord:
        """Make demo ``index`` of the data set of seed ``dataset_seed`` (see the module docstring).

        Raises:
            GenerationError: the teacher's path could not be tracked or rendered (names the demo).
        """
        seed = demo_seed(dataset_seed, index)
        rng = np.random.default_rng(seed)
        s = self.settings
        try:
            drawn = self.scene(index, rng)
            q_start = self.start_posture(rng)
            renderer = SceneRenderer(drawn, model=self.robot, settings=self.render_settings)
            followup = None
            if s.followup_fraction > 0.0 and rng.uniform() < s.followup_fraction:
                followup = self.earlier_pass(drawn, rng, renderer, q_start, demo_task(s, index))
            world, scene = followup if followup is not None else (None, drawn)
            raw, virtual = self.images(renderer, q_start, world, rng)
            teacher = demonstrate(scene, rng, s.teacher)
            n = max(2, round(teacher.duration * s.recording_rate) + 1)
            path = resample_in_time(teacher.points, n)
            tracked = self.tracker.track(
                path,
                s.table_height,
                dt=teacher.duration / (n - 1),
                q_start=self.truth.true_q(q_start),
                stop=False,  # the demonstration, recorded as the shipped sets were made
            )
        except TableCleanError as exc:
            raise GenerationError(f"demo {index} (seed {seed}) failed: {exc}") from exc
        q_encoder = tracked.q - self.truth.offsets
        wipe = q_encoder[tracked.wipe]
        hand = np.array([self.robot.tool_pose(q)[:2, 3] for q in wipe])
        demo = WipeDemo(
            virtual_image=virtual,
            trajectory=resample_in_time(hand),
            joints=q_encoder,
            joint_names=self.robot.joint_names,
            raw_image=raw,
            scene_json=scene_to_json(scene),
            task=demo_task(s, index),
            arm=s.arm,
            seed=seed,
        )
        return DemoRecord(demo, scene, teacher, tracked, q_start)

    def images(
        self,
        renderer: SceneRenderer,
        q_start: FloatArray,
        world: TableWorld | None,
        rng: np.random.Generator,
    ) -> tuple[NDArray[np.uint8], NDArray[np.uint8]]:
        """The robot camera image of the table (``world``, or the scene when None) and its virtual image."""
        s = self.settings
        raw = renderer.robot_image(q_start, world, eye=s.eye, rng=rng)
        virtual = self.virtual.warp(raw, q_start)
        if s.table_only:
            on_table = table_mask_virtual(renderer.scene.table, inset_px=0.0)
            virtual = np.where(on_table[:, :, None], virtual, np.uint8(0))
        return raw, virtual

    def earlier_pass(
        self,
        scene: TableScene,
        rng: np.random.Generator,
        renderer: SceneRenderer | None = None,
        q_start: FloatArray | None = None,
        task: str | None = None,
    ) -> tuple[TableWorld, TableScene] | None:
        """The table after imperfect earlier passes, and the scene of what they left.

        Each pass is the teacher's path for the dirt left (:func:`remaining_dirt`) moved by
        a normal offset of ``followup_offset`` per axis, or with a follow-up planner that
        planner's path for the virtual image of the table now (seen from ``q_start``
        through ``renderer``), told ``task``; it is wiped at :data:`EARLIER_PASS_FORCE`.
        There is one pass, or with ``followup_passes`` = n > 1 a number drawn from 1 to n;
        the passes stop early when one leaves too little.

        Returns:
            (the cleaning world after the passes, the scene of the dirt left), or None when
            the first pass leaves fewer than :data:`FOLLOWUP_MIN_INK_BLOCKS` blocks of
            visible ink or :data:`FOLLOWUP_MIN_LENTILS` lentils.
        """
        passes = self.settings.followup_passes
        count = 1 if passes == 1 else int(rng.integers(1, passes + 1))
        world = TableWorld.from_scene(scene)
        seen: tuple[TableWorld, TableScene] | None = None
        dirt = scene
        for _ in range(count):
            if self.planner is not None:
                if renderer is None or q_start is None or task is None:
                    raise GenerationError(
                        "a follow-up planner's pass needs the renderer, the start posture and the task"
                    )
                _, virtual = self.images(renderer, q_start, world, rng)
                path = np.asarray(self.planner.plan_path(virtual, task), dtype=float)
            else:
                path = demonstrate(dirt, rng, self.settings.teacher).points
                path = path + rng.normal(0.0, self.settings.followup_offset, 2)
            after = copy.deepcopy(world)
            after.wipe(SpongePath(path, np.full(len(path), EARLIER_PASS_FORCE)))
            left = remaining_dirt(after)
            if left is None:
                break
            world, dirt = after, left
            seen = (after, left)
        return seen

    def make(self, index: int, dataset_seed: int) -> WipeDemo:
        """The stored demo of :meth:`record`."""
        return self.record(index, dataset_seed).demo


def check_followup_planner(settings: WipeDemoSettings, planner: FollowupPlanner | None) -> None:
    """Refuse a follow-up planner the settings do not name, or named settings without one.

    Raises:
        GenerationError: the two disagree.
    """
    if planner is not None and settings.followup_planner is None:
        raise GenerationError(
            "a follow-up planner was given but the settings do not name it; set "
            "WipeDemoSettings.followup_planner to the checksum of its weights, so the set records it"
        )
    if planner is None and settings.followup_planner is not None:
        raise GenerationError(
            f"the settings name the follow-up planner {settings.followup_planner!r}, but none was given; "
            "pass the planner (tableclean generate --followup-planner CHECKPOINT)"
        )
    if planner is not None and not callable(getattr(planner, "plan_path", None)):
        raise GenerationError(
            f"the follow-up planner needs a plan_path(image, task) method; got {type(planner).__name__}"
        )


def remaining_dirt(world: TableWorld) -> TableScene | None:
    """The scene of the dirt a cleaning world has left, as a teacher sees it.

    Marker: one stroke through the centres of the 2 x 2 mm blocks whose ink is at least
    :data:`VISIBLE_INK` (the teacher covers the stroke's points; it does not follow its
    line), one block wide, in the colour of the first stroke. Lentils: the sets still on
    the table.

    Returns:
        The scene, or None with fewer than :data:`FOLLOWUP_MIN_INK_BLOCKS` visible blocks or
        :data:`FOLLOWUP_MIN_LENTILS` lentils left.
    """
    scene = world.scene()
    if scene.lentil_sets:
        sets = scene.lentil_sets
        return scene if sum(len(s.centers) for s in sets) >= FOLLOWUP_MIN_LENTILS else None
    grid = world.ink
    h, w = (n - n % 2 for n in grid.ink.shape)
    blocks = grid.ink[:h, :w].reshape(h // 2, 2, w // 2, 2).max(axis=(1, 3))
    rows, cols = np.nonzero(blocks >= VISIBLE_INK)
    if len(rows) < FOLLOWUP_MIN_INK_BLOCKS:
        return None
    size = 2 * grid.resolution
    points = np.column_stack([grid.origin[0] + (rows + 0.5) * size, grid.origin[1] + (cols + 0.5) * size])
    stroke = MarkerStroke(tuple(map(tuple, points.tolist())), size, scene.strokes[0].color)
    dirt: tuple[MarkerStroke | LentilSet, ...] = (stroke,)
    return replace(scene, dirt=dirt)


class GenerationReport(NamedTuple):
    """What a generation run did.

    Attributes:
        path: the data-set file.
        num_demos: demos in the file now.
        resumed_from: demos the file already held when the run started.
        seconds: wall time of the run [s].
        demo_seconds: wall time per demo made in this run [s], NaN if none was made.
        split: the train/test split written.
    """

    path: Path
    num_demos: int
    resumed_from: int
    seconds: float
    demo_seconds: float
    split: DemoSplit


# --------------------------------------------------------------------------- worker processes

_MAKER: WipeDemoMaker | None = None


def _worker_init(settings: WipeDemoSettings, G: FloatArray, planner_file: str | None) -> None:
    """Pool initializer: one maker (robot, tracker, camera) per worker; Ctrl-C is the parent's.

    The follow-up planner comes pickled in a file (:func:`_demos`), not in the pool's arguments.
    """
    global _MAKER
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    planner = None
    if planner_file is not None:
        with open(planner_file, "rb") as handle:
            planner = pickle.load(handle)  # written by this run's parent process
    _MAKER = WipeDemoMaker(settings, G, planner=planner)


def _worker_make(job: tuple[int, int]) -> WipeDemo:
    if _MAKER is None:
        raise GenerationError("worker process used before its initializer ran")
    return _MAKER.make(*job)


def _demos(
    settings: WipeDemoSettings,
    G: FloatArray,
    indices: Sequence[int],
    seed: int,
    workers: int,
    planner: FollowupPlanner | None,
) -> Iterator[WipeDemo]:
    """Demos ``indices`` in order, made in this process (1 worker) or in a spawn pool."""
    if workers == 1 or len(indices) <= 1:
        maker = WipeDemoMaker(settings, G, planner=planner)
        for i in indices:
            yield maker.make(i, seed)
        return
    context = multiprocessing.get_context("spawn")
    with tempfile.TemporaryDirectory(prefix="tableclean-workers-") as folder:
        planner_file = None
        if planner is not None:
            planner_file = str(Path(folder) / "followup_planner.pickle")
            with open(planner_file, "wb") as handle:
                pickle.dump(planner, handle)
        initargs = (settings, G, planner_file)
        with _sigint_ignored_by_children():
            pool = context.Pool(min(workers, len(indices)), initializer=_worker_init, initargs=initargs)
        with pool:
            yield from pool.imap(_worker_make, [(i, seed) for i in indices], chunksize=1)


@contextmanager
def _sigint_ignored_by_children() -> Iterator[None]:
    """Start worker processes with SIGINT ignored: an ignored signal stays ignored across the
    spawn's exec, so a Ctrl-C while a worker still imports (before :func:`_worker_init`) does
    not print its traceback; the parent's handler is back once they are started.

    The parent ignores it too while the pool starts: the workers' fork and exec, milliseconds,
    as their arguments are small (a follow-up planner, megabytes, would fill the spawn pipe and
    keep the parent waiting on each worker's imports; :func:`_demos` sends it in a file).
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


@contextmanager
def _deferred_interrupt() -> Iterator[list[bool]]:
    """Turn Ctrl-C into a flag that the demo loop checks between demos.

    A KeyboardInterrupt raised at an arbitrary point can land in a garbage-collector
    callback, where Python prints and drops it; the loop raises it itself instead.
    Outside the main thread, or where SIGINT is ignored (a background job), nothing changes.
    """
    flag = [False]
    if threading.current_thread() is not threading.main_thread():
        yield flag
        return
    previous = signal.getsignal(signal.SIGINT)
    if previous is signal.SIG_IGN:
        yield flag
        return

    def request_stop(signum: int, frame: object) -> None:
        flag[0] = True

    signal.signal(signal.SIGINT, request_stop)
    try:
        yield flag
    finally:
        signal.signal(signal.SIGINT, previous)


def default_batch_size(count: int) -> int:
    """Demos per atomic batch: a tenth of the set (each batch copies the file), at least 8."""
    return max(8, math.ceil(count / 10))


def generate_wipe_dataset(
    path: str | Path,
    count: int,
    seed: int,
    settings: WipeDemoSettings | None = None,
    *,
    workers: int = 2,
    batch_size: int | None = None,
    progress: bool = True,
    followup_planner: FollowupPlanner | None = None,
) -> GenerationReport:
    """Generate (or resume) a wipe data set of ``count`` demos at ``path`` and write its 70/30 split.

    A file at ``path`` made with the same settings and seed is resumed from the demos it
    holds; the result is the file an uninterrupted run writes.

    Args:
        path: the HDF5 file (:mod:`tableclean.learning.demo_dataset` layout).
        count: demos wanted, >= 1.
        seed: the data-set seed, >= 0; also the split's seed.
        settings: how demos are made; default :class:`WipeDemoSettings`.
        workers: processes that make demos, >= 1; 1 works in this process.
        batch_size: demos per atomic batch; default :func:`default_batch_size`.
        progress: show a tqdm bar on stderr.
        followup_planner: the planner whose paths are the follow-ups' earlier passes, named
            by ``settings.followup_planner`` (it must be picklable for ``workers`` > 1).

    Returns:
        What was done, with the time per demo.

    Raises:
        GenerationError: bad counts, a file holding more than ``count`` demos, a failed demo, or
            a follow-up planner the settings do not name (or the reverse).
        DatasetError: the file holds a set of other settings or seed, or is locked or corrupt.
    """
    settings = settings if settings is not None else WipeDemoSettings()
    check_followup_planner(settings, followup_planner)
    for name, value, low in (("count", count, 1), ("workers", workers, 1), ("seed", seed, 0)):
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise GenerationError(f"{name} must be an integer >= {low}; got {value!r}")
    batch = default_batch_size(count) if batch_size is None else batch_size
    if isinstance(batch, bool) or not isinstance(batch, int) or batch < 1:
        raise GenerationError(f"batch_size must be an integer >= 1; got {batch!r}")
    start_time = time.perf_counter()
    out = Path(path)
    with DatasetWriter(out, WipeDemo, settings=settings.to_dict(), seed=seed) as writer:
        done = writer.existing_count()
        if done > count:
            raise GenerationError(
                f"{out} already holds {done} demos, more than the {count} asked for; pass --count {done} "
                "or more, or write to another path"
            )
        todo = list(range(done, count))
        made_since = time.perf_counter()
        if todo:
            G = dataset_calibration(settings).G
            bar = tqdm(
                total=count,
                initial=done,
                desc=f"{settings.task} demos",
                unit="demo",
                disable=not progress,
                file=sys.stderr,
            )
            made_since = time.perf_counter()
            pending: list[WipeDemo] = []
            with bar, _deferred_interrupt() as interrupted:
                for demo in _demos(settings, G, todo, seed, workers, followup_planner):
                    if interrupted[0]:
                        raise KeyboardInterrupt
                    pending.append(demo)
                    bar.update(1)
                    if len(pending) == batch:
                        writer.append_batch(pending)
                        pending = []
                writer.append_batch(pending)
        made = time.perf_counter() - made_since
        split = writer.finalise(SplitConfig(0.7, seed=seed))
        total = writer.existing_count()
    return GenerationReport(
        out,
        total,
        done,
        time.perf_counter() - start_time,
        made / len(todo) if todo else math.nan,
        split,
    )
