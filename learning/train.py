r"""Training of both planners: ``tableclean train``, ``python -m tableclean.learning.train``, torchrun.

**GMM planner** (paper 1, III-C): Adam (learning rate a setting, 1e-3 by default; paper 1 gives
none; ``lr_drop_epochs`` runs the last epochs at a tenth of it), batch 200, the paper-1 loss
(eq. 7) with gamma = 100, the data set's 70/30 split, the epoch count a setting; optional
factor-21 augmentation (:class:`WipeAugmenter`) and bf16 autocast on the CPU. The output bias
starts from an EM fit of the training trajectories. ``small-anchored`` adds an anchor term to
eq. 7 (``TrainConfig.anchor_weight``); ``coverage_weight`` adds the coverage term of
:func:`~tableclean.learning.trajectory_loss.coverage_loss` for the demos of ``coverage_tasks``.
``hypotheses`` H > 1 trains H sets of GMM outputs and H scores (``GmmPlannerConfig.hypotheses``)
by relaxed winner-take-all (Rupprecht et al. 2017, :func:`hypothesis_weights`): each demo's
loss is its best set's, weighted 1 - ``wta_epsilon``, plus ``wta_epsilon`` spread over the
other sets of its pool, plus ``score_weight`` times the cross entropy of the scores against
that best set. With the coverage term on, the demos of ``coverage_tasks`` have set 0 to
themselves (it alone takes their loss, and their scores are trained toward it), and the
other demos' pool is sets 1 to H - 1; otherwise every demo's pool is all H sets. The
checkpoint's ``GmmPlannerConfig.dedicated_tasks`` then names those tasks, so a plan told
its task (``PlanOptions.task``) takes a set of that task's own. Losses
and MAE are those of the top-scored set. ``init_checkpoint`` starts such a run from a
trained one-set GMM checkpoint (:meth:`GmmNetwork.spread_single`, ``hypothesis_noise``),
or continues one with the same sets, rather than starting from EM.
MAE is the mean over the 200 points and both coordinates of |mu(n) - T(n)| [m]; paper 1
reports it in cm. Train metrics come from the training passes (augmented, dropout on); test
metrics from an eval pass over the test split. ``test_mae_mean_m`` is the MAE of the mean
training trajectory on the test split, the baseline a planner must beat.

**Deep-DMP planner** (paper 2, III-A.3), three stages, each ``epochs`` long unless
``stage_epochs`` says otherwise, with Adam (beta 0.9, 0.999, eps 1e-8), MSE and batches of 100
data points:

1. the convolutions through the soft-argmax on the object position, learning rate 1e-3
   (optionally halved every ``stage1_decay_every`` epochs down to 1e-4, for small batches).
   Paper 2 trains this on images with inserted objects (Fig. 5b): with ``stage1_patches`` (an
   ``.npz`` of RGBA object images, :func:`load_object_patches`; ``tableclean train
   --stage1-patches``) or a ``stage1_augmenter``, each training motion gives ``stage1_augment``
   variants per epoch, its own image and images with the marker covered and an object inserted
   at a random position (``SweepAugmenter`` in insert mode, new positions every epoch); without
   them it trains on the marker positions of the set;
2. the fully connected layers on (marker position, s) -> forcing terms, learning rate 0.01
   halved every 20 epochs down to 1e-4;
3. end to end, learning rate ``stage3_lr`` (paper 2: 1e-3) halved every 3 epochs down to 1e-4
   (or constant when ``stage3_lr`` <= 1e-4).

*The batch* (paper 2: "the batch size for updating the weights is 100"). Paper 2 counts its set
in data points, 480 per motion (45 motions, 21600 data points), each a clock sample s_n with its
forcing terms F_n, image and task parameters. So here a D-DMP batch is B data points, not B
motions. In stages 2 and 3 a data point is one clock sample (motion m, sample n): an epoch
permutes all M N pairs of the training split and cuts batches of B from that order. The data
points of one motion share its one stored image, so stage 3 runs the convolutions once per
distinct motion of the batch and gathers their soft-argmax positions for its data points; the
loss is the mean over the B data points of the per-DoF MSE. Stage 1 has no clock: its loss is
the object position of an image, so there a data point is one image (a motion or one of its
augmented variants) with its object position. ``stage_batches`` sets B per stage; the default
is ``batch_size`` (100, the paper's) for all three. On a CPU a 100-image stage-1 step costs
~2.5 s, so ``examples/train_shipped_models.py`` takes smaller stage-1 batches.

The forcing terms are compared in units of their per-DoF training standard deviation. Test
metrics are means over the test split's data points, computed motion by motion (every motion
has the same N samples, so the mean over motions of per-motion means is the same number).

**Outputs** in the output folder: ``checkpoint.pt`` (see ``checkpoint.py``; a GMM's also
holds its input support, the pixels seen in at least half of the training split's images,
:func:`~tableclean.learning.gmm_planner.input_support`), written atomically after every
epoch; ``metrics.csv``, one row per epoch, rewritten atomically;
``curves.png``, training and test curves as in paper 1, Fig. 6 (loss on the left axis in blue,
MAE or position error on the right in orange; train solid, test dashed), every
``plot_every`` epochs and at the end.

**Resume**: ``resume=True`` (``--resume``) continues from ``checkpoint.pt`` after any
interruption, SIGKILL included, losing at most the epoch in progress. The checkpoint's
training config must equal this one, except ``epochs`` for the GMM planner (training may be
extended) and the run-time settings ``device``, ``threads``, ``num_workers``, ``plot_every``;
the data set must have the same kind, schema version and checksum. Otherwise
:class:`~tableclean.errors.CheckpointMismatchError` lists the differences. Without
``resume``, an existing checkpoint in the folder is refused rather than overwritten.

**Reproducibility**: every random draw is seeded from ``seed``: the initial weights, EM,
the batch order of epoch e (a permutation from a generator seeded with (seed, e)), and the
dropout of epoch e (the torch generator is reseeded with (seed, e, rank) at each epoch's
start). So a run, a resumed run, and a DDP run over W processes with the same global batch
see the same batches; the last reproduces the single-process run up to the order of float
sums. Seeded runs are reproducible on one machine with the same thread count.

**Distributed**: under ``torchrun`` (``WORLD_SIZE`` set), the process group starts with NCCL
where CUDA is in use and gloo otherwise, and the model is wrapped in
``DistributedDataParallel``. Each global batch of B samples is split across the W ranks
(rank r takes samples r, r + W, ...); each rank's loss is the sum over its samples times W / B,
so the all-reduced mean gradient equals the single-process gradient of the batch. A final
batch with fewer than W samples is dropped. Rank 0 writes the outputs; all ranks resume from
the same checkpoint.
"""

from __future__ import annotations

import abc
import argparse
import csv
import io
import json
import math
import os
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import Any, Literal, NamedTuple

import numpy as np
import torch
import torch.distributed as dist
from torch import nn
from torch.utils.data import DataLoader, Dataset
from tqdm import tqdm

from tableclean.errors import (
    CheckpointError,
    CheckpointMismatchError,
    LearningInputError,
    OutputPathError,
    TableCleanError,
)
from tableclean.learning.augmentation import (
    ObjectPatch,
    SweepAugmentationConfig,
    SweepAugmenter,
    WipeAugmentationConfig,
    WipeAugmenter,
)
from tableclean.learning.checkpoint import read_checkpoint, write_checkpoint
from tableclean.learning.ddmp_planner import DdmpNetwork, DdmpPlanner, DdmpPlannerConfig, px_to_position
from tableclean.learning.demo_dataset import (
    SCHEMA_VERSION,
    WIPE_TASKS,
    DemoDataset,
    SweepAugmenterLike,
    SweepDemo,
    SweepTorchDataset,
    WipeDemo,
    WipeTorchDataset,
)
from tableclean.learning.gmm_planner import (
    GMM_ARCHS,
    GmmNetwork,
    GmmPlanner,
    GmmPlannerConfig,
    input_support,
)
from tableclean.learning.planner import Planner
from tableclean.learning.trajectory_loss import GAMMA_PAPER, coverage_loss, trajectory_loss

