r"""Paper 2's evaluation (IV-C, Figs. 9-12) on the simulated KUKA: ``tableclean experiment paper2``.

Each condition runs ``trials`` seeded sweeps with the shipped Deep-DMP planner (the "ddmp"
rows) and, on the same scenes, with the scripted TP-DMP teacher that made its training data
(the "teacher" rows, paper 2 IV-A: it reads the fiducial marker's true position, as Alvar
does). Both run through the same KUKA tracker and pushing physics
(:class:`~tableclean.sweep_pipeline.SweepPipeline`); a sweep succeeds when the trash ends
inside the dustpan. The conditions:

========================  ===========================================================
``training``              starts in the training region (paper 2, Fig. 9)
``extrapolation``         starts in the band around it, outside it (Fig. 10)
``unseen_object``         a star, a shape no training set holds (Fig. 10), training region
``goal_change``           the dustpan moved 4-6 cm to one of :data:`GOAL_DUSTPANS`; the DMP
                          goal g follows (paper 2 eq. 2, Fig. 11)
``goal_change_far``       moved 10-11 cm along x (:data:`FAR_GOAL_DUSTPANS`): where the
                          unchanged forcing terms stop reaching the object (no target)
``tau_0.5``, ``tau_2``    the motion lasts 0.5 or 2 times the training duration (eq. 1)
``closed_loop``           the planner re-run on the current image during the motion, no
                          disturbance: the control for the two rows below
``hand_in_image``         closed loop; a hand moves through the image near the object
``hand_drag``             closed loop; the hand drags the object 3-6 cm during the approach
                          (paper 2, Fig. 12: "the sponge is pulled and pushed by a human hand")
========================  ===========================================================

The training-region conditions (all but ``extrapolation`` and ``unseen_object``) share their
scenes: trial i of each is the same scene, so a row differs from ``training`` by its
condition alone. Every object carries the fiducial marker, as in the shipped model's
training set (``models/ddmp.json``: ``with_marker``).

**Closed loop (what paper 2 did for Fig. 12).** Paper 2's server runs the CNN on the current
camera image with the clock signal it receives (IV-A, Fig. 7), so a moved object or a hand
in view reaches the forcing terms during the motion. Here the planner re-reads the image
every :attr:`ExperimentConfig.replan_every` samples (1.2 s at tau = 9.58 s): the scene is
rendered with the object where it is now (pushed by the brush so far and dragged by the
hand) and the hand drawn over it, and the forcing terms from that image drive the DMP from
the current sample on. The DMP integrates one state throughout: the motion is
:func:`~tableclean.learning.dmp.rollout` of the spliced forcing samples, which is causal, so
it equals integrating online. The world state seen at replanning uses the planned brush
poses (the tracked ones follow them to a few mm); the final outcome pushes with the
executed poses. The teacher in these rows re-reads the marker's true position instead.

The hand is a skin-coloured palm, four fingers and a forearm reaching in from the far side
of the table (+x), drawn into the 200 x 200 image as a flat patch (the planar renderer
draws the table plane only).

Success rates carry 95 % Wilson score intervals (:func:`wilson_interval`).
"""

from __future__ import annotations

import argparse
import hashlib
import itertools
import json
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from tableclean.errors import CheckpointError, ExperimentError
from tableclean.learning.ddmp_planner import DdmpPlanner
from tableclean.learning.dmp import DmpConfig, clock, rollout
from tableclean.learning.planner import Planner, PlanOptions
from tableclean.sim.cleaning_physics import BrushPath, sweep
from tableclean.sim.scene import SweepScene
from tableclean.sim.scene_generators import (
    SWEEP_START_BAND,
    SWEEP_TRAINING_REGION,
    SweepSettings,
    random_sweep_scene,
)
from tableclean.sim.sweep_rendering import project_table_points, render_sweep_image
from tableclean.sim.sweep_teacher import SweepTeacher, default_teacher, marker_centre
from tableclean.sweep_pipeline import (
    DEFAULT_DDMP_CHECKPOINT,
    SweepConfig,
    SweepPipeline,
    load_ddmp_planner,
)
from tableclean.vision.atomic_files import (
    check_output_folder,
    write_figure_atomic,
    write_text_atomic,
)

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
ImageU8 = NDArray[np.uint8]

