r"""The GMM planner of paper 1 (II-B, III-C): virtual image -> 5-component GMM -> GMR trajectory.

A CNN maps the (240, 320, 3) virtual image to the 45 outputs of
:class:`~tableclean.learning.gmm_parameterisation.GmmParameterisation`: K = 5 means over
(t, x, y) and their Cholesky factors, Sigma_k = L_k L_k^T with exp on the diagonal. GMR
(paper 1, II-C) conditions each component on t and gives the trajectory mean mu(n) (200, 2)
[m] and covariance Sigma(n) (200, 2, 2) [m^2]; training minimises paper 1 eq. 7 on them.

Time is normalised inside the model: sample n of N = 200 has t = n / (N - 1) in [0, 1], so
the time and space spreads have comparable sizes for EM and for the saturated exp.

The architectures share the head:

- ``alexnet`` (paper 1, II-B): the 320 x 240 image through AlexNet's 5 convolutions
  (11x11/4, 5x5, 3x3 x 3, ReLU, 3 max-pools), flattened, fully connected to a 4096 latent, then
  to 45; dropout 0.5 on the inputs of both fully connected layers (paper 1, III-C).
- ``small`` (default, for CPU training): the image averaged 2 x 2 to 160 x 120 (by
  :meth:`GmmNetwork.prepare`, once per image at loading), a 4 x 4
  stride-4 patch convolution and two 3 x 3 stride-2 convolutions (16, 32, 64 channels, ReLU),
  flattened (64 x 8 x 10), fully connected to a 128 latent, then to 45.
- ``small-coords``: ``small`` with two more input channels, the pixel's row and column
  scaled to [-1, 1] (CoordConv, Liu et al. 2018): the first convolution can then weigh the
  dirt it sees by where it is, finer than the 8 x 10 grid the head reads. A plain
  convolution cannot, and its GMR path is pulled toward the middle of the training paths.
- ``small-keypoints``: ``small`` with a keypoint branch beside the trunk (the spatial
  soft-argmax of Levine et al. 2016, as paper 2's D-DMP reads the trash's position). The
  first convolution's 30 x 40 map (a cell is 8 virtual px, 3.3 cm) goes through a 3 x 3
  convolution (16 channels, ReLU) and a 1 x 1 convolution to 32 logit maps; the soft-argmax
  of each is one keypoint (row, column) in [-1, 1), a mean over the map, finer than its
  cells. The 64 coordinates join the trunk's 64 x 8 x 10 features before the 128 latent. The
  trunk's last grid has cells of 12.5 cm, and the table (about 0.43 x 0.5 m) fills some 4 x 4
  of them: where a small remnant lies within a cell is left to the activations' values.
- ``small-anchored``: ``small`` whose component means are offsets from an anchor. A 3 x 3
  convolution (16 channels, ReLU) and a 1 x 1 convolution turn the first convolution's
  30 x 40 map into one logit map; its spatial soft-argmax, turned into (x, y) in frame O by
  paper 1 eq. 3, is added to every mean's (x, y) (:meth:`GmmNetwork.anchor`). Moving the
  dirt then moves the whole GMM with it, without the head having to learn where on the
  trunk's coarse grid it lies. The anchor map starts at zero, so the untrained anchor is the
  image's middle (:data:`UNTRAINED_ANCHOR_M`) and the EM bias is made relative to it.

With ``hypotheses`` H > 1 (:attr:`GmmPlannerConfig.hypotheses`), the last layer gives H sets of
the 45 outputs and H scores (multiple-hypothesis prediction, Rupprecht et al. 2017), and the
planner plans with the top-scored set (:meth:`GmmNetwork.best`). A drag whose demonstrations
start at one of several stragglers is then drawn by one set near one of those starts, rather
than by one GMR mean between them; ``tableclean train`` trains the sets by relaxed
winner-take-all (``train.py``, :func:`~tableclean.learning.train.hypothesis_weights`).

The output bias is set from an EM fit of the training trajectories' (t, x, y) points
(:meth:`GmmNetwork.init_output_bias`), and the output weights start small, so the untrained
network already plans the mean motion of the training set.

The input support (:func:`input_support`, :attr:`GmmPlanner.input_support`): the virtual
pixels that are not black in at least half of the training images. ``tableclean train``
stores it in the checkpoint, and the planner sets every pixel outside it to black before the
network sees the image. The demonstrations are recorded at one table height (-0.01 m), where
the camera's view ends on the table's far part; at the experiments' lower tables the camera
sees that part too, pixels the network only ever saw black. With the same dirt on 12 scenes,
the planned path moved 1.3-1.8 cm from its plan at -0.01 m, and one pass left 25-28 % of the
marker against 21 % there; with the support, it moved 0.5-1.0 cm and one pass left 21-22 %.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable
from dataclasses import asdict, dataclass
from typing import Any, ClassVar, Literal

import numpy as np
import torch
from numpy.typing import ArrayLike, NDArray
from torch import nn

from tableclean.errors import LearningInputError, NotFittedError
from tableclean.learning.augmentation import VIRTUAL_ORIGIN_M, VIRTUAL_PX_PER_M
from tableclean.learning.ddmp_planner import spatial_soft_argmax
from tableclean.learning.demo_dataset import WIPE_TASKS
from tableclean.learning.gaussian_mixture import GaussianMixture
from tableclean.learning.gmm_parameterisation import GmmParameterisation
from tableclean.learning.gmr import GmrResult, gaussian_mixture_regression
from tableclean.learning.planner import GmmOutputs, Planner, PlanOptions, PlanResult

BoolArray = NDArray[np.bool_]

#: Virtual image (rows, columns, channels): paper 1 eq. 3 at 240 px/m.
GMM_IMAGE_SHAPE = (240, 320, 3)
#: Trajectory samples per motion (paper 1 resamples every demonstration to 200).
GMM_TRAJECTORY_POINTS = 200
#: Share of the training images in which a pixel must be seen (not black) to be in the input support.
SUPPORT_MIN_FRACTION = 0.5
#: Architectures of :class:`GmmNetwork`.
GmmArch = Literal["small", "small-coords", "small-keypoints", "small-anchored", "alexnet"]
GMM_ARCHS: tuple[str, ...] = ("small", "small-coords", "small-keypoints", "small-anchored", "alexnet")
#: The most sets of GMM outputs a network may give (:attr:`GmmPlannerConfig.hypotheses`).
MAX_HYPOTHESES = 16
#: Keypoints of ``small-keypoints``: soft-argmax maps, each giving one (row, column).
GMM_KEYPOINTS = 32
#: Virtual pixels per cell of the first convolution's 30 x 40 map (2 x 2 averaging, stride 4).
_FIRST_MAP_CELL_PX = 8
#: Where the anchor of an untrained ``small-anchored`` network lies: the virtual image's
#: middle (row 120, column 160) in frame O [m].
UNTRAINED_ANCHOR_M = (
    120.0 / VIRTUAL_PX_PER_M - VIRTUAL_ORIGIN_M[0],
    160.0 / VIRTUAL_PX_PER_M - VIRTUAL_ORIGIN_M[1],
)


@dataclass(frozen=True)
class GmmPlannerConfig:
    """Architecture of the GMM planner.

    Attributes:
        arch: ``"small"`` (default), ``"small-coords"`` (with coordinate channels),
            ``"small-keypoints"`` (with a soft-argmax keypoint branch), ``"small-anchored"``
            (means relative to a soft-argmax anchor) or ``"alexnet"`` (paper 1).
        n_components: K, mixture components (5 in paper 1).
        n_points: trajectory samples N (200 in paper 1).
        dropout: dropout probability on the inputs of the fully connected layers; None gives
            0.5 for ``alexnet`` (paper 1, III-C) and 0.0 for ``small``.
        output_weight_std: standard deviation of the initial output weights; small, so the
            bias (the EM fit) dominates at the start.
        hypotheses: H, the sets of GMM outputs the last layer gives (1 to 16); with H > 1 it
            also gives H scores, and the top-scored set plans. 1 (default): paper 1's one set.
        dedicated_tasks: H > 1: the wipe tasks whose demos trained set 0 alone (``train.py``);
            a plan for one of them (``PlanOptions.task``) takes set 0, a plan for another task
            the top-scored of sets 1 to H - 1, and a plan with no task the top-scored set. ()
            (default): every set serves every task.
    """

    arch: GmmArch = "small"
    n_components: int = 5
    n_points: int = GMM_TRAJECTORY_POINTS
    dropout: float | None = None
    output_weight_std: float = 1e-3
    hypotheses: int = 1
    dedicated_tasks: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.arch not in GMM_ARCHS:
            raise LearningInputError(f"arch: expected one of {', '.join(GMM_ARCHS)}, got {self.arch!r}.")
        if self.n_components < 1 or self.n_points < 2:
            raise LearningInputError(
                f"n_components >= 1 and n_points >= 2 expected, got {self.n_components}, {self.n_points}."
            )
        if self.dropout is not None and not 0.0 <= self.dropout < 1.0:
            raise LearningInputError(f"dropout: expected a probability in [0, 1), got {self.dropout}.")
        if not 0.0 <= self.output_weight_std < 1.0:
            raise LearningInputError(f"output_weight_std: expected [0, 1), got {self.output_weight_std}.")
        if isinstance(self.hypotheses, bool) or not isinstance(self.hypotheses, int):
            raise LearningInputError(f"hypotheses: expected an integer from 1 to 16, got {self.hypotheses!r}")
        if not 1 <= self.hypotheses <= MAX_HYPOTHESES:
            raise LearningInputError(
                f"hypotheses: expected 1 to {MAX_HYPOTHESES} sets of GMM outputs, got {self.hypotheses}."
            )
        object.__setattr__(self, "dedicated_tasks", tuple(self.dedicated_tasks))
        unknown = sorted(set(self.dedicated_tasks) - set(WIPE_TASKS))
        if unknown:
            raise LearningInputError(
                f"dedicated_tasks: expected wipe tasks ({', '.join(WIPE_TASKS)}), got {unknown}."
            )
        if self.dedicated_tasks and self.hypotheses < 2:
            raise LearningInputError(
                f"dedicated_tasks {self.dedicated_tasks}: set 0 can be their own only with hypotheses >= 2."
            )

    @property
    def dropout_p(self) -> float:
        """The dropout probability in use."""
        if self.dropout is not None:
            return self.dropout
        return 0.5 if self.arch == "alexnet" else 0.0

    @property
    def coordinate_channels(self) -> bool:
        """Whether the network sees each pixel's row and column beside its colour."""
        return self.arch == "small-coords"

    @property
    def keypoints(self) -> bool:
        """Whether the network has the soft-argmax keypoint branch."""
        return self.arch == "small-keypoints"

    @property
    def anchored(self) -> bool:
        """Whether the component means are offsets from the soft-argmax anchor."""
        return self.arch == "small-anchored"

    def to_json(self) -> str:
        """Canonical JSON (sorted keys)."""
        return json.dumps(asdict(self), sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> GmmPlannerConfig:
        """The config from :meth:`to_json`."""
        return cls(**json.loads(text))


def _features(arch: str) -> tuple[nn.Sequential, int]:
    """Convolution trunk for prepared inputs (see :meth:`GmmNetwork.prepare`) and its flattened size."""
    if arch == "alexnet":
        trunk = nn.Sequential(
            nn.Conv2d(3, 64, 11, stride=4, padding=2),
            nn.ReLU(inplace=True),
            nn.MaxPool2d(3, 2),
            nn.Conv2d(64, 192, 5, padding=2),
            nn.ReLU(inplace=True),
            nn.MaxPool2d(3, 2),
            nn.Conv2d(192, 384, 3, padding=1),
            nn.ReLU(inplace=True),
            nn.Conv2d(384, 256, 3, padding=1),
            nn.ReLU(inplace=True),
            nn.Conv2d(256, 256, 3, padding=1),
            nn.ReLU(inplace=True),
            nn.MaxPool2d(3, 2),
        )
        return trunk, 256 * 6 * 9
    channels = 5 if arch == "small-coords" else 3  # RGB, and the row and column
    trunk = nn.Sequential(
        nn.Conv2d(channels, 16, 4, stride=4),  # 120 x 160 -> 30 x 40
        nn.ReLU(inplace=True),
        nn.Conv2d(16, 32, 3, stride=2, padding=1),  # -> 15 x 20
        nn.ReLU(inplace=True),
        nn.Conv2d(32, 64, 3, stride=2, padding=1),  # -> 8 x 10
        nn.ReLU(inplace=True),
    )
    return trunk, 64 * 8 * 10


class GmmNetwork(nn.Module):
    """The CNN of paper 1: (B, 3, 240, 320) float32 RGB in [0, 1] -> (B, 45) GMM outputs.

    With ``config.hypotheses`` H > 1, :meth:`forward` gives the packed (B, 46 H) outputs, H sets
    of 45 and then H scores; :meth:`best` picks the top-scored set.

    Args:
        config: the architecture.
    """

    times: torch.Tensor
    coordinates: torch.Tensor

    def __init__(self, config: GmmPlannerConfig) -> None:
        super().__init__()
        self.config = config
        self.parameterisation = GmmParameterisation(n_components=config.n_components, n_dims=3)
        self.features: nn.Sequential
        self.features, flat = _features(config.arch)
        #: The keypoint branch of ``small-keypoints`` on the first convolution's map, else None.
        self.keypoint_maps: nn.Sequential | None = None
        if config.keypoints:
            self.keypoint_maps = nn.Sequential(
                nn.Conv2d(16, 16, 3, padding=1),  # 30 x 40
                nn.ReLU(inplace=True),
                nn.Conv2d(16, GMM_KEYPOINTS, 1),
            )
            flat += 2 * GMM_KEYPOINTS
        #: The anchor's logit map of ``small-anchored`` on the first convolution's map, else None.
        self.anchor_map: nn.Sequential | None = None
        if config.anchored:
            self.anchor_map = nn.Sequential(
                nn.Conv2d(16, 16, 3, padding=1),  # 30 x 40
                nn.ReLU(inplace=True),
                nn.Conv2d(16, 1, 1),
            )
            pick = self.anchor_map[-1]
            if not isinstance(pick, nn.Conv2d) or pick.bias is None:
                raise TypeError("the anchor map must end in a biased nn.Conv2d")
            nn.init.zeros_(pick.weight)  # a uniform map: the anchor starts at the image's middle
            nn.init.zeros_(pick.bias)
        latent = 4096 if config.arch == "alexnet" else 128
        self.head = nn.Sequential(
            nn.Flatten(),
            nn.Dropout(config.dropout_p),
            nn.Linear(flat, latent),
            nn.ReLU(inplace=True),
            nn.Dropout(config.dropout_p),
            nn.Linear(latent, self.n_packed),
        )
        output = self.output_layer
        nn.init.normal_(output.weight, std=config.output_weight_std)
        nn.init.zeros_(output.bias)
        times = torch.linspace(0.0, 1.0, config.n_points, dtype=torch.float32)
        self.register_buffer("times", times, persistent=False)
        _, rows, cols = self.input_shape
        grid = torch.meshgrid(torch.linspace(-1.0, 1.0, rows), torch.linspace(-1.0, 1.0, cols), indexing="ij")
        self.register_buffer("coordinates", torch.stack(grid)[None], persistent=False)  # (1, 2, rows, cols)

    @property
    def n_packed(self) -> int:
        """Width of :meth:`forward`'s outputs: 45 for one set; 45 H and H scores for H > 1."""
        h = self.config.hypotheses
        return self.parameterisation.n_outputs * h + (h if h > 1 else 0)

    @property
    def output_layer(self) -> nn.Linear:
        """The last fully connected layer (:attr:`n_packed` outputs)."""
        layer = self.head[-1]
        if not isinstance(layer, nn.Linear):
            raise TypeError("the head must end in nn.Linear")
        return layer

    @property
    def input_shape(self) -> tuple[int, int, int]:
        """(3, rows, columns) of the prepared input: (3, 240, 320) for ``alexnet``, (3, 120, 160) else."""
        return (3, 240, 320) if self.config.arch == "alexnet" else (3, 120, 160)

    def prepare(self, images: torch.Tensor) -> torch.Tensor:
        """Virtual images (B, 3, 240, 320) float RGB in [0, 1] -> network input in [-1, 1].

        ``small``, ``small-coords`` and ``small-keypoints`` average 2 x 2 pixel blocks (to
        120 x 160). Training prepares every image once, when it is loaded, rather than in
        each step: at batch 200 this resize and rescale cost more than the network's forward
        and backward passes together.
        """
        if self.config.arch != "alexnet":
            images = nn.functional.avg_pool2d(images, 2)
        return images * 2.0 - 1.0

    def forward(self, prepared: torch.Tensor) -> torch.Tensor:
        """Prepared inputs (B, *input_shape) -> (B, :attr:`n_packed`) outputs (float32, also under autocast).

        One set: the 45 GMM outputs. H > 1 sets: H x 45 outputs, then H scores; :meth:`split`
        unpacks them and :meth:`best` picks the top-scored set.

        ``small-coords`` appends the coordinate channels here, after any augmentation, so
        they give the position in the image the network is shown.
        """
        if self.config.coordinate_channels:
            grid = self.coordinates.to(prepared.dtype).expand(prepared.shape[0], -1, -1, -1)
            prepared = torch.cat([prepared, grid], dim=1)
        if self.keypoint_maps is None and self.anchor_map is None:
            return self.head(self.features(prepared)).float()
        first = self.features[:2](prepared)  # the first convolution and its ReLU: (B, 16, 30, 40)
        if self.anchor_map is not None:
            outputs = self.head(self.features[2:](first)).float()
            return outputs + self._packed(self._mean_offsets(self._anchor(first)))
        points = self._keypoints(first).flatten(1).to(first.dtype)
        return self.head(torch.cat([self.features[2:](first).flatten(1), points], dim=1)).float()

    def split(self, packed: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor | None]:
        """(B, :attr:`n_packed`) outputs -> (B, H, 45) sets and (B, H) scores (None for one set)."""
        h, n = self.config.hypotheses, self.parameterisation.n_outputs
        if packed.ndim != 2 or packed.shape[1] != self.n_packed:
            raise LearningInputError(f"outputs: expected (B, {self.n_packed}), got {tuple(packed.shape)}.")
        sets = packed[:, : h * n].reshape(-1, h, n)
        return sets, (packed[:, h * n :] if h > 1 else None)

    def best(self, packed: torch.Tensor, task: str | None = None) -> torch.Tensor:
        """(B, :attr:`n_packed`) outputs -> (B, 45): the top-scored set (the only one for H = 1).

        With ``task`` and ``config.dedicated_tasks``, the top-scored set of the task's own:
        set 0 for a dedicated task, sets 1 to H - 1 for any other.
        """
        sets, scores = self.split(packed)
        if scores is None:
            return sets[:, 0]
        rows = torch.arange(sets.shape[0], device=sets.device)
        if task is None or not self.config.dedicated_tasks:
            return sets[rows, scores.argmax(dim=1)]
        if task in self.config.dedicated_tasks:
            return sets[:, 0]
        return sets[rows, scores[:, 1:].argmax(dim=1) + 1]

    def _packed(self, per_set: torch.Tensor) -> torch.Tensor:
        """(B, 45) added to every set -> (B, :attr:`n_packed`), 0 on the scores."""
        h = self.config.hypotheses
        if h == 1:
            return per_set
        return torch.cat([per_set.repeat(1, h), per_set.new_zeros(per_set.shape[0], h)], dim=1)

    @torch.no_grad()
    def spread_single(self, state: dict[str, torch.Tensor], noise: float, seed: int = 0) -> None:
        """Load a one-set network's weights into every set, for fine-tuning with H sets.

        Every layer but the last is loaded as it is. The last layer's weights and bias are
        copied into each of the H sets; sets 1 to H - 1 get N(0, (``noise`` s)^2) added to
        their weights, s the standard deviation of the copied weights, so relaxed
        winner-take-all can tell them apart; the scores start at 0 (all sets alike).

        Args:
            state: the ``state_dict`` of a :class:`GmmNetwork` of the same architecture with
                one set (a checkpoint's ``model``).
            noise: the weights' noise in units of s (0: H identical sets).
            seed: the noise's random state.

        Raises:
            LearningInputError: a state of another architecture or width, or a negative noise.
        """
        if not (np.isfinite(noise) and noise >= 0.0):
            raise LearningInputError(f"noise: expected >= 0 standard deviations, got {noise!r}.")
        n, h = self.parameterisation.n_outputs, self.config.hypotheses
        prefix = f"head.{len(self.head) - 1}."
        weight, bias = state.get(prefix + "weight"), state.get(prefix + "bias")
        layer = self.output_layer
        if weight is None or bias is None or tuple(weight.shape) != (n, layer.in_features):
            shape = None if weight is None else tuple(weight.shape)
            raise LearningInputError(
                f"state: expected a one-set {self.config.arch} network (last layer ({n}, "
                f"{layer.in_features})), got {shape}; give a checkpoint trained with hypotheses 1."
            )
        rest = {key: value for key, value in state.items() if not key.startswith(prefix)}
        missing, unexpected = self.load_state_dict(rest, strict=False)
        if unexpected or set(missing) != {prefix + "weight", prefix + "bias"}:
            raise LearningInputError(
                f"state: not a {self.config.arch} network (missing {missing}, unexpected {unexpected})."
            )
        generator = torch.Generator().manual_seed(seed)
        spread = noise * float(weight.std())
        for k in range(h):
            shift = torch.randn(weight.shape, generator=generator) * spread if k else 0.0
            layer.weight[k * n : (k + 1) * n] = weight + shift
            layer.bias[k * n : (k + 1) * n] = bias
        layer.weight[h * n :] = 0.0
        layer.bias[h * n :] = 0.0

    def anchor(self, prepared: torch.Tensor) -> torch.Tensor:
        """``small-anchored``: prepared inputs (B, 3, 120, 160) -> (B, 2) anchors (x, y) in frame O [m].

        The spatial soft-argmax of one logit map on the first convolution's 30 x 40 map,
        turned into table coordinates by paper 1 eq. 3 (cell k's centre is virtual row
        8 k + 4). Every component mean (x, y) is the head's output plus the anchor.

        Raises:
            LearningInputError: an architecture without the anchor.
        """
        if self.anchor_map is None:
            raise LearningInputError(f"the {self.config.arch} network has no anchor; use small-anchored.")
        return self._anchor(self.features[:2](prepared))

    def _anchor(self, first: torch.Tensor) -> torch.Tensor:
        if self.anchor_map is None:
            raise LearningInputError("no anchor map")
        logits = self.anchor_map(first).float()[:, 0]  # (B, 30, 40)
        _, rows, cols = logits.shape
        position = spatial_soft_argmax(logits)  # (index - size / 2) / (size / 2), (row, column)
        half = torch.tensor([rows / 2, cols / 2], device=logits.device)
        pixels = (position * half + half) * _FIRST_MAP_CELL_PX + _FIRST_MAP_CELL_PX / 2  # virtual px
        return pixels / VIRTUAL_PX_PER_M - torch.tensor(VIRTUAL_ORIGIN_M, device=logits.device)

    def _mean_offsets(self, anchor: torch.Tensor) -> torch.Tensor:
        """(B, 2) anchors -> (B, 45) added to the outputs: (0, x, y) on each mean, 0 elsewhere."""
        k = self.config.n_components
        per_mean = torch.cat([torch.zeros_like(anchor[:, :1]), anchor], dim=1)  # (B, 3): t, x, y
        rest = anchor.new_zeros(anchor.shape[0], self.parameterisation.n_outputs - 3 * k)
        return torch.cat([per_mean.repeat(1, k), rest], dim=1)

    def keypoints(self, prepared: torch.Tensor) -> torch.Tensor:
        """``small-keypoints``: prepared inputs (B, 3, 120, 160) -> (B, 32, 2) keypoints (row, column).

        Each keypoint is the soft-argmax of one logit map, in [-1, 1) as
        :func:`~tableclean.learning.ddmp_planner.spatial_soft_argmax` gives it.

        Raises:
            LearningInputError: an architecture without the keypoint branch.
        """
        if self.keypoint_maps is None:
            raise LearningInputError(f"the {self.config.arch} network has no keypoints; use small-keypoints.")
        return self._keypoints(self.features[:2](prepared))

    def _keypoints(self, first: torch.Tensor) -> torch.Tensor:
        if self.keypoint_maps is None:
            raise LearningInputError("no keypoint branch")
        logits = self.keypoint_maps(first)
        batch, maps, rows, cols = logits.shape
        return spatial_soft_argmax(logits.reshape(batch * maps, rows, cols)).reshape(batch, maps, 2)

    def regress(self, outputs: torch.Tensor) -> GmrResult[torch.Tensor]:
        """GMR of the outputs at t = n / (N - 1): means (B, N, 2) [m], covariances (B, N, 2, 2) [m^2]."""
        gmm = self.parameterisation.to_gmm(outputs)
        return gaussian_mixture_regression(gmm.means, gmm.scale_tril, self.times.to(outputs.dtype))

    @torch.no_grad()
    def init_output_bias(self, trajectories: ArrayLike, seed: int = 0) -> NDArray[np.float64]:
        """Set the output bias to the GMM that EM fits to the trajectories' (t, x, y) points.

        EM starts from the labels of K equal time slices, so the components lie along the
        motion in time order; it fits every 4th sample of at most 200 trajectories (drawn with
        ``seed``), and is deterministic given ``seed``.

        Args:
            trajectories: (M, N, 2) training trajectories (x, y) [m].
            seed: EM's random state.

        Returns:
            (45,) the bias set (of every set; the scores' bias is 0).

        Raises:
            LearningInputError: trajectories of the wrong shape or not finite.
        """
        paths = np.asarray(trajectories, dtype=np.float64)
        n_points = self.config.n_points
        if paths.ndim != 3 or paths.shape[1:] != (n_points, 2) or paths.shape[0] < 1:
            raise LearningInputError(f"trajectories: expected (M, {n_points}, 2) [m], got {paths.shape}.")
        if not np.all(np.isfinite(paths)):
            raise LearningInputError("trajectories: hold NaN or infinite values.")
        k = self.config.n_components
        t = np.linspace(0.0, 1.0, n_points)
        points = np.concatenate([np.broadcast_to(t, paths.shape[:2])[..., None], paths], axis=-1)
        # At most ~10,000 points: every 4th sample of at most 200 paths (drawn with the seed) keeps
        # the mean motion and makes EM take ~1 s rather than minutes on a large set.
        if points.shape[0] > 200:
            chosen = np.random.default_rng(seed).choice(points.shape[0], 200, replace=False)
            points = points[np.sort(chosen)]
        points = points[:, ::4].reshape(-1, 3)
        labels = np.minimum((points[:, 0] * k).astype(np.int64), k - 1)
        # reg_covar 1e-6: a 1 mm floor in x, y [m]; 0.001 of the unit time span in t. tol is on
        # the mean log-likelihood per point: 1e-4 is far below what changes the mean motion.
        mixture = GaussianMixture(k, reg_covar=1e-6, tol=1e-4, max_iter=100, random_state=seed).fit(
            points, init_labels=labels
        )
        means, covariances = mixture.means_, mixture.covariances_
        if means is None or covariances is None:
            raise NotFittedError("EM returned no mixture")
        order = np.argsort(means[:, 0])
        means = means[order]
        if self.config.anchored:  # the untrained anchor is the middle of the image
            means[:, 1:] -= UNTRAINED_ANCHOR_M
        bias = self.parameterisation.to_outputs(means, covariances[order])
        self.output_layer.bias.copy_(self._packed(torch.as_tensor(bias, dtype=torch.float32)[None])[0])
        return bias


def input_support(images: Iterable[ArrayLike], min_fraction: float = SUPPORT_MIN_FRACTION) -> BoolArray:
    """The virtual pixels seen in at least ``min_fraction`` of ``images`` (see the module docstring).

    A pixel is seen in an image when any of its channels is above 0: the data sets' virtual
    images are black (0, 0, 0) off the camera's view and, when table-only, off the table.

    Args:
        images: (240, 320, 3) RGB virtual images, uint8 or float in [0, 1].
        min_fraction: the share of the images, in (0, 1].

    Returns:
        (240, 320) bool, read-only.

    Raises:
        LearningInputError: no images, an image of another shape, or a share outside (0, 1].
    """
    if not 0.0 < min_fraction <= 1.0:
        raise LearningInputError(f"min_fraction: expected a share in (0, 1], got {min_fraction!r}.")
    seen = np.zeros(GMM_IMAGE_SHAPE[:2], dtype=np.int64)
    count = 0
    for image in images:
        array = np.asarray(image)
        if array.shape != GMM_IMAGE_SHAPE:
            raise LearningInputError(f"images: expected (240, 320, 3) virtual images, got {array.shape}.")
        seen += array.max(axis=2) > 0
        count += 1
    if count == 0:
        raise LearningInputError("images: the input support needs at least one image.")
    support = seen >= min_fraction * count
    support.flags.writeable = False
    return support


def parameter_count(module: nn.Module) -> int:
    """Number of trainable parameters of ``module``."""
    return sum(p.numel() for p in module.parameters() if p.requires_grad)


class GmmPlanner(Planner[GmmOutputs]):
    """Paper 1's planner behind :class:`~tableclean.learning.planner.Planner`.

    ``plan(image)`` returns the (200, 2) GMR mean [m], its (200, 2, 2) covariance [m^2] and
    :class:`~tableclean.learning.planner.GmmOutputs`. It takes no :class:`PlanOptions`.

    Args:
        config: the architecture; default ``small``.
        network: an existing network of that config (for example, trained); None builds one.
        input_support: (240, 320) bool, the pixels the network is shown (:func:`input_support`);
            the others are set to black before planning. None shows every pixel (checkpoints
            written before the support existed).

    Raises:
        LearningInputError: a support of another shape, or one that holds no pixel.
    """

    kind: ClassVar[str] = "gmm"
    image_shape: ClassVar[tuple[int, int, int]] = GMM_IMAGE_SHAPE

    def __init__(
        self,
        config: GmmPlannerConfig | None = None,
        network: GmmNetwork | None = None,
        input_support: ArrayLike | None = None,
    ) -> None:
        self.config = config or GmmPlannerConfig()
        self._network = network if network is not None else GmmNetwork(self.config)
        self.input_support = input_support

    @property
    def input_support(self) -> BoolArray | None:
        """(240, 320) bool pixels the network is shown, or None for all (see the module docstring)."""
        return self._support

    @input_support.setter
    def input_support(self, support: ArrayLike | None) -> None:
        if support is None:
            self._support: BoolArray | None = None
            self._support_weights: torch.Tensor | None = None
            return
        array = np.asarray(support)
        if array.shape != GMM_IMAGE_SHAPE[:2] or array.dtype != np.bool_:
            raise LearningInputError(
                f"input_support: expected a (240, 320) bool mask, got {array.dtype} {array.shape}."
            )
        if not array.any():
            raise LearningInputError("input_support: the mask holds no pixel; the planner would see nothing.")
        array = array.copy()
        array.flags.writeable = False
        self._support = array
        self._support_weights = torch.from_numpy(array.astype(np.float32))

    def support_checksum(self) -> str | None:
        """SHA-256 hex of :attr:`input_support`'s bits, or None without one."""
        if self._support is None:
            return None
        return hashlib.sha256(np.packbits(self._support).tobytes()).hexdigest()

    @property
    def network(self) -> GmmNetwork:
        """The :class:`GmmNetwork`."""
        return self._network

    @classmethod
    def from_payload(cls, payload: dict[str, Any]) -> GmmPlanner:
        """The planner of a checkpoint payload (see ``checkpoint.py``), in eval mode."""
        support = payload.get("input_support")
        planner = cls(
            GmmPlannerConfig.from_json(payload["planner_config"]),
            input_support=support.numpy() if isinstance(support, torch.Tensor) else support,
        )
        planner.network.load_state_dict(payload["model"])
        planner.network.eval()
        return planner

    @torch.no_grad()
    def _plan_batch(self, images: torch.Tensor, options: PlanOptions) -> PlanResult[GmmOutputs]:
        if (options.start, options.goal, options.tau) != (None, None, None):
            raise LearningInputError(
                "options: the GMM planner plans from the image alone; pass no start, goal or tau."
            )
        if options.task is not None and options.task not in WIPE_TASKS:
            raise LearningInputError(
                f"task: expected one of {', '.join(WIPE_TASKS)} or None, got {options.task!r}."
            )
        network = self.network
        if self._support_weights is not None:
            images = images * self._support_weights.to(images.dtype)
        outputs = network.best(network(network.prepare(images)), options.task)
        result = network.regress(outputs)
        gmm = network.parameterisation.to_gmm(outputs)
        covariances = gmm.scale_tril @ gmm.scale_tril.transpose(-1, -2)
        raw = GmmOutputs(outputs.double().numpy(), gmm.means.double().numpy(), covariances.double().numpy())
        times = np.arange(self.config.n_points, dtype=np.float64)
        return PlanResult(result.means.double().numpy(), times, result.covariances.double().numpy(), raw)