PlannerKind = Literal["gmm", "ddmp"]
PLANNERS: tuple[str, ...] = ("gmm", "ddmp")
CHECKPOINT_NAME = "checkpoint.pt"
METRICS_NAME = "metrics.csv"
CURVES_NAME = "curves.png"
#: Training-config fields that may change between a run and its resumption.
RUNTIME_FIELDS = ("device", "threads", "num_workers", "plot_every")
#: The distance that makes the anchor term of ``small-anchored`` 1 [m] (``TrainConfig.anchor_weight``).
ANCHOR_SCALE_M = 0.01


class StageSchedule(NamedTuple):
    """A learning-rate schedule: lr = max(floor, start * factor ** (epoch // every)).

    Attributes:
        start: initial learning rate.
        every: epochs between decays (0: constant).
        factor: decay factor.
        floor: smallest learning rate.
    """

    start: float
    every: int = 0
    factor: float = 0.5
    floor: float = 0.0

    def rate(self, epoch_in_stage: int) -> float:
        """The learning rate of an epoch counted from the start of the stage."""
        if self.every <= 0:
            return self.start
        return max(self.floor, self.start * self.factor ** (epoch_in_stage // self.every))


#: Paper 2, III-A.3: the learning rates of the three D-DMP stages.
DDMP_SCHEDULES = (
    StageSchedule(1e-3),
    StageSchedule(1e-2, every=20, factor=0.5, floor=1e-4),
    StageSchedule(1e-3, every=3, factor=0.5, floor=1e-4),
)
DDMP_STAGE_NAMES = ("convs", "fc", "end-to-end")
#: Paper 2, III-A.3: the batch of every D-DMP stage, in data points.
DDMP_BATCH_PAPER = 100
#: Motions per forward pass in the D-DMP test passes (bounds memory, not results).
DDMP_TEST_MOTIONS = 16


@dataclass(frozen=True)
class TrainConfig:
    """Settings of a training run.

    Attributes:
        planner: ``"gmm"`` (paper 1) or ``"ddmp"`` (paper 2).
        arch: GMM architecture, ``"small"``, ``"small-coords"``, ``"small-keypoints"``,
            ``"small-anchored"`` or ``"alexnet"`` (:data:`~tableclean.learning.gmm_planner.GMM_ARCHS`).
        epochs: GMM epochs; for the D-DMP the epochs of each stage unless ``stage_epochs``.
        stage_epochs: D-DMP epochs of the three stages, or None.
        batch_size: global batch; None gives 200 demonstrations (GMM, paper 1) or 100 data points
            (D-DMP, paper 2: clock samples in stages 2 and 3, images in stage 1; module docstring).
        stage_batches: D-DMP global batch of each stage in data points, or None: ``batch_size``.
        stage1_patches: D-DMP: ``.npz`` of RGBA object images (:func:`load_object_patches`) that
            stage 1 inserts at random positions (paper 2 Fig. 5b); None: no insertion.
        stage1_augment: D-DMP: variants per training motion in stage 1 with ``stage1_patches``,
            its own image included (5: each of 4 objects about once per motion and epoch).
        stage1_decay_every: D-DMP: halve stage 1's learning rate every this many epochs, down
            to 1e-4; 0 (default): paper 2's constant 1e-3. Paper 2's rate is for batches of 100
            images; batches of a few images on a CPU have ~10x the gradient noise, which a
            decaying rate averages out at the end of the stage.
        stage3_lr: D-DMP: the first learning rate of stage 3 (paper 2: 1e-3), halved every 3
            epochs down to 1e-4.
        learned_temperature: D-DMP: a learned soft-argmax gain (``DdmpPlannerConfig``).
        learning_rate: Adam's learning rate of the GMM planner (the D-DMP uses paper 2's schedules).
        lr_drop_epochs: GMM: run the last this many epochs at a tenth of ``learning_rate``;
            0 (default): a constant rate.
        gamma: gain of the covariance term of paper 1 eq. 7.
        anchor_weight: ``small-anchored``: gain of the anchor term added to eq. 7,
            |anchor - c|^2 / (1 cm)^2 with c the demonstrated path's centre (the mean of its 200
            points); 0 leaves the anchor to eq. 7 alone. Paper 2 trains its soft-argmax on the
            object's position first for the same reason: the anchor starts at the image's
            middle, and without the term the output bias takes up the mean offset before the
            anchor map learns to find the dirt. The loss columns of ``metrics.csv`` include the
            term. On the tests' synthetic stains the anchor then finds them; on the shipped
            wipe set it settled on the table's corner and edges (benchmarks/experiments/HISTORY.md,
            the `small-anchored` network).
        coverage_weight: GMM: gain of the coverage term added to eq. 7 for the demos of
            ``coverage_tasks``, the mean over the demonstrated points of their squared distance
            to the nearest planned point over (1 cm)^2 (:func:`coverage_loss`); 0 (default):
            eq. 7 alone, as paper 1. Eq. 7 holds the plan to the demo sample by sample, and
            the network draws the marker wipes at about half their demos' length
            (benchmarks/experiments/HISTORY.md); the term asks that the plan pass over every
            demonstrated point, whenever it does.
        coverage_tasks: the wipe tasks the coverage term applies to: ``"wipe-marker"`` (the
            default: a wipe must pass over the ink) and ``"wipe-lentils"`` (a drag is
            judged by where it ends, which eq. 7 holds).
        dropout: GMM dropout on the fully connected layers; None: the architecture's default.
        hypotheses: GMM: H, the sets of GMM outputs (``GmmPlannerConfig.hypotheses``); 1
            (default): one, paper 1's planner. H > 1 trains by relaxed winner-take-all (module
            docstring).
        wta_epsilon: H > 1: the share of a demo's loss spread over the other sets of its pool
            (Rupprecht et al.'s epsilon), in [0, 1).
        score_weight: H > 1: gain of the scores' cross entropy against the best set.
        init_checkpoint: GMM: a trained GMM checkpoint of the same architecture to start from,
            or None: start from EM. A one-set checkpoint's weights go in every set
            (:meth:`GmmNetwork.spread_single`); one with this run's sets and dedicated tasks is
            loaded as it is. The run's data set may be the checkpoint's own.
        hypothesis_noise: with ``init_checkpoint`` and H > 1: the noise on sets 1 to H - 1's
            copied weights, in standard deviations of those weights.
        augment_factor: GMM augmentation factor (21 in paper 1); 1 trains on the demos as stored.
        augment_max_shift_m: the augmentation's largest shift (x, y) [m]; None: the augmenter's
            default (``WipeAugmentationConfig.max_shift_m``); (0, 0) keeps the dirt where the
            camera saw it.
        augment_blur_max_px: the augmentation's largest Gaussian blur [px]
            (``WipeAugmentationConfig.blur_sigma_max``); 0 (default): none, as paper 1.
        seed: seed of everything random.
        device: ``"cpu"``, ``"cuda"`` or ``"auto"`` (CUDA when available).
        threads: torch CPU threads; None: all cores, shared among the local ranks.
        bf16: bf16 autocast of the GMM network's forward pass on the CPU.
        num_workers: DataLoader worker processes (0: load in the training process).
        plot_every: write ``curves.png`` every this many epochs (and at the end).
    """

    planner: PlannerKind = "gmm"
    arch: str = "small"
    epochs: int = 10
    stage_epochs: tuple[int, int, int] | None = None
    batch_size: int | None = None
    stage_batches: tuple[int, int, int] | None = None
    stage1_patches: str | None = None
    stage1_augment: int = 5
    stage1_decay_every: int = 0
    stage3_lr: float = 1e-3
    learned_temperature: bool = False
    learning_rate: float = 1e-3
    lr_drop_epochs: int = 0
    gamma: float = GAMMA_PAPER
    anchor_weight: float = 1.0
    coverage_weight: float = 0.0
    coverage_tasks: tuple[str, ...] = ("wipe-marker",)
    dropout: float | None = None
    hypotheses: int = 1
    wta_epsilon: float = 0.05
    score_weight: float = 1.0
    init_checkpoint: str | None = None
    hypothesis_noise: float = 0.3
    augment_factor: int = 1
    augment_max_shift_m: tuple[float, float] | None = None
    augment_blur_max_px: float = 0.0
    seed: int = 0
    device: str = "cpu"
    threads: int | None = None
    bf16: bool = False
    num_workers: int = 0
    plot_every: int = 10

    def __post_init__(self) -> None:
        if self.planner not in PLANNERS:
            raise LearningInputError(f"planner: expected one of {', '.join(PLANNERS)}, got {self.planner!r}.")
        if self.stage_epochs is not None:
            object.__setattr__(self, "stage_epochs", tuple(int(e) for e in self.stage_epochs))
            if len(self.stage_epochs) != 3 or min(self.stage_epochs) < 0:
                raise LearningInputError(f"stage_epochs: expected 3 counts >= 0, got {self.stage_epochs}.")
        if self.stage_batches is not None:
            object.__setattr__(self, "stage_batches", tuple(int(b) for b in self.stage_batches))
            if len(self.stage_batches) != 3 or min(self.stage_batches) < 1:
                raise LearningInputError(f"stage_batches: expected 3 sizes >= 1, got {self.stage_batches}.")
        if self.stage1_patches is not None and not Path(self.stage1_patches).is_file():
            raise LearningInputError(
                f"stage1_patches: no such file {self.stage1_patches!r}; give an .npz of RGBA object images."
            )
        checks = (
            ("epochs", self.epochs, 1),
            ("augment_factor", self.augment_factor, 1),
            ("stage1_augment", self.stage1_augment, 1),
            ("stage1_decay_every", self.stage1_decay_every, 0),
            ("lr_drop_epochs", self.lr_drop_epochs, 0),
            ("seed", self.seed, 0),
            ("num_workers", self.num_workers, 0),
            ("plot_every", self.plot_every, 1),
        )
        for name, value, low in checks:
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise LearningInputError(f"{name}: expected an integer >= {low}, got {value!r}.")
        if self.batch_size is not None and self.batch_size < 1:
            raise LearningInputError(f"batch_size: expected >= 1, got {self.batch_size}.")
        if self.threads is not None and self.threads < 1:
            raise LearningInputError(f"threads: expected >= 1, got {self.threads}.")
        if not (math.isfinite(self.learning_rate) and self.learning_rate > 0):
            raise LearningInputError(f"learning_rate: expected > 0, got {self.learning_rate}.")
        if not (math.isfinite(self.stage3_lr) and self.stage3_lr > 0):
            raise LearningInputError(f"stage3_lr: expected > 0, got {self.stage3_lr}.")
        if not (math.isfinite(self.gamma) and self.gamma >= 0):
            raise LearningInputError(f"gamma: expected >= 0, got {self.gamma}.")
        if not (math.isfinite(self.anchor_weight) and self.anchor_weight >= 0):
            raise LearningInputError(f"anchor_weight: expected >= 0, got {self.anchor_weight}.")
        if not (math.isfinite(self.coverage_weight) and self.coverage_weight >= 0):
            raise LearningInputError(f"coverage_weight: expected >= 0, got {self.coverage_weight}.")
        if not (math.isfinite(self.wta_epsilon) and 0.0 <= self.wta_epsilon < 1.0):
            raise LearningInputError(f"wta_epsilon: expected a share in [0, 1), got {self.wta_epsilon}.")
        if not (math.isfinite(self.score_weight) and self.score_weight >= 0):
            raise LearningInputError(f"score_weight: expected >= 0, got {self.score_weight}.")
        if not (math.isfinite(self.hypothesis_noise) and self.hypothesis_noise >= 0):
            raise LearningInputError(
                f"hypothesis_noise: expected >= 0 standard deviations, got {self.hypothesis_noise}."
            )
        if self.init_checkpoint is not None and not Path(self.init_checkpoint).is_file():
            raise LearningInputError(
                f"init_checkpoint: no such file {self.init_checkpoint!r}; give a GMM checkpoint.pt "
                "(for example models/gmm_small.pt), or leave it out to start from EM."
            )
        object.__setattr__(self, "coverage_tasks", tuple(self.coverage_tasks))
        unknown = sorted(set(self.coverage_tasks) - set(WIPE_TASKS))
        if unknown or not self.coverage_tasks:
            raise LearningInputError(
                f"coverage_tasks: expected one or more of {', '.join(WIPE_TASKS)}, got {self.coverage_tasks}."
            )
        if self.device not in ("cpu", "cuda", "auto"):
            raise LearningInputError(f"device: expected 'cpu', 'cuda' or 'auto', got {self.device!r}.")
        if self.device == "cuda" and not torch.cuda.is_available():
            raise LearningInputError("device: 'cuda' asked for, but torch sees no CUDA device; use 'cpu'.")
        if not (math.isfinite(self.augment_blur_max_px) and 0.0 <= self.augment_blur_max_px <= 5.0):
            raise LearningInputError(
                f"augment_blur_max_px: expected 0 to 5 px (0: no blur), got {self.augment_blur_max_px}."
            )
        if self.augment_max_shift_m is not None:
            shift = tuple(float(m) for m in self.augment_max_shift_m)
            if len(shift) != 2:
                raise LearningInputError(f"augment_max_shift_m: expected (x, y) [m], got {shift}.")
            object.__setattr__(self, "augment_max_shift_m", shift)
        if self.planner == "gmm":
            self.planner_config()
            self.augmentation()

    def augmentation(self) -> WipeAugmentationConfig:
        """The GMM augmentation's settings."""
        config = WipeAugmentationConfig(
            factor=self.augment_factor, seed=self.seed, blur_sigma_max=float(self.augment_blur_max_px)
        )
        if self.augment_max_shift_m is None:
            return config
        x, y = self.augment_max_shift_m
        return replace(config, max_shift_m=(x, y))

    @property
    def global_batch(self) -> int:
        """The global batch size in use: demonstrations (GMM) or data points (D-DMP)."""
        if self.batch_size is not None:
            return self.batch_size
        return 200 if self.planner == "gmm" else DDMP_BATCH_PAPER

    def batch_of(self, stage: int) -> int:
        """The global batch of a stage (index 0, 1, 2); :attr:`global_batch` for the GMM."""
        if self.planner == "ddmp" and self.stage_batches is not None:
            return self.stage_batches[stage]
        return self.global_batch

    def stage1_schedule(self) -> StageSchedule:
        """Stage 1's learning rates: 1e-3 (paper 2), halved every ``stage1_decay_every`` epochs."""
        return StageSchedule(DDMP_SCHEDULES[0].start, every=self.stage1_decay_every, factor=0.5, floor=1e-4)

    def stage3_schedule(self) -> StageSchedule:
        """Stage 3's learning rates: ``stage3_lr`` halved every 3 epochs down to 1e-4 (paper 2)."""
        floor = min(DDMP_SCHEDULES[2].floor, self.stage3_lr)
        return StageSchedule(self.stage3_lr, every=3, factor=0.5, floor=floor)

    @property
    def stages(self) -> tuple[int, ...]:
        """Epochs per stage: (epochs,) for the GMM, three counts for the D-DMP."""
        if self.planner == "gmm":
            return (self.epochs,)
        return self.stage_epochs if self.stage_epochs is not None else (self.epochs,) * 3

    @property
    def total_epochs(self) -> int:
        """Epochs of the whole run."""
        return sum(self.stages)

    def planner_config(self) -> GmmPlannerConfig | DdmpPlannerConfig:
        """The architecture config of the planner trained."""
        if self.planner == "gmm":
            dedicated = self.coverage_tasks if self.hypotheses > 1 and self.coverage_weight > 0.0 else ()
            return GmmPlannerConfig(
                arch=self.arch,  # type: ignore[arg-type]
                dropout=self.dropout,
                hypotheses=self.hypotheses,
                dedicated_tasks=dedicated,
            )
        return DdmpPlannerConfig(learned_temperature=self.learned_temperature)

    def to_json(self) -> str:
        """Canonical JSON (sorted keys)."""
        return json.dumps(asdict(self), sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> TrainConfig:
        """The config from :meth:`to_json`."""
        return cls(**json.loads(text))


class TrainResult(NamedTuple):
    """What a run produced.

    Attributes:
        planner: the trained planner, in eval mode.
        history: one dict of metrics per epoch (the rows of ``metrics.csv``).
        checkpoint: path of ``checkpoint.pt``.
    """

    planner: Planner[Any]
    history: list[dict[str, float]]
    checkpoint: Path


# --------------------------------------------------------------------------- distributed set-up


@dataclass(frozen=True)
class _Dist:
    rank: int
    world: int
    device: torch.device

    @property
    def main(self) -> bool:
        return self.rank == 0

    def all_sum(self, values: Sequence[float]) -> list[float]:
        """Sum a few floats over the ranks (float64)."""
        tensor = torch.tensor(list(values), dtype=torch.float64)
        if self.world > 1:
            if self.device.type == "cuda":
                tensor = tensor.to(self.device)
            dist.all_reduce(tensor)
        return [float(v) for v in tensor.cpu()]

    def barrier(self) -> None:
        if self.world > 1:
            dist.barrier()


def _start_distributed(config: TrainConfig) -> _Dist:
    use_cuda = config.device == "cuda" or (config.device == "auto" and torch.cuda.is_available())
    world = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    local_rank = int(os.environ.get("LOCAL_RANK", "0"))
    local_world = int(os.environ.get("LOCAL_WORLD_SIZE", "1"))
    if config.threads is not None:
        torch.set_num_threads(config.threads)
    elif local_world > 1:
        torch.set_num_threads(max(1, (os.cpu_count() or 1) // local_world))
    device = torch.device(f"cuda:{local_rank}" if use_cuda else "cpu")
    if use_cuda:
        torch.cuda.set_device(device)
    if world > 1 and not dist.is_initialized():
        dist.init_process_group(backend="nccl" if use_cuda else "gloo")
    return _Dist(rank, world, device)


def epoch_batches(
    count: int, batch: int, seed: int, epoch: int, rank: int = 0, world: int = 1
) -> list[list[int]]:
    """The sample indices of each batch of an epoch on one rank.

    The permutation of the ``count`` samples is seeded with (seed, epoch); global batch j holds
    permuted samples [j B, (j + 1) B); rank r takes every W-th of them from r. A final batch
    with fewer than W samples is dropped, so every rank has the same number of batches.

    Args:
        count: samples in the epoch.
        batch: global batch size B.
        seed: run seed.
        epoch: epoch index.
        rank: this rank r.
        world: number of ranks W.

    Returns:
        One list of sample indices per batch.
    """
    generator = torch.Generator().manual_seed(seed * 1_000_003 + epoch)
    order = torch.randperm(count, generator=generator).tolist()
    batches = [order[start : start + batch] for start in range(0, count, batch)]
    return [b[rank::world] for b in batches if len(b) >= world]


# --------------------------------------------------------------------------- data


class _Samples(Dataset[tuple[torch.Tensor, ...]]):
    """A split as tuples of tensors, transformed once per read (and cached when it cannot change)."""

    def __init__(
        self,
        view: Dataset[Any],
        transform: Callable[[Any], tuple[torch.Tensor, ...]],
        length: int,
        cache: bool,
    ) -> None:
        self.view, self.transform, self.length, self.cache = view, transform, length, cache
        self._memory: dict[int, tuple[torch.Tensor, ...]] = {}

    def __len__(self) -> int:
        return self.length

    def __getitem__(self, index: int) -> tuple[torch.Tensor, ...]:
        if index in self._memory:
            return self._memory[index]
        sample = self.transform(self.view[index])
        if self.cache:
            self._memory[index] = sample
        return sample


class _DataPoints:
    """The clock samples of a split's motions as data points (paper 2's unit of the batch).

    Data point i is sample n = i mod N of motion m = i // N. :meth:`take` returns a batch as
    (motion m (B,) int64, clock s_n (B,), forcing terms F_n (B, 3), object centre (B, 2) [px]);
    the motions' images stay in ``images`` (M, 3, 200, 200), looked up by m.
    """

    def __init__(self, motions: _Samples) -> None:
        rows = [motions[i] for i in range(len(motions))]
        self.images = torch.stack([r[0] for r in rows])
        self.clock = torch.stack([r[1] for r in rows])
        self.forcing = torch.stack([r[2] for r in rows])
        self.object_px = torch.stack([r[3] for r in rows])
        self.per_motion = self.clock.shape[1]

    def __len__(self) -> int:
        return self.clock.shape[0] * self.per_motion

    def take(self, indices: list[int]) -> tuple[torch.Tensor, ...]:
        index = torch.as_tensor(indices, dtype=torch.long)
        motion, sample = index // self.per_motion, index % self.per_motion
        return motion, self.clock[motion, sample], self.forcing[motion, sample], self.object_px[motion]


def _loader(
    samples: _Samples | _DataPoints, batches: list[list[int]], workers: int
) -> DataLoader[Any] | list[tuple[torch.Tensor, ...]]:
    if isinstance(samples, _DataPoints):  # in memory already: index the tensors, no DataLoader
        return [samples.take(b) for b in batches]
    return DataLoader(samples, batch_sampler=batches, num_workers=workers)


def _dataset_record(dataset: DemoDataset[Any]) -> dict[str, Any]:
    return {
        "kind": dataset.kind,
        "schema_version": SCHEMA_VERSION,
        "checksum": dataset.checksum,
        "path": str(dataset.path),
    }


# --------------------------------------------------------------------------- outputs


def _write_text_atomic(path: Path, text: str) -> None:
    _replace_atomic(path, f".{path.name}.tmp-{os.getpid()}", lambda temporary: temporary.write_text(text))


def _replace_atomic(path: Path, temporary_name: str, write: Callable[[Path], object]) -> None:
    """``write`` a temporary file beside ``path``, flush it to disk, then put it in place; a
    failed write removes the temporary file and leaves ``path`` as it was."""
    temporary = path.parent / temporary_name
    try:
        write(temporary)
        with open(temporary, "rb+") as handle:
            os.fsync(handle.fileno())
        os.replace(temporary, path)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise


def write_metrics_csv(history: Sequence[dict[str, float]], path: Path) -> None:
    """Write the per-epoch metrics as CSV (one row per epoch), atomically."""
    names: list[str] = []
    for row in history:
        names.extend(k for k in row if k not in names)
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=names)
    writer.writeheader()
    writer.writerows(history)
    _write_text_atomic(path, buffer.getvalue())


def plot_curves(history: Sequence[dict[str, float]], path: Path, planner: str) -> None:
    """Training and test curves as paper 1, Fig. 6: loss (left, blue) and error (right, orange).

    Train curves are solid, test curves dashed. The GMM's error is the MAE [cm] with the
    mean-trajectory baseline dotted; the D-DMP's the soft-argmax error [px].
    """
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    epochs = [row["epoch"] for row in history]
    figure, left = plt.subplots(figsize=(7, 4))
    right = left.twinx()
    left.plot(epochs, [r["train_loss"] for r in history], "-", color="tab:blue", label="train loss")
    left.plot(epochs, [r["test_loss"] for r in history], "--", color="tab:blue", label="test loss")
    if planner == "gmm":
        right.plot(
            epochs, [100 * r["train_mae_m"] for r in history], "-", color="tab:orange", label="train MAE"
        )
        right.plot(
            epochs, [100 * r["test_mae_m"] for r in history], "--", color="tab:orange", label="test MAE"
        )
        right.plot(
            epochs, [100 * r["test_mae_mean_m"] for r in history], ":", color="tab:orange", label="mean path"
        )
        right.set_ylabel("MAE [cm]", color="tab:orange")
        left.set_yscale("symlog")
    else:
        right.plot(
            epochs, [r["test_position_error_px"] for r in history], "--", color="tab:orange", label="test px"
        )
        right.set_ylabel("soft-argmax error [px]", color="tab:orange")
        left.set_yscale("log")
    left.set_xlabel("epoch")
    left.set_ylabel("loss", color="tab:blue")
    lines = left.get_legend_handles_labels()[0] + right.get_legend_handles_labels()[0]
    labels = left.get_legend_handles_labels()[1] + right.get_legend_handles_labels()[1]
    left.legend(lines, labels, loc="upper right", fontsize=8)
    left.set_title(f"{planner} planner: training (solid) and test (dashed)")
    figure.tight_layout()
    try:
        _replace_atomic(
            path, f".{path.stem}.tmp-{os.getpid()}.png", lambda temporary: figure.savefig(temporary, dpi=100)
        )
    finally:
        plt.close(figure)


# --------------------------------------------------------------------------- the two planners


def hypothesis_weights(
    losses: torch.Tensor, dedicated: torch.Tensor | None, epsilon: float
) -> tuple[torch.Tensor, torch.Tensor]:
    """Relaxed winner-take-all weights of each demo's per-set losses (Rupprecht et al. 2017).

    Args:
        losses: (B, H) each demo's loss under each set, H >= 2.
        dedicated: (B,) bool, the demos that have set 0 to themselves (its weight 1, the
            others 0); the other demos' pool is then sets 1 to H - 1. None: every demo's pool
            is all H sets.
        epsilon: the share spread evenly over the pool's other sets.

    Returns:
        (B, H) weights, each row summing to 1, and (B,) the best set of each demo: the
        lowest loss in its pool (0 for the dedicated demos).
    """
    batch, h = losses.shape
    first = 0 if dedicated is None else 1
    pool = h - first
    best = losses[:, first:].argmin(dim=1) + first
    rest = epsilon / (pool - 1) if pool > 1 else 0.0
    weights = torch.full_like(losses, rest)
    weights[:, :first] = 0.0
    rows = torch.arange(batch, device=losses.device)
    weights[rows, best] = 1.0 - epsilon if pool > 1 else 1.0
    if dedicated is not None:
        weights[dedicated] = 0.0
        weights[dedicated, 0] = 1.0
        best = torch.where(dedicated, torch.zeros_like(best), best)
    return weights, best


class _Task(abc.ABC):
    """What differs between the planners: data, network, optimised parameters, one step."""

    planner: Planner[Any]
    planner_config: GmmPlannerConfig | DdmpPlannerConfig
    train_samples: _Samples
    test_samples: _Samples

    def parameters(self, stage: int) -> list[nn.Parameter]:
        """The parameters that stage ``stage`` optimises (all by default)."""
        return list(self.planner.network.parameters())

    def samples_for(self, stage: int) -> _Samples | _DataPoints:
        """The training samples of stage ``stage``."""
        return self.train_samples

    @abc.abstractmethod
    def set_epoch(self, epoch: int) -> None:
        """Key the augmentation on ``epoch``."""

    @abc.abstractmethod
    def learning_rate(self, stage: int, epoch_in_stage: int) -> float:
        """Adam's learning rate in an epoch of a stage."""

    @abc.abstractmethod
    def step(
        self, model: nn.Module, batch: tuple[torch.Tensor, ...], stage: int
    ) -> tuple[torch.Tensor, list[float]]:
        """(sum of the per-sample losses, metric sums in the order of :meth:`metric_names`)."""

    @abc.abstractmethod
    def metric_names(self) -> tuple[str, ...]:
        """Names of the metrics that :meth:`step` sums."""

    def fixed_metrics(self) -> dict[str, float]:
        """Metrics that do not change over the run (baselines)."""
        return {}

    def checkpoint_fields(self) -> dict[str, Any]:
        """What else the planner's checkpoint holds besides the keys every checkpoint has."""
        return {}


class _GmmTask(_Task):
    def __init__(self, config: TrainConfig, dataset: DemoDataset[WipeDemo], fresh: bool) -> None:
        self.config = config
        planner_config = config.planner_config()
        if not isinstance(planner_config, GmmPlannerConfig):
            raise TypeError("a GMM training needs a GmmPlannerConfig")
        torch.manual_seed(config.seed)
        network = GmmNetwork(planner_config)
        self.planner_config = planner_config
        self.planner = planner = GmmPlanner(planner_config, network)
        augmenter = WipeAugmenter(config.augmentation()) if config.augment_factor > 1 else None
        self.train_view = WipeTorchDataset(dataset, "train", augmenter=augmenter)
        test_view = WipeTorchDataset(dataset, "test")

        covered = np.isin(dataset.tasks(), config.coverage_tasks)  # (demos,) the coverage term's demos
        #: whether the covered demos have set 0 to themselves (H > 1 with the coverage term on)
        self.dedicated = bool(planner_config.dedicated_tasks)

        def transform_of(view: WipeTorchDataset) -> Callable[[Any], tuple[torch.Tensor, ...]]:
            factor = view.factor  # a sample's augmented index is demo * factor + variant

            def transform(sample: Any) -> tuple[torch.Tensor, ...]:
                demo = int(sample.augmented_index) // factor
                return network.prepare(sample.image[None])[0], sample.trajectory, torch.tensor(covered[demo])

            return transform

        self.train_samples = _Samples(
            self.train_view, transform_of(self.train_view), len(self.train_view), augmenter is None
        )
        self.test_samples = _Samples(test_view, transform_of(test_view), len(test_view), True)
        train_paths = np.stack(
            [dataset.read_fields(int(i), ("trajectory",))["trajectory"] for i in dataset.split("train")]
        )
        test_paths = np.stack(
            [dataset.read_fields(int(i), ("trajectory",))["trajectory"] for i in dataset.split("test")]
        )
        if fresh and config.init_checkpoint is not None:
            _start_from(network, config.init_checkpoint, config.hypothesis_noise, config.seed)
        elif fresh:
            network.init_output_bias(train_paths, seed=config.seed)
        self.baseline_mae = float(np.abs(test_paths - train_paths.mean(axis=0)).mean())
        planner.input_support = input_support(
            dataset.read_fields(int(i), ("virtual_image",))["virtual_image"] for i in dataset.split("train")
        )

    def learning_rate(self, stage: int, epoch_in_stage: int) -> float:
        dropped = epoch_in_stage >= self.config.epochs - self.config.lr_drop_epochs
        return self.config.learning_rate * (0.1 if dropped else 1.0)

    def set_epoch(self, epoch: int) -> None:
        self.train_view.set_epoch(epoch)

    def step(
        self, model: nn.Module, batch: tuple[torch.Tensor, ...], stage: int
    ) -> tuple[torch.Tensor, list[float]]:
        images, targets, covered = batch
        with torch.autocast(images.device.type, dtype=torch.bfloat16, enabled=self.config.bf16):
            outputs = model(images)
        network = self.planner.network
        if not isinstance(network, GmmNetwork):
            raise TypeError("expected a GmmNetwork")
        sets, scores = network.split(outputs.float())
        count, h, n = sets.shape
        result = network.regress(sets.reshape(count * h, n))
        repeated = targets.repeat_interleave(h, dim=0)
        loss = trajectory_loss(repeated, result.means, result.covariances, self.config.gamma).total
        if self.config.coverage_weight > 0.0 and bool(covered.any()):
            each = covered.repeat_interleave(h, dim=0)
            coverage = torch.zeros_like(loss)  # the term for the covered demos only: (B, 200, 200) is dear
            coverage[each] = coverage_loss(repeated[each], result.means[each])
            loss = loss + self.config.coverage_weight * coverage
        means = result.means.detach().reshape(count, h, *result.means.shape[1:])
        if scores is None:
            picked = means[:, 0]
        else:
            losses = loss.reshape(count, h)
            dedicated = covered if self.dedicated else None
            weights, best = hypothesis_weights(losses.detach(), dedicated, self.config.wta_epsilon)
            ranking = nn.functional.cross_entropy(scores, best, reduction="none")
            loss = (losses * weights).sum(dim=1) + self.config.score_weight * ranking
            picked = means[torch.arange(count, device=means.device), scores.detach().argmax(dim=1)]
        if network.anchor_map is not None and self.config.anchor_weight > 0.0:
            miss = network.anchor(images) - targets.mean(dim=1)  # (B, 2) [m]
            loss = loss + self.config.anchor_weight * (miss / ANCHOR_SCALE_M).square().sum(dim=1)
        absolute = (picked - targets).abs().mean(dim=(1, 2))
        return loss.sum(), [float(absolute.sum())]

    def metric_names(self) -> tuple[str, ...]:
        return ("mae_m",)

    def fixed_metrics(self) -> dict[str, float]:
        return {"test_mae_mean_m": self.baseline_mae}

    def checkpoint_fields(self) -> dict[str, Any]:
        support = self.planner.input_support if isinstance(self.planner, GmmPlanner) else None
        return {} if support is None else {"input_support": torch.from_numpy(support.copy())}


def _start_from(network: GmmNetwork, path: str, noise: float, seed: int) -> None:
    """Load the GMM checkpoint at ``path`` into ``network``'s sets (``init_checkpoint``).

    A one-set checkpoint fills every set (:meth:`GmmNetwork.spread_single`, ``noise``); one with
    this run's sets and dedicated tasks is loaded as it is, so a fine-tune continues from it.
    """
    payload = read_checkpoint(path)
    if payload.get("planner") != "gmm":
        kind = payload.get("planner")
        raise LearningInputError(f"init_checkpoint {path}: a {kind!r} checkpoint; give a GMM one.")
    theirs = GmmPlannerConfig.from_json(payload["planner_config"])
    ours = network.config
    if (theirs.arch, theirs.n_components, theirs.n_points) != (ours.arch, ours.n_components, ours.n_points):
        raise LearningInputError(
            f"init_checkpoint {path}: a {theirs.arch} network with {theirs.n_components} components and "
            f"{theirs.n_points} points, this run trains {ours.arch} with {ours.n_components} and "
            f"{ours.n_points}; give --arch {theirs.arch} or another checkpoint."
        )
    if theirs.hypotheses == 1:
        network.spread_single(payload["model"], noise, seed)
        return
    if (theirs.hypotheses, theirs.dedicated_tasks) != (ours.hypotheses, ours.dedicated_tasks):
        raise LearningInputError(
            f"init_checkpoint {path}: has {theirs.hypotheses} sets of outputs with dedicated tasks "
            f"{list(theirs.dedicated_tasks)}, this run trains {ours.hypotheses} with "
            f"{list(ours.dedicated_tasks)}; give a one-set checkpoint, or --hypotheses {theirs.hypotheses} "
            "and the coverage term it was trained with."
        )
    network.load_state_dict(payload["model"])


class _DdmpTask(_Task):
    def __init__(
        self,
        config: TrainConfig,
        dataset: DemoDataset[SweepDemo],
        fresh: bool,
        stage1_augmenter: SweepAugmenterLike | None,
    ) -> None:
        self.config = config
        planner_config = config.planner_config()
        if not isinstance(planner_config, DdmpPlannerConfig):
            raise TypeError("a D-DMP training needs a DdmpPlannerConfig")
        torch.manual_seed(config.seed)
        network = DdmpNetwork(planner_config)
        self.planner_config = planner_config
        self.planner = DdmpPlanner(planner_config, network)

        def transform(sample: Any) -> tuple[torch.Tensor, ...]:
            return sample.image, sample.clock, sample.forcing_terms, sample.object_px

        train_view = SweepTorchDataset(dataset, "train")
        test_view = SweepTorchDataset(dataset, "test")
        self.train_samples = _Samples(train_view, transform, len(train_view), True)
        self.test_samples = _Samples(test_view, transform, len(test_view), True)
        self.train_points = _DataPoints(self.train_samples)
        if stage1_augmenter is None and config.stage1_patches is not None:
            stage1_augmenter = SweepAugmenter(
                load_object_patches(config.stage1_patches),
                SweepAugmentationConfig(factor=config.stage1_augment, seed=config.seed, mode="insert"),
            )
        self.stage1_view = (
            SweepTorchDataset(dataset, "train", augmenter=stage1_augmenter) if stage1_augmenter else None
        )
        self.stage1_samples = (
            _Samples(self.stage1_view, transform, len(self.stage1_view), False) if self.stage1_view else None
        )
        if fresh:
            network.set_forcing_statistics(self.train_points.forcing.double().numpy())

    def samples_for(self, stage: int) -> _Samples | _DataPoints:
        if stage == 0:  # images with object positions
            return self.stage1_samples if self.stage1_samples is not None else self.train_samples
        return self.train_points  # clock samples

    def set_epoch(self, epoch: int) -> None:
        if self.stage1_view is not None:
            self.stage1_view.set_epoch(epoch)

    def parameters(self, stage: int) -> list[nn.Parameter]:
        network = self.planner.network
        if not isinstance(network, DdmpNetwork):
            raise TypeError("expected a DdmpNetwork")
        if stage == 0:
            return network.vision_parameters()
        return list((network.fc if stage == 1 else network).parameters())

    def learning_rate(self, stage: int, epoch_in_stage: int) -> float:
        if stage == 0:
            return self.config.stage1_schedule().rate(epoch_in_stage)
        if stage == 2:
            return self.config.stage3_schedule().rate(epoch_in_stage)
        return DDMP_SCHEDULES[stage].rate(epoch_in_stage)

    def step(
        self, model: nn.Module, batch: tuple[torch.Tensor, ...], stage: int
    ) -> tuple[torch.Tensor, list[float]]:
        network = self.planner.network
        if not isinstance(network, DdmpNetwork):
            raise TypeError("expected a DdmpNetwork")
        if batch[0].dtype == torch.long:  # data points (motion, s_n, F_n, centre): stages 2 and 3
            motion, s, forcing, object_px = batch
            target_position = px_to_position(object_px)
            if stage == 1:  # the fully connected layers alone, fed the marker position
                predicted, position = model(None, s[:, None], target_position)
            else:  # the convolutions once per distinct motion of the batch
                distinct, inverse = torch.unique(motion, return_inverse=True)
                images = self.train_points.images[distinct.cpu()].to(s.device)
                predicted, position = model(images, s[:, None], None, inverse)
            forcing = forcing[:, None, :]
        else:  # whole motions (image, (N,) clock, (N, 3) forcing, centre): stage 1 and the tests
            images, clock, forcing, object_px = batch
            target_position = px_to_position(object_px)
            predicted, position = model(images, clock, target_position if stage == 1 else None)
        position_error = (position.detach() - target_position).abs() * 100.0  # [px] on 200 x 200
        if stage == 1:  # the convolutions did not run: no soft-argmax error to report
            position_error = torch.full_like(position_error, math.nan)
        pixel_error = float(position_error.norm(dim=-1).sum())
        forcing_error = (network.normalised_forcing(predicted) - network.normalised_forcing(forcing)).square()
        forcing_mse = forcing_error.mean(dim=(1, 2))
        if stage == 0:
            loss = (position - target_position).square().mean(dim=-1)
        else:
            loss = forcing_mse
        return loss.sum(), [
            pixel_error,
            float(position_error[:, 1].sum()),
            float(position_error[:, 0].sum()),
            float(forcing_mse.detach().sum()),
        ]

    def metric_names(self) -> tuple[str, ...]:
        return ("position_error_px", "position_error_col_px", "position_error_row_px", "forcing_nmse")


def load_object_patches(path: str | os.PathLike[str]) -> list[ObjectPatch]:
    """The object images of an ``.npz``: arrays ``patch_0``, ``patch_1``, ... of (h, w, 4) uint8 RGBA.

    Args:
        path: the file (``np.savez`` of the RGBA arrays; alpha 0 outside the object).

    Returns:
        One :class:`~tableclean.learning.augmentation.ObjectPatch` per array, in index order.

    Raises:
        LearningInputError: an unreadable file, no ``patch_<k>`` arrays, or a bad array.
    """
    try:
        with np.load(path, allow_pickle=False) as archive:
            arrays = {name: archive[name] for name in archive.files}
    except (OSError, ValueError) as exc:
        raise LearningInputError(f"{path}: cannot be read as an .npz of object images ({exc}).") from exc
    names = sorted((n for n in arrays if n.startswith("patch_")), key=lambda n: int(n.split("_")[1]))
    if not names:
        raise LearningInputError(
            f"{path}: expected arrays patch_0, patch_1, ... (RGBA); got {sorted(arrays)}."
        )
    return [ObjectPatch.from_rgba(arrays[name]) for name in names]


# --------------------------------------------------------------------------- the loop


def _stage_of(stages: Sequence[int], epoch: int) -> tuple[int, int]:
    """(stage, epoch within the stage) of a global epoch index."""
    start = 0
    for stage, count in enumerate(stages):
        if epoch < start + count:
            return stage, epoch - start
        start += count
    return len(stages) - 1, epoch - (start - stages[-1])


def _same_architecture(saved: object, config: TrainConfig) -> bool:
    """The checkpoint's architecture, read with today's defaults for newer fields, is this run's."""
    mine = config.planner_config()
    try:
        return isinstance(saved, str) and type(mine).from_json(saved) == mine
    except (TypeError, ValueError, TableCleanError):
        return False


def _check_resumable(
    payload: dict[str, Any], config: TrainConfig, record: dict[str, Any], path: Path
) -> None:
    problems = []
    if payload.get("planner") != config.planner:
        problems.append(f"planner {payload.get('planner')!r} != {config.planner!r}")
    elif not _same_architecture(payload.get("planner_config"), config):
        problems.append(
            f"architecture {payload.get('planner_config')} != {config.planner_config().to_json()}"
        )
    try:
        saved = json.loads(payload["train_config"])
    except (KeyError, TypeError, json.JSONDecodeError):
        saved = {}
    mine = asdict(config)
    free = set(RUNTIME_FIELDS) | ({"epochs"} if config.planner == "gmm" else set())
    # a field newer than the checkpoint counts as its default, which reproduces the older runs
    defaults = asdict(TrainConfig(planner=config.planner))
    for name in (f.name for f in fields(TrainConfig)):
        if name in free:
            continue
        theirs = saved.get(name, defaults[name]) if saved else None
        theirs = list(theirs) if isinstance(theirs, tuple) else theirs
        ours = list(mine[name]) if isinstance(mine[name], tuple) else mine[name]
        if theirs != ours:
            problems.append(f"{name} {theirs!r} != {ours!r}")
    stored = payload.get("dataset", {})
    for key in ("kind", "schema_version", "checksum"):
        if stored.get(key) != record[key]:
            problems.append(f"data set {key} {stored.get(key)!r} != {record[key]!r}")
    if problems:
        raise CheckpointMismatchError(
            f"{path}: refusing to resume, the checkpoint was made with another config or data set: "
            + "; ".join(problems)
            + ". Resume with the original settings and data, or train afresh into another --out folder."
        )


def train(
    config: TrainConfig,
    data: str | os.PathLike[str],
    out: str | os.PathLike[str],
    *,
    resume: bool = False,
    stage1_augmenter: SweepAugmenterLike | None = None,
    progress: bool = True,
) -> TrainResult:
    """Train a planner; see the module docstring for what is written and how resume works.

    Args:
        config: the run settings.
        data: a wipe set (GMM) or sweep set (D-DMP) of ``tableclean generate``, finalised.
        out: the output folder (created).
        resume: continue from ``out/checkpoint.pt`` if it exists.
        stage1_augmenter: D-DMP only: the augmenter of stage 1 (paper 2's inserted objects).
        progress: show a tqdm progress bar (rank 0).

    Returns:
        TrainResult with the trained planner, the history and the checkpoint path.

    Raises:
        DatasetError: a missing or corrupt set, one of the other kind, or an empty split.
        OutputPathError: ``out`` is a file.
        CheckpointError: a checkpoint in ``out`` without ``resume``, or an unreadable one.
        CheckpointMismatchError: a checkpoint of another config or data set.
    """
    ranks = _start_distributed(config)
    # the set is checked before the folder is made, so a bad --data leaves nothing behind
    dataset: DemoDataset[Any] = DemoDataset(data, WipeDemo if config.planner == "gmm" else SweepDemo)
    dataset.require_demos("train", "test")
    folder = Path(out)
    if folder.exists() and not folder.is_dir():
        raise OutputPathError(f"--out {folder} is a file; give a folder")
    folder.mkdir(parents=True, exist_ok=True)
    checkpoint_path = folder / CHECKPOINT_NAME
    record = _dataset_record(dataset)

    payload: dict[str, Any] | None = None
    if checkpoint_path.exists():
        if not resume:
            raise CheckpointError(
                f"{checkpoint_path}: exists; pass --resume to continue it, or choose another --out folder."
            )
        payload = read_checkpoint(checkpoint_path)
        _check_resumable(payload, config, record, checkpoint_path)
    task: _GmmTask | _DdmpTask = (
        _GmmTask(config, dataset, payload is None)
        if config.planner == "gmm"
        else _DdmpTask(config, dataset, payload is None, stage1_augmenter)
    )
    network = task.planner.network
    history: list[dict[str, float]] = []
    start_epoch = 0
    if payload is not None:
        network.load_state_dict(payload["model"])
        history = [dict(row) for row in payload["history"]]
        start_epoch = int(payload["epoch"])
        torch.set_rng_state(payload["rng"]["torch"])
    network.to(ranks.device)
    model: nn.Module = network
    if ranks.world > 1:
        # The D-DMP stages leave the convolutions or the fully connected layers out of the loss.
        model = nn.parallel.DistributedDataParallel(
            network,
            device_ids=[ranks.device.index] if ranks.device.type == "cuda" else None,
            find_unused_parameters=config.planner == "ddmp",
        )

    stages = config.stages
    total = config.total_epochs
    optimiser: torch.optim.Adam | None = None
    optimiser_stage = -1
    bar = tqdm(
        total=total,
        initial=start_epoch,
        desc=f"train {config.planner}",
        unit="epoch",
        disable=not (progress and ranks.main),
        file=sys.stderr,
    )
    names = task.metric_names()
    for epoch in range(start_epoch, total):
        started = time.perf_counter()
        stage, epoch_in_stage = _stage_of(stages, epoch)
        if stage != optimiser_stage:
            # Adam with paper 2's beta (0.9, 0.999) and eps 1e-8, torch's defaults.
            optimiser = torch.optim.Adam(task.parameters(stage), lr=1e-3, betas=(0.9, 0.999), eps=1e-8)
            if payload is not None and epoch == start_epoch and payload.get("stage") == stage:
                optimiser.load_state_dict(payload["optimiser"])
            optimiser_stage = stage
        if optimiser is None:
            raise RuntimeError("no optimiser")
        rate = task.learning_rate(stage, epoch_in_stage)
        for group in optimiser.param_groups:
            group["lr"] = rate
        torch.manual_seed(config.seed * 1_000_003 + epoch * 1009 + ranks.rank)
        task.set_epoch(epoch)
        samples = task.samples_for(stage)
        batch_size = config.batch_of(stage)
        batches = epoch_batches(len(samples), batch_size, config.seed, epoch, ranks.rank, ranks.world)
        global_sizes = [len(b) for b in epoch_batches(len(samples), batch_size, config.seed, epoch, 0, 1)][
            : len(batches)
        ]
        network.train()
        sums = [0.0] * (2 + len(names))
        for batch, global_size in zip(
            _loader(samples, batches, config.num_workers), global_sizes, strict=True
        ):
            batch = tuple(t.to(ranks.device) for t in batch)
            loss_sum, metrics = task.step(model, batch, stage)
            optimiser.zero_grad(set_to_none=True)
            (loss_sum * (ranks.world / global_size)).backward()
            optimiser.step()
            sums = [
                a + b
                for a, b in zip(
                    sums, [float(loss_sum.detach()), float(batch[0].shape[0]), *metrics], strict=True
                )
            ]
        network.eval()
        test_sums = [0.0] * (2 + len(names))
        test_indices = list(range(len(task.test_samples)))[ranks.rank :: ranks.world]
        with torch.no_grad():
            chunk = config.global_batch if config.planner == "gmm" else DDMP_TEST_MOTIONS
            chunks = [test_indices[i : i + chunk] for i in range(0, len(test_indices), chunk)]
            for batch in _loader(task.test_samples, chunks, config.num_workers):
                batch = tuple(t.to(ranks.device) for t in batch)
                loss_sum, metrics = task.step(network, batch, stage)
                test_sums = [
                    a + b
                    for a, b in zip(
                        test_sums, [float(loss_sum), float(batch[0].shape[0]), *metrics], strict=True
                    )
                ]
        train_total, test_total = ranks.all_sum(sums), ranks.all_sum(test_sums)
        row: dict[str, float] = {"epoch": epoch + 1, "stage": stage + 1, "lr": rate}
        row["train_loss"] = train_total[0] / max(train_total[1], 1.0)
        row["test_loss"] = test_total[0] / max(test_total[1], 1.0)
        for k, name in enumerate(names):
            row[f"train_{name}"] = train_total[2 + k] / max(train_total[1], 1.0)
            row[f"test_{name}"] = test_total[2 + k] / max(test_total[1], 1.0)
        row.update(task.fixed_metrics())
        row["seconds"] = time.perf_counter() - started
        history.append(row)
        if ranks.main:
            write_checkpoint(
                checkpoint_path,
                {
                    "planner": config.planner,
                    "planner_config": task.planner_config.to_json(),
                    "train_config": config.to_json(),
                    "dataset": record,
                    "epoch": epoch + 1,
                    "stage": stage,
                    "model": {k: v.detach().cpu() for k, v in network.state_dict().items()},
                    "optimiser": optimiser.state_dict(),
                    "rng": {"torch": torch.get_rng_state()},
                    "history": history,
                    **task.checkpoint_fields(),
                },
            )
            write_metrics_csv(history, folder / METRICS_NAME)
            if (epoch + 1) % config.plot_every == 0 or epoch + 1 == total:
                plot_curves(history, folder / CURVES_NAME, config.planner)
        ranks.barrier()
        postfix = {"test_loss": f"{row['test_loss']:.4g}"}
        if config.planner == "ddmp":
            postfix["stage"] = DDMP_STAGE_NAMES[stage]
        bar.set_postfix(postfix)
        bar.update(1)
    bar.close()
    if ranks.main and history and not (folder / CURVES_NAME).exists():
        plot_curves(history, folder / CURVES_NAME, config.planner)
    network.to("cpu").eval()
    return TrainResult(task.planner, history, checkpoint_path)


# --------------------------------------------------------------------------- command line


def add_train_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of ``tableclean train`` to ``parser``."""
    parser.add_argument(
        "--planner", choices=PLANNERS, default="gmm", help="gmm (paper 1, the default) or ddmp (paper 2)"
    )
    parser.add_argument("--data", required=True, help="HDF5 set of `tableclean generate` (wipe or sweep)")
    parser.add_argument("--out", required=True, help="output folder: checkpoint.pt, metrics.csv, curves.png")
    parser.add_argument("--arch", choices=GMM_ARCHS, default="small", help="GMM network (default small)")
    parser.add_argument("--epochs", type=int, default=10, help="epochs (D-DMP: per stage) (default 10)")
    parser.add_argument("--stage-epochs", type=int, nargs=3, help="D-DMP epochs of stages 1, 2, 3")
    parser.add_argument(
        "--batch-size", type=int, help="global batch (default 200 GMM demos, 100 D-DMP data points)"
    )
    parser.add_argument("--stage-batches", type=int, nargs=3, help="D-DMP batches of stages 1, 2, 3")
    parser.add_argument(
        "--stage1-patches", help="D-DMP: .npz of RGBA object images that stage 1 inserts (paper 2 Fig. 5b)"
    )
    parser.add_argument(
        "--stage1-augment", type=int, default=5, help="D-DMP stage-1 variants per motion (default 5)"
    )
    parser.add_argument(
        "--stage1-decay-every",
        type=int,
        default=0,
        help="D-DMP: halve stage 1's lr every N epochs (0: never)",
    )
    parser.add_argument("--stage3-lr", type=float, default=1e-3, help="D-DMP stage-3 first lr (default 1e-3)")
    parser.add_argument(
        "--learned-temperature", action="store_true", help="D-DMP: learn a soft-argmax gain (Levine et al.)"
    )
    parser.add_argument("--lr", type=float, default=1e-3, help="GMM Adam learning rate (default 1e-3)")
    parser.add_argument(
        "--lr-drop-epochs", type=int, default=0, help="GMM: the last N epochs at a tenth of --lr (default 0)"
    )
    parser.add_argument("--gamma", type=float, default=GAMMA_PAPER, help="paper-1 loss gamma (default 100)")
    parser.add_argument(
        "--anchor-weight", type=float, default=1.0, help="small-anchored: gain of the anchor term (default 1)"
    )
    parser.add_argument(
        "--coverage-weight",
        type=float,
        default=0.0,
        help="GMM: gain of the coverage term beside eq. 7 (default 0: eq. 7 alone)",
    )
    parser.add_argument(
        "--coverage-tasks",
        nargs="+",
        choices=WIPE_TASKS,
        default=["wipe-marker"],
        help="GMM: the tasks whose demos the coverage term applies to (default wipe-marker)",
    )
    parser.add_argument("--dropout", type=float, help="GMM dropout (default 0.5 alexnet, 0 small)")
    parser.add_argument(
        "--hypotheses",
        type=int,
        default=1,
        help="GMM: sets of GMM outputs, with scores, trained by relaxed winner-take-all (default 1)",
    )
    parser.add_argument(
        "--wta-epsilon", type=float, default=0.05, help="GMM, H > 1: loss share of the other sets (0.05)"
    )
    parser.add_argument(
        "--score-weight", type=float, default=1.0, help="GMM, H > 1: gain of the scores' cross entropy (1)"
    )
    parser.add_argument(
        "--init-checkpoint",
        help="GMM: start from this trained GMM checkpoint rather than EM: a one-set one is copied into "
        "every set, one with the run's sets is loaded as it is",
    )
    parser.add_argument(
        "--hypothesis-noise",
        type=float,
        default=0.3,
        help="GMM, with --init-checkpoint: noise on sets 1..H-1's copied weights, in their std (default 0.3)",
    )
    parser.add_argument(
        "--augment", type=int, default=1, help="GMM augmentation factor (default 1, none; paper 1: 21)"
    )
    parser.add_argument(
        "--augment-max-shift",
        type=float,
        nargs=2,
        metavar=("X", "Y"),
        help="GMM augmentation: largest shift in x and y [m] (default 0.08 0.12)",
    )
    parser.add_argument(
        "--augment-blur-max",
        type=float,
        default=0.0,
        metavar="PX",
        help="GMM augmentation: largest Gaussian blur, sigma drawn in [0, PX] px per variant "
        "(default 0, none, as paper 1)",
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of everything random (default 0)")
    parser.add_argument("--device", choices=("cpu", "cuda", "auto"), default="cpu", help="default cpu")
    parser.add_argument("--threads", type=int, help="torch CPU threads (default: all, shared by local ranks)")
    parser.add_argument("--bf16", action="store_true", help="bf16 autocast of the GMM network on the CPU")
    parser.add_argument("--workers", type=int, default=0, help="DataLoader worker processes (default 0)")
    parser.add_argument("--plot-every", type=int, default=10, help="write curves.png every N epochs")
    parser.add_argument("--resume", action="store_true", help="continue from OUT/checkpoint.pt")
    parser.add_argument("--no-progress", action="store_true", help="no tqdm progress bar")


def config_from_args(args: argparse.Namespace) -> TrainConfig:
    """The TrainConfig of parsed ``tableclean train`` options."""
    return TrainConfig(
        planner=args.planner,
        arch=args.arch,
        epochs=args.epochs,
        stage_epochs=tuple(args.stage_epochs) if args.stage_epochs else None,
        batch_size=args.batch_size,
        stage_batches=tuple(args.stage_batches) if args.stage_batches else None,
        stage1_patches=args.stage1_patches,
        stage1_augment=args.stage1_augment,
        stage1_decay_every=args.stage1_decay_every,
        stage3_lr=args.stage3_lr,
        learned_temperature=args.learned_temperature,
        learning_rate=args.lr,
        lr_drop_epochs=args.lr_drop_epochs,
        gamma=args.gamma,
        anchor_weight=args.anchor_weight,
        coverage_weight=args.coverage_weight,
        coverage_tasks=tuple(args.coverage_tasks),
        dropout=args.dropout,
        hypotheses=args.hypotheses,
        wta_epsilon=args.wta_epsilon,
        score_weight=args.score_weight,
        init_checkpoint=args.init_checkpoint,
        hypothesis_noise=args.hypothesis_noise,
        augment_factor=args.augment,
        augment_max_shift_m=tuple(args.augment_max_shift) if args.augment_max_shift else None,
        augment_blur_max_px=args.augment_blur_max,
        seed=args.seed,
        device=args.device,
        threads=args.threads,
        bf16=args.bf16,
        num_workers=args.workers,
        plot_every=args.plot_every,
    )


def run_from_args(args: argparse.Namespace) -> int:
    """Run ``tableclean train`` from parsed options; prints a summary (rank 0). Returns 0."""
    config = config_from_args(args)
    result = train(config, args.data, args.out, resume=args.resume, progress=not args.no_progress)
    rank = int(os.environ.get("RANK", "0"))
    if rank == 0 and result.history:
        last = result.history[-1]
        shown = {k: round(v, 6) if isinstance(v, float) else v for k, v in last.items()}
        print(f"trained {config.planner} for {int(last['epoch'])} epochs: {json.dumps(shown)}")
        print(f"wrote {result.checkpoint}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m tableclean.learning.train``, also under torchrun; returns the exit status."""
    parser = argparse.ArgumentParser(
        prog="python -m tableclean.learning.train", description="Train a tableclean planner."
    )
    add_train_arguments(parser)
    args = parser.parse_args(argv)
    try:
        return run_from_args(args)
    except TableCleanError as exc:
        print(f"train: error: {exc}", file=sys.stderr)
        return 2
    finally:
        if dist.is_initialized():
            dist.destroy_process_group()


if __name__ == "__main__":
    sys.exit(main())