#: The conditions in table order; see the module docstring.
CONDITIONS: tuple[str, ...] = (
    "training",
    "extrapolation",
    "unseen_object",
    "goal_change",
    "goal_change_far",
    "tau_0.5",
    "tau_2",
    "closed_loop",
    "hand_in_image",
    "hand_drag",
)
#: The conditions whose planner is re-run on the image during the motion.
CLOSED_LOOP_CONDITIONS = ("closed_loop", "hand_in_image", "hand_drag")
#: What each condition tests, for the table and the JSON.
DESCRIPTIONS: dict[str, str] = {
    "training": "objects inside the training region",
    "extrapolation": "objects outside the training region (start band around it)",
    "unseen_object": "a star, a shape no training motion holds (training region)",
    "goal_change": "dustpan moved 4-6 cm (goal g changed, paper 2 eq. 2)",
    "goal_change_far": "dustpan moved 10-11 cm along x (no target: beyond what the forcing terms carry)",
    "tau_0.5": "temporal scaling tau x0.5 (paper 2 eq. 1)",
    "tau_2": "temporal scaling tau x2",
    "closed_loop": "planner re-run on the current image during the motion, no disturbance",
    "hand_in_image": "closed loop; a hand moves through the image near the object",
    "hand_drag": "closed loop; the hand drags the object 3-6 cm during the approach (Fig. 12)",
}
#: The issue's success-rate targets [-]; the disturbance rows have none.
TARGETS: dict[str, float] = {
    "training": 0.95,
    "extrapolation": 0.80,
    "unseen_object": 0.80,
    "goal_change": 0.90,
    "tau_0.5": 0.90,
    "tau_2": 0.90,
}
#: Dustpan centres (x, y) [m] of ``goal_change``, trial i takes entry i mod 6: within the
#: KUKA's reach for the brush goal 3 cm before the pan's centre (x in [0.40, 0.70],
#: y <= 0.30), on the table, and 4-6 cm from the training pan at (0.55, 0.30).
GOAL_DUSTPANS: tuple[tuple[float, float], ...] = (
    (0.50, 0.30),
    (0.60, 0.30),
    (0.52, 0.26),
    (0.58, 0.26),
    (0.55, 0.25),
    (0.51, 0.325),
)
#: Dustpan centres of ``goal_change_far`` [m]: 10-11 cm from the training pan along x. The
#: DMP of paper 2 eq. 2 moves its path by about (g' - g)(1 - s(t)), 8 cm at the end of the
#: approach (s = 0.2), so the brush passes beside an object the training forcing terms aim at.
FAR_GOAL_DUSTPANS: tuple[tuple[float, float], ...] = ((0.45, 0.30), (0.65, 0.30), (0.45, 0.28), (0.65, 0.28))
#: Temporal scaling of the two tau conditions [-] (paper 2 eq. 1).
TAU_SCALES: dict[str, float] = {"tau_0.5": 0.5, "tau_2": 2.0}
#: Default trials per condition: the default run takes about 6 minutes on one core.
DEFAULT_TRIALS = 24
#: Trials per condition of ``--quick``.
QUICK_TRIALS = 2
#: Closed-loop replanning period [samples]; see :attr:`ExperimentConfig.replan_every`.
DEFAULT_REPLAN_EVERY = 60
#: Closed-loop replanning period of ``--quick`` [samples]: 2 images a motion.
QUICK_REPLAN_EVERY = 240
#: Largest trial count accepted.
MAX_TRIALS = 2000
#: The methods of every condition.
METHODS = ("ddmp", "teacher")
#: z of a two-sided 95 % interval.
Z_95 = 1.959963984540054
#: Skin colour of the hand patch (RGB); far from the trash palette and the white table.
HAND_RGB = (222, 170, 140)


