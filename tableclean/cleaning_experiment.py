"""Paper 1's experiments (section IV-B) in simulation: ``tableclean experiment paper1``.

The protocol, as the paper ran it on the iCub:

- 15 marker-scribble and 15 lentil experiments, 5 at each table height h_t = -5, -10
  and -15 cm (:data:`PAPER1_HEIGHTS`);
- with the LEFT arm, although the planner learned from right-arm demonstrations; G is
  re-calibrated for the left arm at each height (the two arms' kinematic errors differ),
  and the right-arm planner serves the left arm through the sagittal mirror
  (:attr:`~tableclean.cleaning_pipeline.CleanConfig.planner_arm`);
- 5 repetitions each, with no human intervention (:class:`~tableclean.cleaning_pipeline.CleaningPipeline`).

Beside the learned planner, every scene is also cleaned by the non-learned baseline
(:class:`~tableclean.scripted_baseline.ScriptedBaseline`: segment, then script), and both
run again with distractors (paper 1, Fig. 11): an eraser on the table and a red shirt at
the view's side edge, beside the table.

Scores per repetition: m1 (eq. 8, marker area left [%]) and m2 (eq. 9, lentil centroid to
corner o [m]), each by segmentation of the virtual image as the paper measured them, and
from the simulator's ground truth (m1 ink-weighted: faint ink the segmentation misses
still counts). The outputs are figures like paper 1 Figs. 7-11, a markdown report beside
the paper's numbers and a JSON of every value.

**Geometry.** Corner o is the corner of the band the hand reaches (the table's near edge
is the band's near edge, :data:`~tableclean.robots.icub.ICUB_TABLE_X`), so the sponge can
drag lentils into it. For a table placed farther out, the lentils the sponge pushes stop
about a half sponge depth beyond the band, and :func:`lentil_distance_floor` says how close
to o that is.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import stats
from tqdm import tqdm

from tableclean.cleaning_pipeline import (
    DEFAULT_GMM_CHECKPOINT,
    EXECUTED_RGB8,
    PLANNED_RGB8,
    TARGETS,
    CleanConfig,
    CleaningPipeline,
    CleaningRun,
    PathPlanner,
    add_replan_argument,
    calibrate_scene,
    check_table_height,
    legend_lines,
    load_planner_of_kind,
    path_overlay,
    random_table_scene,
    table_crop,
)
from tableclean.errors import SceneError, TrajectoryInputError, UnknownArmError
from tableclean.learning.planner import Planner
from tableclean.robots.icub import ARMS, ICUB_REACH_X, ICUB_REACH_Y, ICubArmModel
from tableclean.scripted_baseline import ScriptedBaseline
from tableclean.sim.scene import Distractor, TableScene
from tableclean.sim.scene_generators import DISTRACTOR_COLORS
from tableclean.sim.wipe_teacher import TeacherConfig, demonstrate
from tableclean.vision.atomic_files import (
    check_output_folder,
    write_figure_atomic,
    write_text_atomic,
)
from tableclean.vision.table_calibration import TableCalibration
from tableclean.vision.virtual_camera import VIRTUAL_FRAME

FloatArray = NDArray[np.float64]
ImageU8 = NDArray[np.uint8]

#: Paper 1's test table heights h_t [m].
PAPER1_HEIGHTS = (-0.05, -0.10, -0.15)
#: The tasks, in the order of the paper.
TASKS = ("marker", "lentils")
#: Planners compared: the learned GMM planner and the segment-then-script baseline.
PLANNERS = ("learned", "baseline")
#: Conditions: the scenes as drawn, and with the Fig. 11 distractors added.
CONDITIONS = ("plain", "distractors")
#: Paper 1's results, section IV-B: the area left after 5 repetitions [%] and the lentils'
#: distance to corner o [m], each mean +- std over its 15 experiments.
PAPER1_RESULTS = {"marker": (20.0, 15.0), "lentils": (0.115, 0.05)}
#: Offset of the scene seeds from the experiment seed, so they differ from the data sets' seeds.
SCENE_SEED_OFFSET = 50_000
#: The teacher drawn beside the planner in Figs. 8 and 10: the shipped model's last round's, with
#: habits (it always starts a wipe at the stain's end of lesser x, with the fewest strokes that
#: cover it, and drags lentils in one stroke, always to the end; ``TEACHER_OPTIONS``,
#: ``DAGGER_TEACHER_OPTIONS`` and the last round's options of ``examples/train_shipped_models.py``).
OVERLAY_TEACHER = TeacherConfig(
    reverse_probability=0.0,
    lentil_strokes=1,
    lentil_shortfall=0.0,
    fixed_axis_sign=True,
    extra_strokes=0,
    gathered_to_corner=False,  # as the shipped sets' teacher (it differs on gathered lentils only)
)
#: Half the sponge's depth [m]: how far beyond the hand the lentils it pushes lie (sponge 6 x 4 cm).
SPONGE_HALF_DEPTH = TeacherConfig().sponge_depth / 2


def lentil_distance_floor(arm: str, corner: tuple[float, float]) -> float:
    """The smallest m2 [m] the sponge can push a lentil to: from corner o to the reach band's
    nearest corner, moved a half sponge depth toward o (the lentils ride ahead of the sponge)
    but not past o (beyond the table's edge they fall off). 0 when o is within that reach."""
    (_, x_hi), (y_lo, y_hi) = ICUB_REACH_X, ICUB_REACH_Y[arm]
    x = min(x_hi + SPONGE_HALF_DEPTH, corner[0])
    y = min(y_hi, corner[1]) if corner[1] > 0 else max(y_lo, corner[1])
    return float(np.hypot(x - corner[0], y - corner[1]))


@dataclass(frozen=True)
class Paper1Config:
    """What ``tableclean experiment paper1`` runs.

    Attributes:
        scenes_per_height: experiments per task and table height (paper 1: 5, so 15 per task).
        repetitions: cleaning repetitions per experiment (paper 1: 5).
        heights: table heights h_t [m] (paper 1: -0.05, -0.10, -0.15).
        tasks: ``"marker"`` and/or ``"lentils"``.
        arm: the arm that cleans (paper 1: left, after right-arm training).
        planner_arm: the arm of the planner's demonstrations (paper 1: right).
        seed: the experiment's seed; scene k of height j has seed
            ``SCENE_SEED_OFFSET + seed * 1000 + 100 * j + k``.
        baseline: also run the segment-then-script baseline.
        distractors: also run the Fig. 11 distractor test.
        repeat_when_clean: the loops repeat their earlier paths on a table that looks clean
            (:attr:`~tableclean.cleaning_pipeline.CleanConfig.repeat_when_clean`).
    """

    scenes_per_height: int = 5
    repetitions: int = 5
    heights: tuple[float, ...] = PAPER1_HEIGHTS
    tasks: tuple[str, ...] = TASKS
    arm: str = "left"
    planner_arm: str = "right"
    seed: int = 0
    baseline: bool = True
    distractors: bool = True
    repeat_when_clean: bool = True

    def __post_init__(self) -> None:
        for name in ("scenes_per_height", "repetitions"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= 100:
                raise TrajectoryInputError(f"{name} must be an integer in [1, 100]; got {value!r}")
        if not self.heights or not self.tasks:
            raise TrajectoryInputError("give at least one table height and one task")
        unknown = [t for t in self.tasks if t not in TASKS]
        if unknown:
            raise SceneError("task", f"expected tasks among {', '.join(TASKS)}; got {unknown}")
        for arm in (self.arm, self.planner_arm):
            if arm not in ARMS:
                raise UnknownArmError(f"arm must be one of {', '.join(ARMS)}; got {arm!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or not 0 <= self.seed < 10**6:
            raise TrajectoryInputError(f"seed must be an integer in [0, 1e6); got {self.seed!r}")

    def scene_seed(self, height_index: int, scene_index: int) -> int:
        """The seed of scene ``scene_index`` at height number ``height_index``."""
        return SCENE_SEED_OFFSET + self.seed * 1000 + 100 * height_index + scene_index


class Experiment(NamedTuple):
    """One experiment: one planner cleaning one scene for the configured repetitions.

    Attributes:
        task: ``"marker"`` or ``"lentils"``.
        height: table height h_t [m].
        scene_seed: the scene's seed.
        planner: ``"learned"`` or ``"baseline"``.
        condition: ``"plain"`` or ``"distractors"``.
        segmented: (R + 1,) m1 [%] or m2 [m] by segmentation, before cleaning then after each
            repetition.
        truth: (R + 1,) the same from the ground truth (m1 ink-weighted).
        force_range: (min, max) contact force over all repetitions [N].
        clipped_points: planned points moved into the reach band, over all repetitions.
        seconds: wall time of the experiment [s].
        run: the closed-loop run (paths and images, for the figures).
    """

    task: str
    height: float
    scene_seed: int
    planner: str
    condition: str
    segmented: FloatArray
    truth: FloatArray
    force_range: tuple[float, float]
    clipped_points: int
    seconds: float
    run: CleaningRun

    @property
    def final(self) -> float:
        """The ground-truth score after the last repetition."""
        return float(self.truth[-1])

    def summary(self) -> dict[str, Any]:
        """The scalar record (no images or paths), JSON-ready (NaN as None)."""

        def values(x: FloatArray) -> list[float | None]:
            return [None if not math.isfinite(v) else round(float(v), 5) for v in x]

        return {
            "task": self.task,
            "table_height_m": self.height,
            "scene_seed": self.scene_seed,
            "planner": self.planner,
            "condition": self.condition,
            "segmented": values(self.segmented),
            "truth": values(self.truth),
            "force_range_n": [round(f, 2) if math.isfinite(f) else None for f in self.force_range],
            "clipped_points": self.clipped_points,
            "repeated_paths": [r.number for r in self.run.repetitions if r.repeated],
            "seconds": round(self.seconds, 3),
        }


def with_distractors(scene: TableScene, seed: int) -> TableScene:
    """The scene with paper 1's Fig. 11 distractors: an eraser on the table, in the other arm's
    half (7 cm or more from the dirt), and a red shirt beside the table on the arm's side, 1 cm
    or more beyond its edge: at the camera image's side edge at every paper height."""
    rng = np.random.default_rng(seed)
    side = -1.0 if scene.arm == "right" else 1.0  # the other arm's half
    eraser = Distractor(
        "rectangle",
        (float(rng.uniform(-0.42, -0.25)), side * float(rng.uniform(0.10, 0.20))),
        (0.05, 0.02),
        DISTRACTOR_COLORS[0],
        float(rng.uniform(-math.pi / 2, math.pi / 2)),
    )
    shirt = Distractor(
        "ellipse",
        (float(rng.uniform(-0.55, -0.45)), -side * float(rng.uniform(0.37, 0.40))),
        (0.3, 0.2),
        DISTRACTOR_COLORS[1],
        float(rng.uniform(-0.3, 0.3)),
    )
    return replace(scene, distractors=(eraser, shirt))


def _scores(run: CleaningRun) -> tuple[FloatArray, FloatArray]:
    reps = run.repetitions
    if run.task == "marker":
        segmented = [100.0, *(r.m1_segmented for r in reps)]
        truth = [100.0, *(r.m1_true for r in reps)]
    else:
        segmented = [run.initial_m2_segmented, *(r.m2_segmented for r in reps)]
        truth = [run.initial_m2_true, *(r.m2_true for r in reps)]
    return np.asarray(segmented, dtype=float), np.asarray(truth, dtype=float)


def run_experiment(
    scene: TableScene,
    planner: Planner[Any] | PathPlanner,
    calibration: TableCalibration,
    clean: CleanConfig,
    *,
    planner_name: str,
    condition: str,
) -> Experiment:
    """Clean one scene with one planner and score every repetition."""
    start = time.perf_counter()
    run = CleaningPipeline(scene, planner, calibration, clean).run("computed per height")
    segmented, truth = _scores(run)
    low = [r.force_min for r in run.repetitions if math.isfinite(r.force_min)]
    high = [r.force_max for r in run.repetitions if math.isfinite(r.force_max)]
    return Experiment(
        task=run.task,
        height=scene.table.height,
        scene_seed=scene.seed,
        planner=planner_name,
        condition=condition,
        segmented=segmented,
        truth=truth,
        force_range=(min(low, default=math.nan), max(high, default=math.nan)),
        clipped_points=sum(r.n_clipped for r in run.repetitions),
        seconds=time.perf_counter() - start,
        run=run,
    )


class PairedDifference(NamedTuple):
    """Learned minus baseline final scores over the same scenes (lower scores are better).

    Attributes:
        scenes: scenes both planners cleaned.
        mean: mean difference (marker [%], lentils [m]); <= 0 where the learned planner at
            least matches the baseline on average.
        ci95: (low, high) two-sided 95 % Student-t interval of the mean difference (NaN with
            fewer than 2 scenes).
        better, tied, worse: scenes where the learned planner scored lower, the same, higher.
        wilcoxon_p: two-sided Wilcoxon signed-rank p-value of the differences (NaN with fewer
            than 2 scenes or when every difference is 0).
    """

    scenes: int
    mean: float
    ci95: tuple[float, float]
    better: int
    tied: int
    worse: int
    wilcoxon_p: float


def paired_difference(learned: ArrayLike, baseline: ArrayLike) -> PairedDifference:
    """Compare two planners' scores scene by scene (:class:`PairedDifference`).

    Args:
        learned: (n,) the learned planner's final scores, one per scene.
        baseline: (n,) the baseline's on the same scenes, in the same order.

    Raises:
        TrajectoryInputError: the arrays differ in length, are empty, or hold non-finite values.
    """
    a, b = np.asarray(learned, dtype=float), np.asarray(baseline, dtype=float)
    if a.ndim != 1 or a.shape != b.shape or len(a) == 0:
        raise TrajectoryInputError(
            f"pair one score per scene: got learned {a.shape} and baseline {b.shape}; "
            "give two (n,) arrays, n >= 1"
        )
    if not (np.isfinite(a).all() and np.isfinite(b).all()):
        raise TrajectoryInputError(
            "the paired scores must be finite; a scene without a score cannot be paired"
        )
    d = a - b
    n = len(d)
    ci, p = (math.nan, math.nan), math.nan
    if n >= 2:
        half = float(stats.t.ppf(0.975, n - 1) * d.std(ddof=1) / math.sqrt(n))
        ci = (float(d.mean()) - half, float(d.mean()) + half)
        if np.any(d != 0.0):
            p = float(stats.wilcoxon(d).pvalue)
    return PairedDifference(
        n, float(d.mean()), ci, int((d < 0).sum()), int((d == 0).sum()), int((d > 0).sum()), p
    )


class Paper1Results(NamedTuple):
    """All experiments of one ``experiment paper1`` run.

    Attributes:
        config: what was run.
        checkpoint: the learned planner's checkpoint.
        calibrations: per table height, the G marker error before and after calibration [px].
        experiments: every experiment, in run order.
        seconds: wall time of the whole run [s].
    """

    config: Paper1Config
    checkpoint: str
    calibrations: dict[float, tuple[float, float]]
    experiments: tuple[Experiment, ...]
    seconds: float

    def select(self, task: str, planner: str = "learned", condition: str = "plain") -> list[Experiment]:
        """The experiments of one task, planner and condition."""
        return [
            e
            for e in self.experiments
            if e.task == task and e.planner == planner and e.condition == condition
        ]

    def statistics(self) -> list[dict[str, Any]]:
        """Mean and standard deviation of the final scores per task, planner and condition."""
        rows = []
        for task in self.config.tasks:
            for planner in PLANNERS:
                for condition in CONDITIONS:
                    chosen = self.select(task, planner, condition)
                    if not chosen:
                        continue
                    truth = np.array([e.truth[-1] for e in chosen])
                    seg = np.array([e.segmented[-1] for e in chosen])
                    rows.append(
                        {
                            "task": task,
                            "planner": planner,
                            "condition": condition,
                            "experiments": len(chosen),
                            "truth_mean": float(np.nanmean(truth)),
                            "truth_std": float(np.nanstd(truth)),
                            "truth_median": float(np.nanmedian(truth)),
                            "segmented_mean": float(np.nanmean(seg)) if np.isfinite(seg).any() else math.nan,
                            "segmented_std": float(np.nanstd(seg)) if np.isfinite(seg).any() else math.nan,
                            "per_height_truth_mean": {
                                f"{h:g}": float(np.nanmean([e.truth[-1] for e in chosen if e.height == h]))
                                for h in self.config.heights
                            },
                        }
                    )
        return rows

    def comparisons(self) -> list[dict[str, Any]]:
        """Learned minus baseline final truth, paired by scene, per task and condition
        (:func:`paired_difference`); empty without the baseline. A scene where either score is
        NaN (every lentil off the table) is left out and counted in ``unpaired``."""
        rows = []
        for task in self.config.tasks:
            for condition in CONDITIONS:
                learned = {e.scene_seed: e.final for e in self.select(task, "learned", condition)}
                baseline = {e.scene_seed: e.final for e in self.select(task, "baseline", condition)}
                common = [s for s in learned if s in baseline]
                seeds = [s for s in common if math.isfinite(learned[s]) and math.isfinite(baseline[s])]
                if not seeds:
                    continue
                pair = paired_difference([learned[s] for s in seeds], [baseline[s] for s in seeds])
                rows.append(
                    {
                        "task": task,
                        "condition": condition,
                        **pair._asdict(),
                        "unpaired": len(common) - len(seeds),
                    }
                )
        return rows


def run_paper1(
    config: Paper1Config, planner: Planner[Any], checkpoint: str = "", progress: bool = True
) -> Paper1Results:
    """Run paper 1's protocol (module docstring) and return every experiment.

    Args:
        config: the protocol's settings.
        planner: the GMM planner (trained on ``config.planner_arm`` demonstrations).
        checkpoint: where the planner came from, for the record.
        progress: show a tqdm bar.
    """
    start = time.perf_counter()
    clean = CleanConfig(
        repetitions=config.repetitions,
        planner_arm=config.planner_arm,
        repeat_when_clean=config.repeat_when_clean,
    )
    robot = ICubArmModel(config.arm)
    planners = PLANNERS if config.baseline else PLANNERS[:1]
    conditions = CONDITIONS if config.distractors else CONDITIONS[:1]
    total = len(config.heights) * config.scenes_per_height * len(config.tasks) * len(planners)
    total *= len(conditions)
    experiments: list[Experiment] = []
    calibrations: dict[float, tuple[float, float]] = {}
    with tqdm(total=total, desc="paper 1 experiments", unit="run", disable=not progress) as bar:
        for j, height in enumerate(config.heights):
            calibration: TableCalibration | None = None
            for task in config.tasks:
                for k in range(config.scenes_per_height):
                    seed = config.scene_seed(j, k)
                    scene = random_table_scene(seed, task, config.arm, height)
                    scene = replace(scene, distractors=())
                    if calibration is None:  # once per height: G is re-calibrated for the arm
                        calibration = calibrate_scene(robot, scene, clean.eye_for(config.arm))
                        calibrations[height] = (
                            float(np.mean(calibration.error_before)),
                            float(np.mean(calibration.error_after)),
                        )
                    for condition in conditions:
                        shown = with_distractors(scene, seed) if condition == "distractors" else scene
                        for name in planners:
                            chosen: Planner[Any] | PathPlanner = (
                                planner if name == "learned" else ScriptedBaseline(shown)
                            )
                            experiments.append(
                                run_experiment(
                                    shown, chosen, calibration, clean, planner_name=name, condition=condition
                                )
                            )
                            bar.set_postfix(task=task, h=f"{height:g}", last=f"{experiments[-1].final:.3g}")
                            bar.update()
    return Paper1Results(config, checkpoint, calibrations, tuple(experiments), time.perf_counter() - start)


# --------------------------------------------------------------------------- figures


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    return plt


def _ylabel(task: str) -> str:
    return "m1: marker area left [%]" if task == "marker" else "m2: lentils to corner o [m]"


def plot_repetitions(results: Paper1Results, task: str, path: Path) -> Path:
    """Mean and standard deviation of the score per repetition, per table height (paper 1 Figs. 7, 9).

    Left: the learned planner (ground truth solid with its standard deviation, segmentation
    dashed); right: the baseline. The marker's axis is logarithmic (symmetric-log below
    0.01 %), as the areas left fall from 100 % to hundredths of a percent.
    """
    plt = _pyplot()
    from matplotlib.lines import Line2D

    planners = [p for p in PLANNERS if results.select(task, p)]
    fig, axes = plt.subplots(1, len(planners), figsize=(5.2 * len(planners), 3.8), sharey=True, squeeze=False)
    colours = plt.get_cmap("viridis")(np.linspace(0.1, 0.8, len(results.config.heights)))
    unit = "%" if task == "marker" else "m"
    for ax, planner in zip(axes[0], planners, strict=True):
        handles: list[Any] = []
        for colour, height in zip(colours, results.config.heights, strict=True):
            chosen = [e for e in results.select(task, planner) if e.height == height]
            if not chosen:
                continue
            truth = np.array([e.truth for e in chosen])
            seg = np.array([e.segmented for e in chosen])
            r = np.arange(truth.shape[1])
            mean, std = np.nanmean(truth, axis=0), np.nanstd(truth, axis=0)
            # the bar below the mean stops at 0: a score cannot be negative
            ax.errorbar(r, mean, (np.minimum(std, mean), std), color=colour, marker="o", capsize=3)
            ax.plot(r, np.nanmean(seg, axis=0), color=colour, ls="--", alpha=0.7)
            handles.append(Line2D([], [], color=colour, marker="o", label=f"h_t = {height:g} m"))
        handles += [
            Line2D([], [], color="k", label="truth, mean +- std"),
            Line2D([], [], color="k", ls="--", alpha=0.7, label="segmented, mean"),
        ]
        if task == "lentils":
            floor = lentil_distance_floor(results.config.arm, results.select(task)[0].run.scene.corner_o)
            if floor > 0:
                ax.axhline(floor, color="grey", ls=":")
                handles.append(Line2D([], [], color="grey", ls=":", label=f"reach floor {floor:.3f} m"))
        ax.axhline(TARGETS[task], color="red", ls=":", lw=1)
        handles.append(Line2D([], [], color="red", ls=":", lw=1, label=f"target < {TARGETS[task]:g} {unit}"))
        if task == "marker":
            ax.set_yscale("symlog", linthresh=0.01)
        else:
            ax.set_ylim(bottom=0.0)
        ax.set_title(f"{planner} planner, {results.config.arm} arm", fontsize=10)
        ax.set_xlabel("repetition (0: before cleaning)")
        ax.grid(alpha=0.3)
        ax.legend(handles=handles, fontsize=7)
    axes[0][0].set_ylabel(_ylabel(task))
    count = len(results.select(task, planners[0])) // max(len(results.config.heights), 1)
    fig.suptitle(
        f"paper 1 {'Fig. 7' if task == 'marker' else 'Fig. 9'}: {task}, mean over the {count} scenes "
        "of each height"
    )
    fig.tight_layout()
    return write_figure_atomic(fig, path, dpi=110)


#: The teacher's demonstration in Figs. 8 and 10 (RGB, 0-255): orange.
TEACHER_RGB8 = (240, 140, 20)


def _teacher_overlay(experiment: Experiment) -> ImageU8:
    """The first repetition's image with the planned (blue), executed (green) and teacher's (orange) paths."""
    import cv2

    first = experiment.run.repetitions[0]
    image = path_overlay(first).copy()
    rng = np.random.default_rng(experiment.scene_seed)
    teacher = demonstrate(experiment.run.scene, rng, OVERLAY_TEACHER).points
    pixels = np.asarray(VIRTUAL_FRAME.table_to_pixels(teacher), dtype=float) * 2
    points = np.round(pixels * 4).astype(np.int32).reshape(-1, 1, 2)
    cv2.polylines(image, [points], False, TEACHER_RGB8, 2, cv2.LINE_AA, shift=2)
    return table_crop(np.asarray(image, dtype=np.uint8), experiment.run.scene)


def plot_top4(results: Paper1Results, task: str, path: Path) -> Path:
    """The 4 best learned experiments against the teacher's demonstration (paper 1 Figs. 8, 10).

    Each column, one scene (learned planner, no distractors): its first virtual image; the
    same with the planned path (blue), the executed one (green) and a demonstration of the
    scene by the shipped model's teacher (orange, :data:`OVERLAY_TEACHER`); the last
    repetition's image with its paths.
    """
    plt = _pyplot()

    best = sorted(results.select(task), key=lambda e: e.final)[:4]
    fig, axes = plt.subplots(3, len(best), figsize=(3.6 * len(best), 8.4), squeeze=False)
    unit = " %" if task == "marker" else " m"
    for column, experiment in enumerate(best):
        first, last = experiment.run.repetitions[0], experiment.run.repetitions[-1]
        view = np.repeat(np.repeat(first.virtual_image, 2, axis=0), 2, axis=1)
        axes[0][column].imshow(table_crop(view, experiment.run.scene))
        axes[0][column].set_title(
            f"h_t {experiment.height:g} m, truth {experiment.truth[0]:.3g} -> {experiment.final:.3g}{unit}"
            f"\nbefore cleaning",
            fontsize=9,
        )
        axes[1][column].imshow(_teacher_overlay(experiment))
        axes[1][column].set_title("repetition 1: paths and the teacher's", fontsize=9)
        axes[2][column].imshow(table_crop(path_overlay(last), experiment.run.scene))
        axes[2][column].set_title(f"repetition {last.number}: its view and paths", fontsize=9)
        for row in axes:
            row[column].set_axis_off()
    fig.legend(
        handles=legend_lines(
            (
                (PLANNED_RGB8, "planned"),
                (EXECUTED_RGB8, "executed"),
                (TEACHER_RGB8, "teacher's demonstration"),
            )
        ),
        loc="lower center",
        ncol=3,
        fontsize=9,
    )
    fig.suptitle(
        f"paper 1 {'Fig. 8' if task == 'marker' else 'Fig. 10'}: the learned planner's best 4 {task} "
        f"experiments (no distractors; truth after {len(best[0].truth) - 1 if best else 0} repetitions)"
    )
    fig.tight_layout(rect=(0.0, 0.04, 1.0, 1.0))
    return write_figure_atomic(fig, path, dpi=110)


def plot_distractors(results: Paper1Results, path: Path) -> Path:
    """The distractor test (paper 1 Fig. 11): an example with distractors, and the final true
    scores with and without them, per task and planner (bars: means; dots: scenes)."""
    plt = _pyplot()
    tasks = [t for t in results.config.tasks if results.select(t, condition="distractors")]
    fig, axes = plt.subplots(1, 1 + len(tasks), figsize=(4.4 * (1 + len(tasks)), 3.8), squeeze=False)
    example = results.select(tasks[0], condition="distractors")[0]
    view = path_overlay(example.run.repetitions[0])
    axes[0][0].imshow(view)
    for distractor, name in zip(example.run.scene.distractors, ("eraser", "red shirt"), strict=False):
        column, row = 2 * np.asarray(VIRTUAL_FRAME.table_to_pixels([distractor.center]), dtype=float)[0]
        if 0 <= row < view.shape[0] and 0 <= column < view.shape[1]:  # in the view
            axes[0][0].annotate(
                name,
                (column, row),
                xytext=(column, max(row - 70, 15)),
                ha="center",
                fontsize=8,
                color="k",
                arrowprops={"arrowstyle": "->", "color": "k"},
                bbox={"boxstyle": "round", "fc": "w", "alpha": 0.8},
            )
    axes[0][0].set_title(
        "the virtual view of a scene with distractors:\nan eraser on the table, a red shirt beside it",
        fontsize=9,
    )
    axes[0][0].set_axis_off()
    rng = np.random.default_rng(0)  # the dots' horizontal jitter only
    for ax, task in zip(axes[0][1:], tasks, strict=True):
        labels: list[str] = []
        means: list[float] = []
        for planner in PLANNERS:
            for condition in CONDITIONS:
                chosen = results.select(task, planner, condition)
                if chosen:
                    finals = np.array([e.final for e in chosen])
                    x = len(labels)
                    labels.append(f"{planner}\n{condition}")
                    means.append(float(np.nanmean(finals)))
                    jitter = rng.uniform(-0.22, 0.22, len(finals))
                    ax.plot(x + jitter, finals, "o", ms=3, color="k", alpha=0.6, zorder=3)
        ax.bar(labels, means, color=["tab:blue", "tab:cyan", "tab:grey", "silver"][: len(means)], zorder=2)
        unit = "%" if task == "marker" else "m"
        ax.axhline(TARGETS[task], color="red", ls=":", lw=1, label=f"target < {TARGETS[task]:g} {unit}")
        if task == "marker":
            ax.set_yscale("symlog", linthresh=0.01)
        ax.set_ylabel(_ylabel(task) + ", truth")
        ax.set_title(f"{task}: after the last repetition", fontsize=9)
        ax.tick_params(axis="x", labelsize=8)
        ax.grid(alpha=0.3, axis="y")
        ax.legend(fontsize=7)
    fig.suptitle("paper 1 Fig. 11: distractors (bars: mean over the scenes; dots: each scene)")
    fig.tight_layout()
    return write_figure_atomic(fig, path, dpi=110)


# --------------------------------------------------------------------------- report


def _signed(value: float) -> str:
    """``value`` to 2 decimals with its sign, 0.00 for what rounds to zero (no -0.00)."""
    text = f"{value:+.2f}"
    return "0.00" if text in ("+0.00", "-0.00") else text


def _format(task: str, mean: float, std: float) -> str:
    if not math.isfinite(mean):
        return "n/a"
    return f"{mean:.1f} +- {std:.1f} %" if task == "marker" else f"{mean:.3f} +- {std:.3f} m"


def markdown_report(results: Paper1Results) -> str:
    """The results table beside paper 1's numbers and the targets, as markdown."""
    cfg = results.config
    lines = [
        "# Paper 1 experiments in simulation (section IV-B)",
        "",
        f"{cfg.arm} arm with a planner trained on {cfg.planner_arm}-arm demonstrations "
        f"(`{results.checkpoint}`); G re-calibrated for the {cfg.arm} arm at each height; "
        f"{cfg.scenes_per_height} scenes per task and height at h_t = "
        f"{', '.join(f'{h:g}' for h in cfg.heights)} m; {cfg.repetitions} repetitions each; seed {cfg.seed}.",
        (
            "A table the segmentation sees as clean is wiped again along the paths planned so far, "
            "in turn, by both planners."
            if cfg.repeat_when_clean
            else "The planners are asked on every repetition, even when the table looks clean."
        ),
        "Scores after the last repetition, mean +- std over the experiments. Truth: the simulator "
        "(marker ink-weighted); segmented: the paper's measurement from the virtual image.",
        "",
        "The target applies to the mean; 'meets' says whether the truth's and the segmented mean meet it.",
        "",
        "| task | planner | condition | n | truth | truth median | segmented | paper 1 | target "
        "| meets (truth / segmented) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for row in results.statistics():
        task = row["task"]
        paper = _format(task, *PAPER1_RESULTS[task])
        target = f"< {TARGETS[task]:g} %" if task == "marker" else f"< {TARGETS[task]:g} m"
        median = f"{row['truth_median']:.2f} %" if task == "marker" else f"{row['truth_median']:.3f} m"
        meets = " / ".join(
            "n/a" if not math.isfinite(v) else ("yes" if v < TARGETS[task] else "no")
            for v in (row["truth_mean"], row["segmented_mean"])
        )
        lines.append(
            f"| {task} | {row['planner']} | {row['condition']} | {row['experiments']} | "
            f"{_format(task, row['truth_mean'], row['truth_std'])} | {median} | "
            f"{_format(task, row['segmented_mean'], row['segmented_std'])} | {paper} | {target} | {meets} |"
        )
    comparisons = results.comparisons()
    if comparisons:
        lines += [
            "",
            "Learned minus baseline, final truth paired over the same scenes (negative: the learned "
            "planner left less; target: it at least matches the baseline, a mean difference <= 0):",
            "",
            "| task | condition | n | mean difference | 95 % interval | learned better / tied / worse "
            "| Wilcoxon p | matches? |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for row in comparisons:
            unit, scale = ("points", 1.0) if row["task"] == "marker" else ("cm", 100.0)
            low, high = row["ci95"]
            interval = (
                "n/a" if not math.isfinite(low) else f"{_signed(low * scale)} to {_signed(high * scale)}"
            )
            p_value = row["wilcoxon_p"]
            p = "n/a" if not math.isfinite(p_value) else "< 0.001" if p_value < 1e-3 else f"{p_value:.3f}"
            lines.append(
                f"| {row['task']} | {row['condition']} | {row['scenes']} | "
                f"{_signed(row['mean'] * scale)} {unit} | {interval} | "
                f"{row['better']} / {row['tied']} / {row['worse']} | {p} | "
                f"{'yes' if row['mean'] <= 0 else 'no'} |"
            )
    lines += ["", "Final truth per table height (learned, plain):", ""]
    for row in results.statistics():
        if row["planner"] == "learned" and row["condition"] == "plain":
            unit = " %" if row["task"] == "marker" else " m"
            per = ", ".join(f"{h} m: {v:.3g}{unit}" for h, v in row["per_height_truth_mean"].items())
            lines.append(f"- {row['task']}: {per}")
    if cfg.repeat_when_clean:
        lines += ["", "Repetitions that repeated an earlier path on a table that looked clean (plain):", ""]
        for task in cfg.tasks:
            for planner in PLANNERS:
                reps = [r for e in results.select(task, planner) for r in e.run.repetitions]
                if reps:
                    count = sum(r.repeated for r in reps)
                    lines.append(f"- {task}, {planner}: {count} of {len(reps)}")
    if "lentils" in cfg.tasks and results.select("lentils"):
        corner = results.select("lentils")[0].run.scene.corner_o
        floor = lentil_distance_floor(cfg.arm, corner)
        where = (
            f"lies beyond the reach band (x <= {ICUB_REACH_X[1]:g} m); a lentil pushed to the band's "
            f"corner ends {floor:.3f} m from o, the floor of m2 here."
            if floor > 0
            else f"is within the sponge's reach (band x <= {ICUB_REACH_X[1]:g} m): the floor of m2 here is 0."
        )
        lines += ["", f"Lentils: corner o = ({corner[0]:.3f}, {corner[1]:.3f}) m {where}"]
    lines += [
        "",
        "Calibration marker error before -> after G, per height: "
        + ", ".join(f"{h:g} m: {b:.1f} -> {a:.1f} px" for h, (b, a) in results.calibrations.items()),
        "",
        f"Run time: {results.seconds:.0f} s for {len(results.experiments)} experiments.",
        "",
    ]
    return "\n".join(lines)


def write_paper1_outputs(results: Paper1Results, out: str | Path) -> list[Path]:
    """Write ``report.md``, ``results.json`` and the figures into ``out``; returns the files."""
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for task in results.config.tasks:
        if results.select(task):
            fig = "fig7_marker" if task == "marker" else "fig9_lentils"
            written.append(plot_repetitions(results, task, folder / f"{fig}_repetitions.png"))
            top = "fig8_marker" if task == "marker" else "fig10_lentils"
            written.append(plot_top4(results, task, folder / f"{top}_top4.png"))
    if results.config.distractors:
        written.append(plot_distractors(results, folder / "fig11_distractors.png"))
    write_text_atomic(folder / "report.md", markdown_report(results))
    written.append(folder / "report.md")
    record = {
        "config": {
            **{k: v for k, v in vars(results.config).items() if k not in ("heights", "tasks")},
            "heights": list(results.config.heights),
            "tasks": list(results.config.tasks),
        },
        "checkpoint": results.checkpoint,
        "calibration_error_px": {f"{h:g}": list(v) for h, v in results.calibrations.items()},
        "statistics": results.statistics(),
        "comparisons": [
            {
                **row,
                "ci95": [v if math.isfinite(v) else None for v in row["ci95"]],
                "wilcoxon_p": row["wilcoxon_p"] if math.isfinite(row["wilcoxon_p"]) else None,
            }
            for row in results.comparisons()
        ],
        "experiments": [e.summary() for e in results.experiments],
        "seconds": round(results.seconds, 1),
    }
    write_text_atomic(
        folder / "results.json", json.dumps(record, indent=2, allow_nan=False, default=_json_value)
    )
    written.append(folder / "results.json")
    return written


def _json_value(value: object) -> object:
    raise TypeError(f"not JSON: {value!r}")


# --------------------------------------------------------------------------- command line


def add_experiment_paper1_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``tableclean experiment paper1``."""
    parser.add_argument("--checkpoint", help=f"GMM planner (default {DEFAULT_GMM_CHECKPOINT.name}, shipped)")
    parser.add_argument(
        "--arm", choices=ARMS, default="left", help="arm that cleans (default left, as paper 1)"
    )
    parser.add_argument("--scenes", type=int, default=5, help="experiments per task and height (default 5)")
    parser.add_argument("--reps", type=int, default=5, help="repetitions per experiment (default 5)")
    parser.add_argument(
        "--heights",
        type=float,
        nargs="+",
        default=list(PAPER1_HEIGHTS),
        help="table heights h_t [m] (default -0.05 -0.10 -0.15, as paper 1)",
    )
    parser.add_argument(
        "--tasks", nargs="+", choices=TASKS, default=list(TASKS), help="marker and/or lentils (default both)"
    )
    parser.add_argument("--seed", type=int, default=0, help="experiment seed (default 0)")
    parser.add_argument("--no-baseline", action="store_true", help="skip the segment-then-script baseline")
    parser.add_argument("--no-distractors", action="store_true", help="skip the Fig. 11 distractor test")
    add_replan_argument(parser)
    parser.add_argument("--quick", action="store_true", help="1 scene per task at -0.10 m, 2 repetitions")
    parser.add_argument("--out", default="out/experiment_paper1", help="output folder")
    parser.add_argument("--json", action="store_true", help="print the statistics as JSON")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def paper1_config_from_args(args: argparse.Namespace) -> Paper1Config:
    """The :class:`Paper1Config` of parsed ``experiment paper1`` options (``--quick`` shrinks it)."""
    quick = bool(args.quick)
    for height in args.heights:
        if not math.isfinite(height):
            raise TrajectoryInputError(f"table heights must be finite; got {height!r}")
        check_table_height(height)  # all of them before the first runs
    return Paper1Config(
        scenes_per_height=1 if quick else args.scenes,
        repetitions=2 if quick else args.reps,
        heights=(-0.10,) if quick else tuple(args.heights),
        tasks=tuple(args.tasks),
        arm=args.arm,
        seed=args.seed,
        baseline=not args.no_baseline,
        distractors=not args.no_distractors,
        repeat_when_clean=not args.replan_when_clean,
    )


def run_experiment_paper1(args: argparse.Namespace) -> int:
    """``tableclean experiment paper1``: run, write the outputs, print the table."""
    config = paper1_config_from_args(args)
    check_output_folder(args.out)
    planner = load_planner_of_kind(args.checkpoint, "gmm", DEFAULT_GMM_CHECKPOINT)
    checkpoint = str(args.checkpoint or DEFAULT_GMM_CHECKPOINT.relative_to(DEFAULT_GMM_CHECKPOINT.parents[1]))
    results = run_paper1(config, planner, checkpoint, progress=not args.no_progress)
    written = write_paper1_outputs(results, args.out)
    if args.json:
        print(json.dumps({"statistics": results.statistics(), "files": [str(p) for p in written]}, indent=2))
        return 0
    print(markdown_report(results))
    print("wrote " + ", ".join(str(p) for p in written))
    return 0
