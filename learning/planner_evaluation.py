r"""Evaluation of trained planners as the papers report them: MAE, Table I, forcing terms, figures.

**GMM planner** (paper 1, IV-A). The mean absolute error between the planned trajectory
mu(n) and the demonstration T(n), MAE = mean over the N = 200 points and both coordinates of
|mu(n) - T(n)| [m], the measure of paper 1 Fig. 6 (3 cm train, 7 cm test after 250 epochs;
reported in cm). :func:`evaluate_gmm` also gives the mean point distance, mean over n of
||mu(n) - T(n)|| [m], the measure the simulated teacher's spread is stated in
(``tableclean.sim.wipe_teacher``). Here both come from eval-mode passes over the stored
images, without augmentation, each planned told its demo's task as the closed loop is, so
train and test are measured alike (the training log's train MAE is over augmented images
with dropout on). :func:`plot_gmm_examples` draws planned (blue) and demonstrated (green)
paths over the virtual images, as paper 1 Fig. 5.

**Deep-DMP planner** (paper 2, IV-C). The soft-argmax position, rescaled from [-1, 1) to
[0, 200) px with pixel centres on integer coordinates (``ddmp_planner.position_to_px``, the
convention of the sets' ``object_px``), against the object's centre in the image: the mean
absolute error [px] in the horizontal (column) and vertical (row) directions separately, and
the accuracy of paper 2 eq. 5, Accuracy = (1 - error / 200 px) x 100 [%], laid out as Table I by
:func:`format_table_i`. The forcing terms are compared with the TP-DMP teacher's (paper 2
Fig. 9b, :func:`plot_forcing_terms`) by a normalised RMS per DoF,
NRMS_d = sqrt(mean over motions and samples of (F_d - F^TP_d)^2) / (max F^TP_d - min F^TP_d),
the RMS error as a fraction of the range the teacher's forcing term spans on the evaluated
motions.

Every function takes arrays (or a :class:`~tableclean.learning.demo_dataset.DemoDataset`) and
a loaded planner; nothing here depends on the simulated world.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import torch
from numpy.typing import ArrayLike, NDArray

from tableclean.errors import LearningInputError
from tableclean.learning.augmentation import VIRTUAL_ORIGIN_M, VIRTUAL_PX_PER_M
from tableclean.learning.ddmp_planner import DDMP_IMAGE_SHAPE, DdmpPlanner, position_to_px
from tableclean.learning.demo_dataset import DemoDataset, SplitName, SweepDemo, WipeDemo
from tableclean.learning.gmm_planner import GMM_IMAGE_SHAPE, GMM_TRAJECTORY_POINTS, GmmPlanner
from tableclean.learning.planner import Planner, PlanOptions, check_images

FloatArray = NDArray[np.float64]

#: Reference length of paper 2 eq. 5: the 200 x 200 reduced feature map [px].
EQ5_REFERENCE_PX = 200.0
#: Images per forward pass in the evaluations (bounds memory, not results).
EVAL_BATCH = 64


class GmmEvaluation(NamedTuple):
    """The GMM planner on M demonstrations.

    Attributes:
        planned: (M, 200, 2) planned trajectories mu(n) (x, y) [m].
        mae_m: (M,) per-demonstration MAE, mean over points and coordinates of |mu - T| [m].
        distance_m: (M,) per-demonstration mean point distance, mean over n of ||mu - T|| [m].
    """

    planned: FloatArray
    mae_m: FloatArray
    distance_m: FloatArray

    @property
    def mae(self) -> float:
        """MAE over all M demonstrations [m] (paper 1's measure)."""
        return float(self.mae_m.mean())

    @property
    def distance(self) -> float:
        """Mean point distance over all M demonstrations [m]."""
        return float(self.distance_m.mean())


class PositionAccuracy(NamedTuple):
    """Soft-argmax position errors of paper 2 Table I on M images.

    Attributes:
        error_px: (2,) mean absolute error [px], (horizontal = column, vertical = row).
        accuracy_pct: (2,) paper 2 eq. 5, (1 - error / 200 px) x 100 [%], same order.
        images: M, the images measured.
    """

    error_px: FloatArray
    accuracy_pct: FloatArray
    images: int


class DdmpEvaluation(NamedTuple):
    """The Deep-DMP planner on M motions.

    Attributes:
        position_px: (M, 2) predicted soft-argmax position (column, row) [px].
        position: the errors and eq. 5 accuracies against the true centres.
        forcing_terms: (M, N, 3) predicted forcing terms (x [m], y [m], yaw [rad]) at the
            teacher's clock samples, or None when no teacher forcing terms were given.
        forcing_nrms: (3,) normalised RMS against the teacher per DoF (x, y, yaw) [-], or None.
    """

    position_px: FloatArray
    position: PositionAccuracy
    forcing_terms: FloatArray | None
    forcing_nrms: FloatArray | None


def _array(name: str, value: ArrayLike, shape: tuple[int | None, ...]) -> FloatArray:
    array = np.asarray(value, dtype=np.float64)
    if array.ndim != len(shape) or any(
        w is not None and s != w for s, w in zip(array.shape, shape, strict=True)
    ):
        want = tuple("M" if w is None else w for w in shape)
        raise LearningInputError(f"{name}: expected shape {want}, got {array.shape}.")
    if not np.all(np.isfinite(array)):
        raise LearningInputError(f"{name}: holds NaN or infinite values.")
    return array


def trajectory_mae(planned: ArrayLike, demonstrated: ArrayLike) -> FloatArray:
    """Per-trajectory MAE of paper 1: mean over points and coordinates of |mu(n) - T(n)|.

    Args:
        planned: (M, N, 2) trajectories [m].
        demonstrated: (M, N, 2) trajectories [m].

    Returns:
        (M,) MAE [m].

    Raises:
        LearningInputError: shapes differ or values are not finite.
    """
    a = _array("planned", planned, (None, None, 2))
    b = _array("demonstrated", demonstrated, a.shape)
    return np.asarray(np.abs(a - b).mean(axis=(1, 2)))


def mean_point_distance(planned: ArrayLike, demonstrated: ArrayLike) -> FloatArray:
    """Per-trajectory mean point distance: mean over n of ||a(n) - b(n)|| (Euclidean).

    Args:
        planned: (M, N, 2) trajectories [m].
        demonstrated: (M, N, 2) trajectories [m].

    Returns:
        (M,) mean point distance [m].

    Raises:
        LearningInputError: shapes differ or values are not finite.
    """
    a = _array("planned", planned, (None, None, 2))
    b = _array("demonstrated", demonstrated, a.shape)
    return np.asarray(np.linalg.norm(a - b, axis=-1).mean(axis=1))


def path_spread(paths: ArrayLike) -> FloatArray:
    """Per-trajectory spread: the RMS distance of its points from its own centroid.

    A planner that averages demonstrations which disagree (a wipe started at either end of
    like stains) plans a path huddled at the stain's centre: on small stains its MAE is
    still about 2 cm, but its spread is a fraction of the demonstrations'.

    Args:
        paths: (M, N, 2) trajectories [m].

    Returns:
        (M,) spread [m].

    Raises:
        LearningInputError: not (M, N, 2) or values not finite.
    """
    a = _array("paths", paths, (None, None, 2))
    return np.asarray(np.sqrt(((a - a.mean(axis=1, keepdims=True)) ** 2).sum(axis=-1).mean(axis=1)))


def path_length(paths: ArrayLike) -> FloatArray:
    """Per-trajectory length: the sum of its segments' lengths.

    The spread (:func:`path_spread`) can miss a planner that keeps a wipe's extent but draws
    fewer strokes: one stroke along the middle of a stain has nearly the spread of three
    strokes that cover it, and a third of their length.

    Args:
        paths: (M, N, 2) trajectories [m].

    Returns:
        (M,) length [m].

    Raises:
        LearningInputError: not (M, N, 2) or values not finite.
    """
    a = _array("paths", paths, (None, None, 2))
    return np.asarray(np.linalg.norm(np.diff(a, axis=1), axis=-1).sum(axis=1))


def _batches(count: int, size: int) -> list[slice]:
    return [slice(start, min(start + size, count)) for start in range(0, count, size)]


def uncovered(planned: ArrayLike, demonstrated: ArrayLike) -> FloatArray:
    """Per-trajectory mean over the demonstrated points of the squared distance to the nearest
    planned point [m^2], whatever the timing: the parts of the demo a plan leaves out
    (:func:`~tableclean.learning.trajectory_loss.coverage_loss` times its scale squared).

    A plan that passes over every demonstrated point scores 0 even if it takes longer; a
    wipe drawn at half its demo's size leaves the stroke ends out.

    Args:
        planned: (M, N, 2) trajectories [m].
        demonstrated: (M, K, 2) trajectories [m].

    Returns:
        (M,) mean squared distance [m^2].
    """
    a = _array("planned", planned, (None, None, 2))
    b = _array("demonstrated", demonstrated, (a.shape[0], None, 2))
    out = np.empty(len(a))
    for part in _batches(len(a), 64):  # (64, K, N) distances at a time: bounded memory
        squared = ((b[part, :, None, :] - a[part, None, :, :]) ** 2).sum(axis=-1)
        out[part] = squared.min(axis=2).mean(axis=1)
    return out


def evaluate_gmm(
    planner: GmmPlanner,
    images: ArrayLike,
    trajectories: ArrayLike,
    tasks: Sequence[str] | None = None,
) -> GmmEvaluation:
    """Plan every image with the GMM planner and measure it against the demonstrations.

    Args:
        planner: a loaded planner (eval mode).
        images: (M, 240, 320, 3) uint8 virtual images.
        trajectories: (M, 200, 2) demonstrated hand paths [m].
        tasks: each demo's task (``"wipe-marker"`` or ``"wipe-lentils"``), passed as
            ``PlanOptions.task`` as the closed loop passes it (a planner whose sets of outputs
            are split by task plans with that task's); None plans from the images alone.

    Returns:
        GmmEvaluation with the planned paths, per-demo MAE and mean point distance.

    Raises:
        ImageFormatError: bad images.
        LearningInputError: trajectories of the wrong shape, or a count of images or tasks that
            differs from the trajectories'.
    """
    frames = np.asarray(images)
    paths = _array("trajectories", trajectories, (None, GMM_TRAJECTORY_POINTS, 2))
    if frames.ndim != 4 or frames.shape[1:] != GMM_IMAGE_SHAPE or frames.shape[0] != paths.shape[0]:
        raise LearningInputError(
            f"images: expected ({paths.shape[0]}, 240, 320, 3) (one per trajectory), got {frames.shape}."
        )
    if paths.shape[0] == 0:
        raise LearningInputError("images: expected at least one demonstration, got none.")
    if tasks is not None and len(tasks) != paths.shape[0]:
        raise LearningInputError(f"tasks: expected {paths.shape[0]} (one per trajectory), got {len(tasks)}.")
    told = [None] * len(paths) if tasks is None else list(tasks)
    planned = np.empty(paths.shape)
    for task in dict.fromkeys(told):  # one batched pass per task, in order of first appearance
        rows = np.flatnonzero([each == task for each in told])
        for part in _batches(len(rows), EVAL_BATCH):
            chosen = rows[part]
            planned[chosen] = planner.plan_many(frames[chosen], PlanOptions(task=task)).trajectory
    return GmmEvaluation(planned, trajectory_mae(planned, paths), mean_point_distance(planned, paths))


def position_accuracy(
    predicted_px: ArrayLike, true_px: ArrayLike, reference_px: float = EQ5_REFERENCE_PX
) -> PositionAccuracy:
    """Paper 2 Table I: mean absolute position error per direction and the eq. 5 accuracy.

    Args:
        predicted_px: (M, 2) predicted positions (column, row) [px].
        true_px: (M, 2) true positions (column, row) [px].
        reference_px: the reference length of eq. 5 [px] (200, the feature map's side).

    Returns:
        PositionAccuracy: errors (horizontal, vertical) [px] and accuracies [%].

    Raises:
        LearningInputError: shapes differ, no positions, or non-finite values.
    """
    predicted = _array("predicted_px", predicted_px, (None, 2))
    truth = _array("true_px", true_px, predicted.shape)
    if predicted.shape[0] == 0:
        raise LearningInputError("predicted_px: expected at least one position, got none.")
    error = np.abs(predicted - truth).mean(axis=0)
    return PositionAccuracy(error, (1.0 - error / reference_px) * 100.0, predicted.shape[0])


def forcing_nrms(predicted: ArrayLike, teacher: ArrayLike) -> FloatArray:
    """Normalised RMS of forcing terms against the teacher's, per DoF (module docstring).

    Args:
        predicted: (M, N, D) predicted forcing terms.
        teacher: (M, N, D) the TP-DMP teacher's forcing terms at the same clock samples.

    Returns:
        (D,) RMS error / (max - min of the teacher's forcing term) per DoF [-].

    Raises:
        LearningInputError: shapes differ or values are not finite.
    """
    f = _array("predicted", predicted, (None, None, None))
    g = _array("teacher", teacher, f.shape)
    rms = np.sqrt(np.square(f - g).mean(axis=(0, 1)))
    span = g.max(axis=(0, 1)) - g.min(axis=(0, 1))
    return np.asarray(rms / np.maximum(span, 1e-12))  # a constant teacher DoF: absolute RMS / 1e-12


@torch.no_grad()
def evaluate_ddmp(
    planner: DdmpPlanner,
    images: ArrayLike,
    object_px: ArrayLike,
    clock: ArrayLike | None = None,
    teacher_forcing: ArrayLike | None = None,
) -> DdmpEvaluation:
    """Soft-argmax positions (paper 2 Table I) and, with a teacher, forcing terms (Fig. 9b).

    The forcing terms are predicted at the teacher's own clock samples, so sample n of both
    is the same instant; the convolutions run once per image (``DdmpNetwork.forward``).

    Args:
        planner: a loaded planner (eval mode).
        images: (M, 200, 200, 3) uint8 camera images.
        object_px: (M, 2) true object centres (column, row) [px].
        clock: (M, N) the teacher's clock samples s, with ``teacher_forcing``.
        teacher_forcing: (M, N, 3) the TP-DMP's forcing terms; None skips the forcing terms.

    Returns:
        DdmpEvaluation.

    Raises:
        ImageFormatError: bad images.
        LearningInputError: inconsistent shapes, or only one of ``clock`` and ``teacher_forcing``.
    """
    frames = np.asarray(images)
    truth = _array("object_px", object_px, (None, 2))
    if frames.ndim != 4 or frames.shape[1:] != DDMP_IMAGE_SHAPE or frames.shape[0] != truth.shape[0]:
        raise LearningInputError(
            f"images: expected ({truth.shape[0]}, 200, 200, 3) (one per position), got {frames.shape}."
        )
    if (clock is None) != (teacher_forcing is None):
        raise LearningInputError("clock and teacher_forcing: give both or neither.")
    s = None if clock is None else _array("clock", clock, (truth.shape[0], None))
    teacher = (
        None
        if teacher_forcing is None or s is None
        else _array("teacher_forcing", teacher_forcing, (truth.shape[0], s.shape[1], 3))
    )
    network = planner.network
    positions, forcing = [], []
    for part in _batches(len(frames), EVAL_BATCH):
        batch = check_images(frames[part], DDMP_IMAGE_SHAPE, batched=True)
        position = network.position(batch)
        positions.append(position.double())
        if s is not None:
            forcing.append(network.forcing(position, torch.as_tensor(s[part], dtype=torch.float32)).double())
    predicted_px = position_to_px(torch.cat(positions)).numpy()
    predicted = torch.cat(forcing).numpy() if forcing else None
    nrms = None if predicted is None or teacher is None else forcing_nrms(predicted, teacher)
    return DdmpEvaluation(predicted_px, position_accuracy(predicted_px, truth), predicted, nrms)


def load_split(dataset: DemoDataset[Any], split: SplitName, fields: Sequence[str]) -> dict[str, NDArray[Any]]:
    """Stack some arrays of every demo of a split.

    Args:
        dataset: a wipe or sweep set.
        split: ``"train"``, ``"test"`` or ``"all"``.
        fields: array fields of the set's kind (``("virtual_image", "trajectory")``, ...).

    Returns:
        field -> (M, ...) stacked arrays, in the split's demo order.

    Raises:
        DatasetError: an unsplit set, an empty split, or an unreadable demo.
    """
    dataset.require_demos(split)
    indices = dataset.split(split)
    rows = [dataset.read_fields(int(i), fields) for i in indices]
    return {name: np.stack([row[name] for row in rows]) for name in fields}


def gmm_split_metrics(planner: GmmPlanner, dataset: DemoDataset[WipeDemo], split: SplitName) -> GmmEvaluation:
    """:func:`evaluate_gmm` on a split of a wipe set (stored images, no augmentation), each demo
    planned told its task."""
    arrays = load_split(dataset, split, ("virtual_image", "trajectory"))
    every = dataset.tasks()
    return evaluate_gmm(
        planner, arrays["virtual_image"], arrays["trajectory"], [every[int(i)] for i in dataset.split(split)]
    )


def ddmp_split_metrics(
    planner: DdmpPlanner, dataset: DemoDataset[SweepDemo], split: SplitName
) -> DdmpEvaluation:
    """:func:`evaluate_ddmp` on a split of a sweep set, marker positions and teacher forcing terms."""
    arrays = load_split(dataset, split, ("image", "object_px", "clock", "forcing_terms"))
    return evaluate_ddmp(
        planner, arrays["image"], arrays["object_px"], arrays["clock"], arrays["forcing_terms"]
    )


def summary_metrics(
    planner: Planner[Any],
    dataset: DemoDataset[Any],
    splits: Sequence[SplitName] = ("train", "test"),
) -> dict[str, float]:
    """Flat metrics of a planner on splits of its kind of set, keyed ``<split>_<metric>``.

    GMM (wipe set): ``mae_m`` and ``distance_m`` [m] per split, and ``mean_path_mae_m``, the
    MAE of the mean trajectory of the split itself (the constant plan a network must beat).
    D-DMP (sweep set): ``error_h_px``, ``error_v_px`` [px], ``accuracy_h_pct``,
    ``accuracy_v_pct`` [%] (paper 2 Table I, marker) and ``forcing_nrms_x``, ``_y``,
    ``_yaw``, ``_max`` [-] against the TP-DMP forcing terms stored in the set.

    Args:
        planner: a loaded planner.
        dataset: a wipe set for a GMM planner, a sweep set for a D-DMP planner.
        splits: ``"train"``, ``"test"`` and/or ``"all"`` (a whole validation set).

    Returns:
        metric name -> value.

    Raises:
        LearningInputError: a planner of one kind with a set of the other.
        DatasetError: an unsplit set or an unreadable demo.
    """
    metrics: dict[str, float] = {}
    for split in splits:
        if isinstance(planner, GmmPlanner) and dataset.demo_type is WipeDemo:
            gmm = gmm_split_metrics(planner, dataset, split)
            paths = load_split(dataset, split, ("trajectory",))["trajectory"]
            mean_path = np.broadcast_to(paths.mean(axis=0), paths.shape)
            metrics[f"{split}_mae_m"] = gmm.mae
            metrics[f"{split}_distance_m"] = gmm.distance
            metrics[f"{split}_mean_path_mae_m"] = float(trajectory_mae(mean_path, paths).mean())
        elif isinstance(planner, DdmpPlanner) and dataset.demo_type is SweepDemo:
            ddmp = ddmp_split_metrics(planner, dataset, split)
            (h, v), (ah, av) = ddmp.position.error_px, ddmp.position.accuracy_pct
            metrics.update(
                {
                    f"{split}_error_h_px": float(h),
                    f"{split}_error_v_px": float(v),
                    f"{split}_accuracy_h_pct": float(ah),
                    f"{split}_accuracy_v_pct": float(av),
                }
            )
            if ddmp.forcing_nrms is not None:
                for name, value in zip(("x", "y", "yaw"), ddmp.forcing_nrms, strict=True):
                    metrics[f"{split}_forcing_nrms_{name}"] = float(value)
                metrics[f"{split}_forcing_nrms_max"] = float(ddmp.forcing_nrms.max())
        else:
            raise LearningInputError(
                f"dataset: a {planner.kind} planner needs a {'wipe' if planner.kind == 'gmm' else 'sweep'} "
                f"set, got a {dataset.kind} set ({dataset.path})."
            )
    return metrics


def format_table_i(table: Mapping[str, Mapping[str, PositionAccuracy]]) -> str:
    """Paper 2 Table I as text: rows (set x {Error, Accuracy}), columns (object x direction).

    Args:
        table: set name (``"Training"``, ``"Validation"``) -> object name (``"Marker"``,
            ``"Real objects"``) -> :class:`PositionAccuracy`. Every set needs the same objects.

    Returns:
        The table, errors in px and accuracies in %, with the image counts under it.

    Raises:
        LearningInputError: an empty table, or sets with different objects.
    """
    if not table:
        raise LearningInputError("table: expected at least one set, got none.")
    objects = list(next(iter(table.values())))
    if not objects or any(list(row) != objects for row in table.values()):
        raise LearningInputError(
            f"table: every set needs the same objects, got {[list(r) for r in table.values()]}."
        )
    width = 12
    head = " " * 26 + "".join(f"{name:<{2 * width}}" for name in objects)
    sub = " " * 26 + "".join(f"{'horizontal':<{width}}{'vertical':<{width}}" for _ in objects)
    lines = [head.rstrip(), sub.rstrip()]
    counts = []
    for set_name, row in table.items():
        for label, key in (("Error [px]", "error_px"), ("Accuracy [%]", "accuracy_pct")):
            cells = "".join(f"{v:<{width}.2f}" for name in objects for v in getattr(row[name], key))
            lines.append(f"{set_name if key == 'error_px' else '':<12}{label:<14}{cells}".rstrip())
        counts.append(f"{set_name}: " + ", ".join(f"{name} {row[name].images}" for name in objects))
    lines.append("images: " + "; ".join(counts))
    return "\n".join(lines)


def table_to_virtual_px(points: ArrayLike) -> FloatArray:
    """Table points (x, y) [m] in frame O -> virtual-image (column, row) [px] (paper 1 eq. 3).

    (column, row) = ((y + 2/3) h, (x + 1) h) with h = 240 px/m.

    Args:
        points: (..., 2) points (x, y) [m].

    Returns:
        (..., 2) pixel coordinates (column, row) [px].
    """
    p = np.asarray(points, dtype=np.float64)
    return np.stack(
        [
            (p[..., 1] + VIRTUAL_ORIGIN_M[1]) * VIRTUAL_PX_PER_M,
            (p[..., 0] + VIRTUAL_ORIGIN_M[0]) * VIRTUAL_PX_PER_M,
        ],
        axis=-1,
    )


def _save(figure: Any, path: str | os.PathLike[str]) -> Path:
    from matplotlib import pyplot as plt

    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    temporary = target.parent / f".{target.stem}.tmp-{os.getpid()}.png"
    try:
        figure.savefig(temporary, dpi=100)
        os.replace(temporary, target)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise
    finally:
        plt.close(figure)
    return target


def plot_gmm_examples(
    images: ArrayLike,
    planned: ArrayLike,
    demonstrated: ArrayLike,
    path: str | os.PathLike[str],
    titles: Sequence[str] | None = None,
) -> Path:
    """Planned (blue) and demonstrated (green) paths over their virtual images (paper 1 Fig. 5).

    Args:
        images: (M, 240, 320, 3) uint8 virtual images, M >= 1 (up to 3 per row in the figure).
        planned: (M, 200, 2) planned paths (x, y) [m].
        demonstrated: (M, 200, 2) demonstrated paths (x, y) [m].
        path: the PNG to write (atomically).
        titles: M panel titles, or None.

    Returns:
        The path written.

    Raises:
        LearningInputError: inconsistent shapes or titles.
    """
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    frames = np.asarray(images)
    mu = _array("planned", planned, (frames.shape[0], None, 2))
    demo = _array("demonstrated", demonstrated, mu.shape)
    if frames.ndim != 4 or frames.shape[1:] != GMM_IMAGE_SHAPE or frames.shape[0] < 1:
        raise LearningInputError(f"images: expected (M >= 1, 240, 320, 3), got {frames.shape}.")
    if titles is not None and len(titles) != frames.shape[0]:
        raise LearningInputError(f"titles: expected {frames.shape[0]}, got {len(titles)}.")
    count = frames.shape[0]
    columns = min(3, count)
    rows = -(-count // columns)
    figure, axes = plt.subplots(rows, columns, figsize=(4.2 * columns, 3.7 * rows), squeeze=False)
    for k, axis in enumerate(axes.flat):
        axis.axis("off")
        if k >= count:
            continue
        axis.imshow(frames[k])
        for trajectory, colour, label in (
            (demo[k], "tab:green", "demonstrated"),
            (mu[k], "tab:blue", "planned"),
        ):
            px = table_to_virtual_px(trajectory)
            axis.plot(px[:, 0], px[:, 1], "-", color=colour, lw=1.6, label=label)
            axis.plot(px[0, 0], px[0, 1], "o", color=colour, ms=4)
        axis.set_xlim(0, GMM_IMAGE_SHAPE[1])
        axis.set_ylim(GMM_IMAGE_SHAPE[0], 0)
        if titles is not None:
            axis.set_title(titles[k], fontsize=9)
    axes.flat[0].legend(loc="lower left", fontsize=8)
    figure.suptitle("GMM planner: planned (blue) and demonstrated (green) paths; dots mark the start")
    figure.tight_layout()
    return _save(figure, path)


def plot_forcing_terms(
    clock: ArrayLike, predicted: ArrayLike, teacher: ArrayLike, path: str | os.PathLike[str]
) -> Path:
    """Forcing terms of the D-DMP against the TP-DMP teacher over time (paper 2 Fig. 9b).

    One panel per DoF (x, y, yaw); each motion is one colour, the D-DMP solid and the TP-DMP
    dashed, over the sample index.

    Args:
        clock: (M, N) clock samples s (only their count is used for the axis).
        predicted: (M, N, 3) D-DMP forcing terms (x [m], y [m], yaw [rad]).
        teacher: (M, N, 3) the TP-DMP's.
        path: the PNG to write (atomically).

    Returns:
        The path written.

    Raises:
        LearningInputError: inconsistent shapes.
    """
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    s = _array("clock", clock, (None, None))
    f = _array("predicted", predicted, (s.shape[0], s.shape[1], 3))
    g = _array("teacher", teacher, f.shape)
    steps = np.arange(s.shape[1])
    figure, axes = plt.subplots(1, 3, figsize=(13, 3.6))
    colours = plt.get_cmap("tab10")
    for d, (axis, name) in enumerate(zip(axes, ("x [m]", "y [m]", "yaw [rad]"), strict=True)):
        for m in range(f.shape[0]):
            axis.plot(
                steps, f[m, :, d], "-", color=colours(m % 10), lw=1.4, label="D-DMP" if m == 0 else None
            )
            axis.plot(
                steps, g[m, :, d], "--", color=colours(m % 10), lw=1.0, label="TP-DMP" if m == 0 else None
            )
        axis.set_xlabel("time step")
        axis.set_ylabel(f"forcing term {name}")
        axis.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    figure.suptitle("Forcing terms: D-DMP (solid) and TP-DMP teacher (dashed), as paper 2 Fig. 9b")
    figure.tight_layout()
    return _save(figure, path)