def wilson_interval(successes: int, trials: int, z: float = Z_95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (Wilson 1927), 95 % by default.

    With p = k / n: centre (p + z^2 / 2n) / (1 + z^2 / n), half width
    z sqrt(p (1 - p) / n + z^2 / 4n^2) / (1 + z^2 / n). Unlike p +- z sqrt(p (1 - p) / n)
    it stays inside [0, 1] and does not collapse to a point at k = 0 or k = n.

    Returns:
        (low, high) in [0, 1]; (0, 1) for n = 0.
    """
    if trials <= 0:
        return (0.0, 1.0)
    p = successes / trials
    denominator = 1.0 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denominator
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / denominator
    return (max(0.0, centre - half), min(1.0, centre + half))


@dataclass(frozen=True)
class ExperimentConfig:
    """Settings of one run of the experiment.

    Attributes:
        trials: sweeps per condition and method.
        seed: seed of every scene and disturbance.
        conditions: the conditions to run, a subset of :data:`CONDITIONS`, in that order.
        replan_every: closed loop: the planner re-reads the image every this many of the 480
            samples; 60 = 1.2 s at tau = 9.58 s, 8 images per motion, 3 while the hand drags
            (rendering and planning one takes about 0.5 s here; paper 2's server ran at the
            robot's control rate).
        keep_frames: closed loop: keep the images of this many first trials (for the figures).
    """

    trials: int = DEFAULT_TRIALS
    seed: int = 0
    conditions: tuple[str, ...] = CONDITIONS
    replan_every: int = DEFAULT_REPLAN_EVERY
    keep_frames: int = 1

    def __post_init__(self) -> None:
        if isinstance(self.trials, bool) or not isinstance(self.trials, int) or not 1 <= self.trials:
            raise ExperimentError(f"trials must be an integer >= 1; got {self.trials!r}")
        if self.trials > MAX_TRIALS:
            raise ExperimentError(f"trials must be at most {MAX_TRIALS}; got {self.trials}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ExperimentError(f"seed must be an integer >= 0; got {self.seed!r}")
        unknown = [c for c in self.conditions if c not in CONDITIONS]
        if unknown or not self.conditions:
            raise ExperimentError(
                f"unknown or no conditions {unknown or list(self.conditions)}; "
                f"available: {', '.join(CONDITIONS)}"
            )
        object.__setattr__(self, "conditions", tuple(c for c in CONDITIONS if c in self.conditions))
        if isinstance(self.replan_every, bool) or not isinstance(self.replan_every, int):
            raise ExperimentError(f"replan_every must be an integer; got {self.replan_every!r}")
        if not 1 <= self.replan_every <= 479:
            raise ExperimentError(f"replan_every must be in [1, 479] samples; got {self.replan_every}")


# --------------------------------------------------------------------------- the hand


@dataclass(frozen=True)
class HandDisturbance:
    """A hand moving over the table during the motion, times as fractions u = t / duration.

    The fingertip ``tip`` moves piecewise minimum-jerk through ``waypoints`` at the times
    ``times`` and is in view from the first time to the last. With ``drag`` nonzero, the
    object moves with the fingertip between ``times[1]`` and ``times[2]`` by ``drag``.

    Attributes:
        times: (K,) increasing u of the waypoints [-].
        waypoints: (K, 2) fingertip (x, y) at those times [m].
        drag: (2,) how far the hand moves the object between times[1] and times[2] [m].
    """

    times: tuple[float, ...]
    waypoints: tuple[tuple[float, float], ...]
    drag: tuple[float, float] = (0.0, 0.0)

    def tip(self, u: float) -> FloatArray | None:
        """(2,) fingertip (x, y) [m] at u, or None when the hand is out of view."""
        times = self.times
        if u < times[0] or u > times[-1]:
            return None
        k = min(int(np.searchsorted(times, u, side="right")) - 1, len(times) - 2)
        a, b = np.asarray(self.waypoints[k]), np.asarray(self.waypoints[k + 1])
        return a + _minimum_jerk((u - times[k]) / (times[k + 1] - times[k])) * (b - a)

    def object_shift(self, u: float) -> FloatArray:
        """(2,) how far the hand has moved the object by u [m]."""
        t0, t1 = self.times[1], self.times[2]
        progress = 0.0 if u <= t0 else 1.0 if u >= t1 else _minimum_jerk((u - t0) / (t1 - t0))
        return progress * np.asarray(self.drag)


def _minimum_jerk(u: float) -> float:
    return u**3 * (10.0 - 15.0 * u + 6.0 * u**2)


def random_hand(rng: np.random.Generator, scene: SweepScene, drag: bool) -> HandDisturbance:
    """The seeded hand of ``hand_drag`` (``drag=True``) or ``hand_in_image`` for a scene.

    The hand reaches in from the far side (+x, off the table). Dragging, its fingertip
    touches the object's far edge at u = 0.08, drags it by 3-6 cm in a random direction
    that keeps it inside the start band until u = 0.28 (before the brush, at u = 0.35,
    reaches it), and leaves by u = 0.40. Passing, it stops 3-5 cm beyond the object's
    far edge, moves 10-16 cm sideways past it, and leaves by u = 0.55; it never touches it.
    """
    p0 = np.asarray(scene.trash.position)
    reach = 0.5 * max(scene.trash.size)
    far = np.array([0.95, 0.0])  # off the table's far edge x = 0.80
    if drag:
        (x0, x1), (y0, y1) = SWEEP_START_BAND
        shift = np.zeros(2)
        for _ in range(100):
            angle, length = rng.uniform(-math.pi, math.pi), rng.uniform(0.03, 0.06)
            shift = length * np.array([math.cos(angle), math.sin(angle)])
            x, y = p0 + shift
            if x0 <= x <= x1 and y0 <= y <= y1:
                break
        contact = p0 + np.array([reach + 0.002, 0.0])
        path = [(far[0], contact[1]), contact, contact + shift, (far[0], contact[1] + shift[1])]
        return HandDisturbance(
            (0.02, 0.08, 0.28, 0.40),
            tuple((float(a), float(b)) for a, b in path),
            (float(shift[0]), float(shift[1])),
        )
    gap, side = rng.uniform(0.03, 0.05), rng.uniform(0.05, 0.08) * rng.choice([-1.0, 1.0])
    a = p0 + np.array([reach + gap, -side])
    b = p0 + np.array([reach + gap, side])
    path = [(far[0], a[1]), a, b, (far[0], b[1])]
    return HandDisturbance((0.02, 0.12, 0.45, 0.55), tuple((float(p), float(q)) for p, q in path))


def _hand_outline(tip: FloatArray) -> list[FloatArray]:
    """Table polygons (K, 2) [m] of a flat hand whose middle fingertip is at ``tip``, arm toward +x."""
    t = np.linspace(0.0, 2 * np.pi, 24, endpoint=False)
    palm_centre = tip + np.array([0.075, 0.0])
    palm = palm_centre + np.column_stack([0.045 * np.cos(t), 0.04 * np.sin(t)])
    polygons = [palm]
    for dy, length in ((-0.027, 0.05), (-0.009, 0.06), (0.009, 0.058), (0.027, 0.048)):
        x0, x1 = palm_centre[0] - 0.02, palm_centre[0] - 0.02 - length
        y0, y1 = palm_centre[1] + dy - 0.0075, palm_centre[1] + dy + 0.0075
        polygons.append(np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]]))
    thumb = palm_centre + np.array([[-0.01, 0.035], [-0.045, 0.06], [-0.035, 0.07], [0.01, 0.045]])
    arm = palm_centre + np.array([[0.02, -0.035], [0.5, -0.045], [0.5, 0.045], [0.02, 0.035]])
    return [*polygons, thumb, arm]


def draw_hand(image: ImageU8, scene: SweepScene, tip: FloatArray) -> ImageU8:
    """The (200, 200, 3) image with the hand patch drawn over it (antialiased, lit as the scene)."""
    import cv2

    out = image.copy()
    rgb = np.clip(np.asarray(HAND_RGB, float) * scene.lighting.gain * np.asarray(scene.lighting.tint), 0, 255)
    colour = tuple(round(float(c)) for c in rgb)
    for polygon in _hand_outline(np.asarray(tip, dtype=float)):
        px = project_table_points(scene, polygon)
        pts = np.round((px + 0.5) * 16).astype(np.int32)  # 4 fractional bits; pixel centres at +0.5
        cv2.fillPoly(out, [pts], colour, lineType=cv2.LINE_AA, shift=4)
    return np.asarray(out, dtype=np.uint8)


# --------------------------------------------------------------------------- one trial


class TrialResult(NamedTuple):
    """One sweep of the experiment.

    Attributes:
        condition: one of :data:`CONDITIONS`.
        method: ``"ddmp"`` or ``"teacher"``.
        trial: its index in the condition.
        success: the trash ends inside the dustpan.
        final_distance: from its final centre to the dustpan's centre [m].
        fell_off: pushed off the table.
        start: (2,) the trash's start (x, y) [m].
        shape: the trash's shape.
        dustpan: (2,) the dustpan's centre [m].
        tau: temporal scaling [-].
        seconds: wall time of the trial [s].
        planned: (N, 3) planned brush poses (x [m], y [m], yaw [rad]).
        executed: (M, 3) executed brush poses over the sweep.
        trash_path: (K, 2) the trash's centre after each push [m].
        frames: closed loop: (time [s], image (200, 200, 3), soft-argmax (column, row) [px]) at
            each replanning, for the first ``keep_frames`` trials; else empty.
    """

    condition: str
    method: str
    trial: int
    success: bool
    final_distance: float
    fell_off: bool
    start: FloatArray
    shape: str
    dustpan: FloatArray
    tau: float
    seconds: float
    planned: FloatArray
    executed: FloatArray
    trash_path: FloatArray
    frames: tuple[tuple[float, ImageU8, FloatArray], ...] = ()

    def summary(self) -> dict[str, Any]:
        """The scalar fields as JSON values."""
        return {
            "trial": self.trial,
            "success": self.success,
            "final_distance_m": round(self.final_distance, 4),
            "fell_off": self.fell_off,
            "start_m": np.round(self.start, 4).tolist(),
            "shape": self.shape,
            "dustpan_m": np.round(self.dustpan, 4).tolist(),
            "tau": self.tau,
            "seconds": round(self.seconds, 3),
        }


def _moved(scene: SweepScene, position: FloatArray) -> SweepScene:
    """The scene with its trash at ``position`` (2,) [m]."""
    return replace(scene, trash=replace(scene.trash, position=(float(position[0]), float(position[1]))))


class _Push(NamedTuple):
    final: FloatArray
    success: bool
    distance: float
    fell_off: bool
    path: FloatArray


def _push(
    scene: SweepScene, poses: FloatArray, contact: BoolArray, hand: HandDisturbance | None, n_total: int
) -> _Push:
    """Push the trash along brush ``poses`` (M, 3), the first M of a motion of ``n_total``
    samples, the hand dragging it.

    Without a drag this is one :func:`~tableclean.sim.sweep`; with one, the path is cut every
    4 samples inside the drag window and the object moved by the hand's shift between cuts.
    """
    n = len(poses)
    dragging = hand is not None and any(hand.drag)
    if not dragging or n < 2:
        result = sweep(scene, BrushPath(poses, contact))
        return _Push(
            result.final_position,
            result.success,
            result.distance_to_dustpan,
            result.fell_off,
            result.positions,
        )
    assert hand is not None  # for mypy: dragging implies a hand
    u = np.arange(n) / (n_total - 1)
    inside = np.flatnonzero((u >= hand.times[1]) & (u <= hand.times[2] + 4 / n))
    cuts = sorted({0, n - 1, *inside[::4].tolist()})
    current, track, shift_done = scene, [np.asarray(scene.trash.position, float)], np.zeros(2)
    fell_off = False
    for a, b in itertools.pairwise(cuts):
        result = sweep(current, BrushPath(poses[a : b + 1], contact[a : b + 1]))
        track.extend(result.positions[1:])
        if result.fell_off or result.scene is None:
            fell_off = True
            break
        shift = hand.object_shift(float(u[b]))
        position = result.final_position + (shift - shift_done)
        shift_done = shift
        current = _moved(result.scene, position)
        track.append(position.copy())
    final = np.asarray(track[-1], dtype=float)
    success = not fell_off and bool(scene.dustpan.contains(final[None])[0])
    distance = float(np.hypot(*(final - np.asarray(scene.dustpan.position))))
    return _Push(final, success, distance, fell_off, np.array(track))


class _Method:
    """A method's forcing terms for a pipeline's scene, goal and tau; its DMP constants."""

    def __init__(self, name: str, planner: DdmpPlanner, teacher: SweepTeacher) -> None:
        self.name, self.planner, self.teacher = name, planner, teacher

    @property
    def dmp(self) -> DmpConfig:
        """The DMP constants of the method's rollout."""
        return self.planner.config.dmp if self.name == "ddmp" else self.teacher.dmp_config

    @property
    def n_samples(self) -> int:
        """Samples N of a motion."""
        return self.planner.config.n_samples if self.name == "ddmp" else self.teacher.config.n_samples

    def forcing(
        self, pipeline: SweepPipeline, scene: SweepScene, tip: FloatArray | None
    ) -> tuple[FloatArray, FloatArray, ImageU8 | None]:
        """Forcing terms (N, 3) for ``scene`` (the object where it is now) with the hand at ``tip``."""
        if self.name == "ddmp":
            image = render_sweep_image(scene)
            if tip is not None:
                image = draw_hand(image, scene, tip)
            options = PlanOptions(start=pipeline.start, goal=pipeline.goal, tau=pipeline.duration)
            plan = self.planner.plan(image, options)
            return (
                np.asarray(plan.raw.forcing_terms, dtype=float),
                np.asarray(plan.raw.position_px, dtype=float),
                image,
            )
        cfg = self.teacher.config
        s = clock(np.arange(cfg.n_samples) * cfg.dt, cfg.tau, self.teacher.dmp_config)
        forcing = self.teacher.tp_dmp.forcing(marker_centre(scene), s)
        return np.asarray(forcing, dtype=float), np.full(2, np.nan), None


def _execute(
    pipeline: SweepPipeline, planned: FloatArray, hand: HandDisturbance | None
) -> tuple[FloatArray, _Push]:
    """Track ``planned`` (N, 3) with the pipeline's KUKA (:meth:`SweepPipeline.track`) and push."""
    tracked, executed = pipeline.track(planned)
    contact = tracked.normal_forces[tracked.on_table] > 0
    # the hand keeps the wipe's clock; the lift's samples come after it
    return executed, _push(pipeline.scene, executed, contact, hand, tracked.wipe_end - tracked.wipe_start)


def closed_loop_motion(
    pipeline: SweepPipeline,
    method: _Method,
    hand: HandDisturbance | None,
    replan_every: int,
    keep_frames: bool,
) -> tuple[FloatArray, tuple[tuple[float, ImageU8, FloatArray], ...]]:
    """The motion (N, 3) when the forcing terms are re-read from the world every ``replan_every`` samples.

    At sample a, the world is the scene with the object pushed by the planned brush poses up to
    a and shifted by the hand; its forcing terms replace the samples from a on. The rollout of
    the spliced forcing samples (paper 2 eq. 2) is causal, so samples before a stay as they were.

    Returns:
        The planned poses and, with ``keep_frames``, (time [s], image, soft-argmax px) per replan.
    """
    n = method.n_samples
    dt = pipeline.duration / (n - 1)
    forcing = np.zeros((n, 3))
    frames: list[tuple[float, ImageU8, FloatArray]] = []
    planned = np.zeros((n, 3))
    for a in range(0, n - 1, replan_every):
        u = a / (n - 1)
        if a == 0:
            position = np.asarray(pipeline.scene.trash.position, dtype=float)
        else:
            in_contact = np.ones(a + 1, dtype=bool)
            position = _push(pipeline.scene, planned[: a + 1], in_contact, hand, n).final
        world = _moved(pipeline.scene, position)
        tip = hand.tip(u) if hand is not None else None
        new, px, image = method.forcing(pipeline, world, tip)
        forcing[a:] = new[a:]
        if keep_frames and image is not None:
            frames.append((a * dt, image, px))
        planned = rollout(forcing, pipeline.start, pipeline.goal, pipeline.duration, dt, method.dmp).x
    return planned, tuple(frames)


@dataclass(frozen=True)
class _Trial:
    """The scene and settings of trial i of a condition."""

    condition: str
    index: int
    scene: SweepScene
    config: SweepConfig = field(default_factory=SweepConfig)
    hand: HandDisturbance | None = None


def _stream(seed: int, condition_stream: int, trial: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([seed, condition_stream, trial]))


def make_trial(condition: str, index: int, seed: int) -> _Trial:
    """The seeded scene, goal, tau and hand of trial ``index`` of ``condition``."""
    if condition == "extrapolation":
        scene = random_sweep_scene(_stream(seed, 1, index), region="test")
    elif condition == "unseen_object":
        scene = random_sweep_scene(_stream(seed, 2, index), settings=SweepSettings(shapes=("star",)))
    else:
        scene = random_sweep_scene(_stream(seed, 0, index))
    config = SweepConfig()
    hand = None
    if condition == "goal_change":
        config = SweepConfig(goal=GOAL_DUSTPANS[index % len(GOAL_DUSTPANS)])
    elif condition == "goal_change_far":
        config = SweepConfig(goal=FAR_GOAL_DUSTPANS[index % len(FAR_GOAL_DUSTPANS)])
    elif condition in TAU_SCALES:
        config = SweepConfig(tau=TAU_SCALES[condition])
    elif condition in ("hand_in_image", "hand_drag"):
        hand = random_hand(_stream(seed, 3, index), scene, drag=condition == "hand_drag")
    return _Trial(condition, index, scene, config, hand)


def run_trial(trial: _Trial, method: _Method, replan_every: int, keep_frames: bool = False) -> TrialResult:
    """Run one trial with one method (see the module docstring)."""
    start_time = time.perf_counter()
    pipeline = SweepPipeline(trial.scene, method.planner, trial.config)
    frames: tuple[tuple[float, ImageU8, FloatArray], ...] = ()
    if trial.condition in CLOSED_LOOP_CONDITIONS:
        planned, frames = closed_loop_motion(pipeline, method, trial.hand, replan_every, keep_frames)
        executed, push = _execute(pipeline, planned, trial.hand)
    elif method.name == "ddmp":
        outcome = pipeline.run()
        planned, executed = outcome.planned, outcome.executed
        push = _Push(
            outcome.final_position,
            outcome.success,
            outcome.final_distance,
            outcome.fell_off,
            outcome.trash_path,
        )
    else:
        forcing, _, _ = method.forcing(pipeline, pipeline.scene, None)
        dt = pipeline.duration / (len(forcing) - 1)
        planned = rollout(forcing, pipeline.start, pipeline.goal, pipeline.duration, dt, method.dmp).x
        executed, push = _execute(pipeline, planned, None)
    return TrialResult(
        condition=trial.condition,
        method=method.name,
        trial=trial.index,
        success=bool(push.success),
        final_distance=float(push.distance),
        fell_off=bool(push.fell_off),
        start=np.asarray(trial.scene.trash.position, dtype=float),
        shape=trial.scene.trash.shape,
        dustpan=np.asarray(pipeline.scene.dustpan.position, dtype=float),
        tau=trial.config.tau,
        seconds=time.perf_counter() - start_time,
        planned=np.asarray(planned, dtype=float),
        executed=np.asarray(executed, dtype=float),
        trash_path=np.asarray(push.path, dtype=float),
        frames=frames,
    )


# --------------------------------------------------------------------------- the experiment


class ConditionStats(NamedTuple):
    """One method's results over one condition.

    Attributes:
        successes: sweeps that ended in the dustpan.
        trials: sweeps run.
        rate: successes / trials.
        interval: 95 % Wilson interval of the rate.
        mean_final_distance: mean distance from the trash's end to the pan's centre [m].
        fell_off: sweeps that pushed the trash off the table.
    """

    successes: int
    trials: int
    rate: float
    interval: tuple[float, float]
    mean_final_distance: float
    fell_off: int

    @classmethod
    def of(cls, results: Sequence[TrialResult]) -> ConditionStats:
        """The statistics of ``results`` (at least one)."""
        k, n = sum(r.success for r in results), len(results)
        return cls(
            k,
            n,
            k / n,
            wilson_interval(k, n),
            float(np.mean([r.final_distance for r in results])),
            sum(r.fell_off for r in results),
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON values."""
        return {
            "successes": self.successes,
            "trials": self.trials,
            "rate": round(self.rate, 4),
            "ci95": [round(v, 4) for v in self.interval],
            "mean_final_distance_m": round(self.mean_final_distance, 4),
            "fell_off": self.fell_off,
        }


class ExperimentResult(NamedTuple):
    """All trials of a run.

    Attributes:
        config: the settings.
        results: every trial, by condition then method then trial.
        seconds: wall time [s].
    """

    config: ExperimentConfig
    results: tuple[TrialResult, ...]
    seconds: float

    def trials(self, condition: str, method: str) -> list[TrialResult]:
        """The trials of one condition and method, in order."""
        return [r for r in self.results if r.condition == condition and r.method == method]

    def stats(self, condition: str, method: str) -> ConditionStats:
        """The statistics of one condition and method."""
        return ConditionStats.of(self.trials(condition, method))


def run_experiment(
    planner: Planner[Any],
    config: ExperimentConfig,
    progress: Callable[[TrialResult], None] | None = None,
    teacher: SweepTeacher | None = None,
) -> ExperimentResult:
    """Run every condition of ``config`` with the planner and the teacher on the same trials.

    Args:
        planner: a Deep-DMP planner.
        config: trials, seed, conditions.
        progress: called after each trial.
        teacher: the TP-DMP teacher; default the one of the training data.
    """
    if not isinstance(planner, DdmpPlanner):
        raise CheckpointError(f"the experiment needs a Deep-DMP planner; got a {planner.kind} planner")
    start = time.perf_counter()
    teacher = teacher or default_teacher()
    methods = [_Method(name, planner, teacher) for name in METHODS]
    results = []
    for condition in config.conditions:
        for method in methods:
            for i in range(config.trials):
                trial = make_trial(condition, i, config.seed)
                result = run_trial(trial, method, config.replan_every, keep_frames=i < config.keep_frames)
                results.append(result)
                if progress is not None:
                    progress(result)
    return ExperimentResult(config, tuple(results), time.perf_counter() - start)


# --------------------------------------------------------------------------- reports


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def report_dict(result: ExperimentResult, checkpoint: Path, name: str | None = None) -> dict[str, Any]:
    """Every number of the run as JSON values (the ``results.json`` layout); the checkpoint is
    recorded as ``name`` (default its path) with its SHA-256."""
    cfg = result.config
    conditions: dict[str, Any] = {}
    for condition in cfg.conditions:
        entry: dict[str, Any] = {
            "description": DESCRIPTIONS[condition],
            "target_rate": TARGETS.get(condition),
            "closed_loop": condition in CLOSED_LOOP_CONDITIONS,
        }
        for method in METHODS:
            stats = result.stats(condition, method)
            entry[method] = {
                **stats.to_dict(),
                "meets_target": None if condition not in TARGETS else stats.rate >= TARGETS[condition],
                "trials_detail": [r.summary() for r in result.trials(condition, method)],
            }
        conditions[condition] = entry
    return {
        "experiment": "paper2",
        "paper": "paper 2 (Deep-DMP, KUKA LWR), IV-C and Figs. 9-12",
        "checkpoint": str(checkpoint) if name is None else name,
        "checkpoint_sha256": _sha256(checkpoint) if checkpoint.is_file() else None,
        "seed": cfg.seed,
        "trials": cfg.trials,
        "replan_every_samples": cfg.replan_every,
        "goal_dustpans_m": [list(p) for p in GOAL_DUSTPANS],
        "interval": "95 % Wilson score interval",
        "success": "the trash's final centre lies inside the dustpan",
        "seconds": round(result.seconds, 1),
        "conditions": conditions,
    }


def markdown_table(report: dict[str, Any]) -> str:
    """The results table of :func:`report_dict` as markdown."""
    lines = [
        f"# Paper 2 evaluation on the simulated KUKA (seed {report['seed']}, {report['trials']} trials "
        "per condition and method)",
        "",
        f"Checkpoint `{report['checkpoint']}`; success: {report['success']}; "
        f"intervals: {report['interval']}.",
        "",
        "| condition | method | success | rate | 95 % CI | mean final distance [cm] | target | meets |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, entry in report["conditions"].items():
        target = entry["target_rate"]
        for method in METHODS:
            s = entry[method]
            meets = "" if s["meets_target"] is None else ("yes" if s["meets_target"] else "**no**")
            lines.append(
                f"| {name} | {method} | {s['successes']}/{s['trials']} | {100 * s['rate']:.0f} % | "
                f"{100 * s['ci95'][0]:.0f}-{100 * s['ci95'][1]:.0f} % | "
                f"{100 * s['mean_final_distance_m']:.1f} | "
                f"{'' if target is None else f'>= {100 * target:.0f} %'} | {meets} |"
            )
    lines += ["", "Conditions:", ""]
    lines += [f"- `{name}`: {entry['description']}" for name, entry in report["conditions"].items()]
    lines += ["", f"Run time {report['seconds']:.0f} s.", ""]
    return "\n".join(lines)


# --------------------------------------------------------------------------- figures


def _pan_outline(centre: FloatArray, scene: SweepScene) -> FloatArray:
    pan = scene.dustpan
    c, s = math.cos(pan.yaw), math.sin(pan.yaw)
    d, w = pan.depth / 2, pan.width / 2
    local = np.array([[-d, -w], [d, -w], [d, w], [-d, w], [-d, -w]])
    return np.asarray(centre) + local @ np.array([[c, s], [-s, c]])


def _regions(ax: Any) -> None:
    from matplotlib.patches import Rectangle

    (bx0, bx1), (by0, by1) = SWEEP_START_BAND
    (tx0, tx1), (ty0, ty1) = SWEEP_TRAINING_REGION
    ax.add_patch(
        Rectangle((by0, bx0), by1 - by0, bx1 - bx0, fill=False, ec="0.6", ls=":", label="start band")
    )
    ax.add_patch(
        Rectangle((ty0, tx0), ty1 - ty0, tx1 - tx0, fill=False, ec="red", lw=1.5, label="training region")
    )
    ax.set_xlabel("y [m]")
    ax.set_ylabel("x [m]")
    ax.set_aspect("equal")
    ax.invert_yaxis()  # x down and y to the right, as the sweep camera's images show the table
    ax.grid(alpha=0.3)


def write_figures(result: ExperimentResult, out: Path) -> list[Path]:
    """The PNG figures (like paper 2 Figs. 9-12) of the conditions that ran; returns their paths."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    cfg = result.config
    paths: list[Path] = []
    reference = make_trial("training", 0, cfg.seed).scene
    markers = {"training": "o", "extrapolation": "s", "unseen_object": "*"}
    shown = [c for c in markers if c in cfg.conditions]
    if shown:  # Figs. 9-10: start positions by success
        fig, axes = plt.subplots(1, 2, figsize=(12, 4.4), dpi=110, sharey=True)
        for ax, method in zip(axes, METHODS, strict=True):
            _regions(ax)
            for condition in shown:
                trials = result.trials(condition, method)
                xy = np.array([r.start for r in trials])
                ok = np.array([r.success for r in trials])
                for mask, colour, verdict in ((ok, "tab:green", "in pan"), (~ok, "tab:red", "miss")):
                    if mask.any():
                        ax.scatter(
                            xy[mask, 1],
                            xy[mask, 0],
                            c=colour,
                            marker=markers[condition],
                            s=40,
                            edgecolors="k",
                            linewidths=0.4,
                            label=f"{condition}: {verdict}",
                        )
            pan = _pan_outline(np.asarray(reference.dustpan.position), reference)
            ax.plot(pan[:, 1], pan[:, 0], color="0.2", label="dustpan")
            ax.set_title(f"{method}: trash start positions")
            ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.18), ncol=3)
        fig.tight_layout()
        paths.append(write_figure_atomic(fig, out / "fig_start_positions.png"))
    goals = [c for c in ("goal_change", "goal_change_far") if c in cfg.conditions]
    if goals:  # Fig. 11
        fig, axes = plt.subplots(1, len(goals), figsize=(6.5 * len(goals), 5.4), dpi=110, squeeze=False)
        colours = plt.get_cmap("tab10")
        for ax, condition in zip(axes[0], goals, strict=True):
            _regions(ax)
            n_pans = len(GOAL_DUSTPANS if condition == "goal_change" else FAR_GOAL_DUSTPANS)
            trials = result.trials(condition, "ddmp")
            for k, r in enumerate(trials[:n_pans]):
                rgba = colours(k)
                pan = _pan_outline(r.dustpan, reference)
                ax.plot(pan[:, 1], pan[:, 0], color=rgba, lw=1)
                verdict = "in" if r.success else "miss"
                label = f"pan at (x, y) = ({r.dustpan[0]:.2f}, {r.dustpan[1]:.2f}) m: {verdict}"
                ax.plot(r.executed[:, 1], r.executed[:, 0], color=rgba, lw=1.5, label=label)
                ax.plot(r.trash_path[:, 1], r.trash_path[:, 0], color=rgba, ls="--", lw=1)
                ax.plot(r.start[1], r.start[0], "o", color=rgba)
            ax.set_title(
                f"{condition} (ddmp), the first {min(n_pans, len(trials))} of {len(trials)} trials, one per "
                "pan:\nbrush paths (solid), trash paths (dashed)",
                fontsize=9,
            )
            ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2)
        fig.tight_layout()
        paths.append(write_figure_atomic(fig, out / "fig_goal_change.png"))
    taus = [c for c in ("tau_0.5", "training", "tau_2") if c in cfg.conditions]
    if any(c in TAU_SCALES for c in taus):  # temporal scaling
        fig, axes = plt.subplots(3, 1, figsize=(7, 7), dpi=110, sharex=True)
        for condition in taus:
            r = result.trials(condition, "ddmp")[0]
            duration = r.tau * default_teacher().config.tau
            t_plan = np.linspace(0.0, duration, len(r.planned))
            # the executed poses run at the plan's period: the sweep, then the lift off its end
            t_exec = np.arange(len(r.executed)) * (duration / (len(r.planned) - 1))
            for k, ax in enumerate(axes):
                line = ax.plot(t_plan, r.planned[:, k], label=f"tau x{r.tau:g} planned")[0]
                ax.plot(t_exec, r.executed[:, k], ls="--", color=line.get_color(), lw=1)
        for ax, label in zip(axes, ("x [m]", "y [m]", "yaw [rad]"), strict=True):
            ax.set_ylabel(label)
            ax.grid(alpha=0.3)
        from matplotlib.lines import Line2D

        handles, labels = axes[0].get_legend_handles_labels()
        axes[0].legend(
            handles=[*handles, Line2D([], [], color="k", ls="--", lw=1)],
            labels=[*labels, "executed (dashed, on the plan)"],
            fontsize=8,
        )
        axes[0].set_title("temporal scaling (ddmp, trial 0): planned (solid) and executed (dashed)")
        axes[-1].set_xlabel("t [s]")
        fig.tight_layout()
        paths.append(write_figure_atomic(fig, out / "fig_tau.png"))
    drags = [c for c in ("hand_drag", "hand_in_image") if c in cfg.conditions]
    if drags:  # Fig. 12
        r = result.trials(drags[0], "ddmp")[0]
        frames = r.frames[:: max(1, len(r.frames) // 5)][:5]
        fig = plt.figure(figsize=(12, 6.5), dpi=110)
        for k, (t, image, px) in enumerate(frames):
            ax = fig.add_subplot(2, len(frames), k + 1)
            ax.imshow(image)
            ax.plot(px[0], px[1], "o", color="cyan", mec="k", ms=6)
            ax.set_title(f"t = {t:.1f} s", fontsize=9)
            ax.axis("off")
        ax = fig.add_subplot(2, 1, 2)
        _regions(ax)
        ax.plot(r.planned[:, 1], r.planned[:, 0], color="tab:blue", label="planned brush")
        ax.plot(r.executed[:, 1], r.executed[:, 0], color="tab:green", ls="--", label="executed brush")
        ax.plot(
            r.trash_path[:, 1], r.trash_path[:, 0], color="tab:purple", label="trash: hand drag, then brush"
        )
        ax.plot(r.trash_path[0, 1], r.trash_path[0, 0], "o", color="tab:purple", label="trash start")
        ax.plot(r.trash_path[-1, 1], r.trash_path[-1, 0], "X", color="tab:purple", label="trash end")
        pan = _pan_outline(r.dustpan, reference)
        ax.plot(pan[:, 1], pan[:, 0], color="0.2", label="dustpan")
        ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.02, 0.5))
        fig.suptitle(
            f"{drags[0]} (ddmp, trial 0, closed loop): images at replanning with the soft-argmax "
            f"(cyan); {'success' if r.success else 'miss'}"
        )
        fig.tight_layout()
        paths.append(write_figure_atomic(fig, out / "fig_disturbance.png"))
    fig, ax = plt.subplots(figsize=(10, 4.5), dpi=110)  # all rates
    x = np.arange(len(cfg.conditions))
    for k, method in enumerate(METHODS):
        stats = [result.stats(c, method) for c in cfg.conditions]
        rates = np.array([s.rate for s in stats])
        err = np.array([[s.rate - s.interval[0], s.interval[1] - s.rate] for s in stats]).T
        ax.bar(x + (k - 0.5) * 0.38, 100 * rates, 0.38, yerr=100 * err, capsize=3, label=method)
    targets = [i for i, c in enumerate(cfg.conditions) if c in TARGETS]
    for n, i in enumerate(targets):
        target = 100 * TARGETS[cfg.conditions[i]]
        target_label = "target" if n == 0 else None
        ax.plot(
            [i - 0.45, i + 0.45], [target] * 2, color="tab:red", ls="--", lw=1.5, label=target_label, zorder=3
        )
    ax.set_xticks(x, cfg.conditions, rotation=20, fontsize=8)
    ax.set_ylabel("success [%]")
    ax.set_title("success rates with 95 % Wilson intervals; red dashes: the targets")
    ax.set_ylim(0, 105)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=3)
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    paths.append(write_figure_atomic(fig, out / "fig_success_rates.png"))
    return paths


# --------------------------------------------------------------------------- command line


def add_experiment_paper2_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of ``tableclean experiment paper2`` to ``parser``."""
    parser.add_argument(
        "--trials", type=int, default=None, help=f"sweeps per condition and method (default {DEFAULT_TRIALS})"
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the scenes and the hand (default 0)")
    parser.add_argument(
        "--checkpoint", help=f"Deep-DMP checkpoint of `tableclean train` (default {DEFAULT_DDMP_CHECKPOINT})"
    )
    parser.add_argument(
        "--out", default="out/experiment_paper2", help="folder for the table, JSON and figures"
    )
    parser.add_argument("--json", action="store_true", help="print the results JSON instead of the table")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument(
        "--quick",
        action="store_true",
        help=f"{QUICK_TRIALS} trials per condition, replanning every {QUICK_REPLAN_EVERY} samples "
        "(a smoke test)",
    )


def run_experiment_paper2(args: argparse.Namespace) -> int:
    """Run ``tableclean experiment paper2`` from parsed options; writes into ``--out``. Returns 0.

    Raises:
        ExperimentError: a bad trial count or seed.
        OutputPathError: ``--out`` is not a folder this process can write in.
        CheckpointError: a missing or unusable checkpoint.
    """
    trials = args.trials if args.trials is not None else QUICK_TRIALS if args.quick else DEFAULT_TRIALS
    config = ExperimentConfig(
        trials=trials, seed=args.seed, replan_every=QUICK_REPLAN_EVERY if args.quick else DEFAULT_REPLAN_EVERY
    )
    out = check_output_folder(args.out)
    planner = load_ddmp_planner(args.checkpoint)
    checkpoint = Path(args.checkpoint) if args.checkpoint else DEFAULT_DDMP_CHECKPOINT
    from tqdm import tqdm

    total = len(config.conditions) * len(METHODS) * config.trials
    with tqdm(
        total=total, desc="experiment paper2", unit="sweep", disable=True if args.no_progress else None
    ) as bar:

        def advance(r: TrialResult) -> None:
            bar.set_postfix_str(f"{r.condition} {r.method}", refresh=False)
            bar.update()

        result = run_experiment(planner, config, advance)
    # the shipped default as paper 1 records it, relative to the repository: the same on every clone
    shown = args.checkpoint or str(DEFAULT_DDMP_CHECKPOINT.relative_to(DEFAULT_DDMP_CHECKPOINT.parents[1]))
    report = report_dict(result, checkpoint, shown)
    figures = write_figures(result, out)
    report["outputs"] = [str(p) for p in [*figures, out / "results.md", out / "results.json"]]
    table = markdown_table(report)
    write_text_atomic(out / "results.md", table)
    write_text_atomic(out / "results.json", json.dumps(report, indent=2) + "\n")
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(table)
        for path in report["outputs"]:
            print(f"wrote {path}")
    return 0
