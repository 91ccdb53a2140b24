r"""The Deep-DMP planner of paper 2 (III-A): image + clock -> forcing terms of 3 DMPs -> motion.

Network (paper 2, Fig. 6 and III-A.3):

1. the (200, 200, 3) RGB image rescaled to [-1, 1), three 3 x 3 convolutions, stride 1,
   SAME padding, ReLU, at full resolution (channels ``conv_channels``, 32 in the last);
2. ``reduce_mean`` over the channels: F(i, j) = sum_n F_n(i, j) / n;
3. spatial soft-argmax (eqs. 3-4): p = softmax(flatten F), x = sum p M_x, y = sum p M_y with
   M_x(k, l) = (k - 100) / 100 (the row index k) and M_y(k, l) = (l - 100) / 100 (the column
   index l), so (x, y) lies in [-1, 1);
4. (x, y) concatenated with the clock s (rescaled to 2 s - 1 in [-1, 1], as paper 2 rescales
   its inputs), two fully connected ReLU layers and a linear output layer give the forcing
   terms of the x, y and yaw DMPs. The output is de-normalised by per-DoF training statistics
   (buffers ``forcing_mean``, ``forcing_std``) so the MSE weighs the three DMPs alike.

The convolutions run once per image; the fully connected part runs on all clock samples of
the motion in one batch, (B, N, 3) -> (B, N, 3).

The motion: the predicted forcing samples drive the DMPs of the learning core (paper 2,
eqs. 1-2): :func:`~tableclean.learning.dmp.rollout` for up to 8 motions (2 ms each),
:func:`~tableclean.learning.dmp.rollout_torch`, batched, for more (both integrate exactly).
The N samples cover [0, tau], dt = tau / (N - 1), so the clock samples s_n = exp(-alpha_s n / (N - 1)) do not
depend on tau: a new tau stretches the motion in time, a new goal moves its end, exactly as for
a plain DMP.

Pixel convention: soft-argmax pixel k sits at (k - 100) / 100, so :func:`position_to_px` puts
pixel centres on integer coordinates, k -> k, the convention of the data sets' ``object_px``
(OpenCV's, which the sweep camera's crop and resize follow). There is no half-pixel offset
between the two, and the tests pin it. A soft-argmax is a mean, though: probability mass away
from the object pulls it toward the centroid of that mass, the image centre (99.5, 99.5) px for
a uniform map (the mean of pixels 0-199). The training markers lie at columns ~45-70 and
rows ~90-110, so a weakly peaked map errs to larger columns (the +4.6 px column bias once
seen) and hardly in rows. The cure is a sharper, better-trained map (stage 1 on inserted
objects anywhere in the image), not a change of the coordinates.

Training (``train.py``) has paper 2's three stages: (1) the convolutions, through the
soft-argmax, on the object position; (2) the fully connected layers on (marker position, s) ->
forcing terms; (3) end to end. Its batches count data points (clock samples) as paper 2 does;
:meth:`DdmpNetwork.forward` gathers one image's soft-argmax for all its data points.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from typing import Any, ClassVar

import numpy as np
import torch
from numpy.typing import NDArray
from torch import nn

from tableclean.errors import LearningInputError
from tableclean.learning.dmp import DmpConfig, rollout, rollout_torch
from tableclean.learning.planner import DdmpOutputs, Planner, PlanOptions, PlanResult

#: Image (rows, columns, channels) of paper 2: the right 480 x 480 of the frame resized to 200 x 200.
DDMP_IMAGE_SHAPE = (200, 200, 3)
#: DMPs: x [m], y [m], yaw [rad].
DDMP_DOFS = 3
#: Batches up to this size roll out in numpy, one motion at a time; larger ones in one torch pass.
_NUMPY_ROLLOUT_MAX_BATCH = 8


@dataclass(frozen=True)
class DdmpPlannerConfig:
    """Architecture and DMP settings of the Deep-DMP planner.

    Attributes:
        conv_channels: output channels of the three 3 x 3 convolutions; paper 2 fixes 32 for
            the last and does not give the others. Default (8, 8, 32): it finds the marker to
            0.3 px in the tests and plans in ~5 ms where (16, 16, 32) takes twice as long.
        hidden: widths of the two fully connected ReLU layers. Default (100, 100).
        n_samples: samples N of a planned motion (480 in paper 2).
        tau: default duration of the motion [s].
        start: default start (x [m], y [m], yaw [rad]) of the DMPs.
        goal: default goal (x [m], y [m], yaw [rad]) of the DMPs.
        dmp: DMP constants (stiffness, clock decay) of the rollout.
        learned_temperature: scale the reduced feature map by a learned gain e^t before the
            softmax (t starts at 0), the learned temperature of the soft-argmax of Levine et
            al., paper 2's ref. [7]; paper 2 names none. A sharper map leaves less probability
            on the background, which pulls the soft-argmax toward the image centre. Default
            False: paper 2's network as written.
    """

    conv_channels: tuple[int, int, int] = (8, 8, 32)
    hidden: tuple[int, int] = (100, 100)
    n_samples: int = 480
    tau: float = 1.0
    start: tuple[float, float, float] = (0.0, 0.0, 0.0)
    goal: tuple[float, float, float] = (0.0, 0.0, 0.0)
    dmp: DmpConfig = field(default_factory=DmpConfig)
    learned_temperature: bool = False

    def __post_init__(self) -> None:
        put = object.__setattr__
        put(self, "conv_channels", tuple(int(c) for c in self.conv_channels))
        put(self, "hidden", tuple(int(h) for h in self.hidden))
        put(self, "start", tuple(float(v) for v in self.start))
        put(self, "goal", tuple(float(v) for v in self.goal))
        if isinstance(self.dmp, dict):
            put(self, "dmp", DmpConfig(**self.dmp))
        if len(self.conv_channels) != 3 or min(self.conv_channels) < 1:
            raise LearningInputError(f"conv_channels: expected 3 positive widths, got {self.conv_channels}.")
        if len(self.hidden) != 2 or min(self.hidden) < 1:
            raise LearningInputError(f"hidden: expected 2 positive widths, got {self.hidden}.")
        if self.n_samples < 2 or not (np.isfinite(self.tau) and self.tau > 0):
            raise LearningInputError(
                f"n_samples >= 2 and tau > 0 expected, got {self.n_samples}, {self.tau}."
            )
        if len(self.start) != DDMP_DOFS or len(self.goal) != DDMP_DOFS:
            raise LearningInputError("start and goal: expected 3 values (x [m], y [m], yaw [rad]).")

    def to_json(self) -> str:
        """Canonical JSON (sorted keys)."""
        return json.dumps(asdict(self), sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> DdmpPlannerConfig:
        """The config from :meth:`to_json`."""
        return cls(**json.loads(text))


def spatial_soft_argmax(feature_map: torch.Tensor) -> torch.Tensor:
    """Spatial soft-argmax of paper 2, eqs. 3-4, on one feature map per batch item.

    p = softmax over all H W pixels of F; x = sum_kl p_kl (k - H/2) / (H/2) (row k),
    y = sum_kl p_kl (l - W/2) / (W/2) (column l). For 200 x 200 that is (index - 100) / 100.

    Args:
        feature_map: (B, H, W) float logits.

    Returns:
        (B, 2) float (x, y) in [-1, 1).
    """
    batch, height, width = feature_map.shape
    probabilities = torch.softmax(feature_map.reshape(batch, -1), dim=-1).reshape(batch, height, width)
    dtype, device = feature_map.dtype, feature_map.device
    rows = (torch.arange(height, dtype=dtype, device=device) - height / 2) / (height / 2)
    cols = (torch.arange(width, dtype=dtype, device=device) - width / 2) / (width / 2)
    x = (probabilities.sum(2) * rows).sum(1)  # marginal over rows
    y = (probabilities.sum(1) * cols).sum(1)  # marginal over columns
    return torch.stack([x, y], dim=-1)


def position_to_px(position: torch.Tensor, size: int = DDMP_IMAGE_SHAPE[0]) -> torch.Tensor:
    """Soft-argmax (x, y) in [-1, 1) -> (column, row) [px], the layout of ``SweepDemo.object_px``."""
    half = size / 2
    return torch.stack([position[..., 1] * half + half, position[..., 0] * half + half], dim=-1)


def px_to_position(object_px: torch.Tensor, size: int = DDMP_IMAGE_SHAPE[0]) -> torch.Tensor:
    """(column, row) [px] -> soft-argmax (x, y) = ((row - 100) / 100, (column - 100) / 100) for 200 px."""
    half = size / 2
    return torch.stack([(object_px[..., 1] - half) / half, (object_px[..., 0] - half) / half], dim=-1)


class DdmpNetwork(nn.Module):
    """The CNN of paper 2 (Fig. 6); see the module docstring.

    Args:
        config: the architecture.
    """

    forcing_mean: torch.Tensor
    forcing_std: torch.Tensor

    def __init__(self, config: DdmpPlannerConfig) -> None:
        super().__init__()
        self.config = config
        c1, c2, c3 = config.conv_channels
        self.convs = nn.Sequential(
            nn.Conv2d(3, c1, 3, stride=1, padding="same"),
            nn.ReLU(inplace=True),
            nn.Conv2d(c1, c2, 3, stride=1, padding="same"),
            nn.ReLU(inplace=True),
            nn.Conv2d(c2, c3, 3, stride=1, padding="same"),
            nn.ReLU(inplace=True),
        )
        h1, h2 = config.hidden
        self.fc = nn.Sequential(
            nn.Linear(3, h1),
            nn.ReLU(inplace=True),
            nn.Linear(h1, h2),
            nn.ReLU(inplace=True),
            nn.Linear(h2, DDMP_DOFS),
        )
        self.register_buffer("forcing_mean", torch.zeros(DDMP_DOFS))
        self.register_buffer("forcing_std", torch.ones(DDMP_DOFS))
        #: log of the soft-argmax gain (``learned_temperature``), or None.
        self.log_gain = nn.Parameter(torch.zeros(())) if config.learned_temperature else None

    def vision_parameters(self) -> list[nn.Parameter]:
        """The parameters before the soft-argmax: the convolutions and the gain (training stage 1)."""
        return [*self.convs.parameters(), *([self.log_gain] if self.log_gain is not None else [])]

    def position(self, images: torch.Tensor) -> torch.Tensor:
        """(B, 3, 200, 200) RGB in [0, 1] -> (B, 2) soft-argmax (x, y) in [-1, 1); convs run once."""
        # channels-last (NHWC) lets oneDNN run the full-resolution 3 x 3 convolutions ~1.6x faster
        features = self.convs((images * 2.0 - 1.0).contiguous(memory_format=torch.channels_last))
        reduced = features.mean(dim=1).float()
        if self.log_gain is not None:
            reduced = reduced * self.log_gain.exp()
        return spatial_soft_argmax(reduced)

    def forcing(self, position: torch.Tensor, clock: torch.Tensor) -> torch.Tensor:
        """Forcing terms (B, N, 3) [m, m, rad] for positions (B, 2) and clock samples (B, N) or (N,)."""
        batch = position.shape[0]
        s = clock.to(position.dtype).expand(batch, -1) if clock.ndim == 1 else clock.to(position.dtype)
        inputs = torch.cat([position[:, None, :].expand(-1, s.shape[1], -1), (2.0 * s - 1.0)[..., None]], -1)
        normalised = self.fc(inputs).float()
        return normalised * self.forcing_std + self.forcing_mean

    def normalised_forcing(self, forcing: torch.Tensor) -> torch.Tensor:
        """Forcing terms (..., 3) in the network's normalised units (for the MSE)."""
        return (forcing - self.forcing_mean) / self.forcing_std

    def forward(
        self,
        images: torch.Tensor | None,
        clock: torch.Tensor,
        position: torch.Tensor | None = None,
        index: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Images (U, 3, 200, 200), clock (B, N) or (N,) -> forcing (B, N, 3), position (B, 2).

        Without ``index``, U = B: one image per motion. With ``index`` (B,) int64, item b uses
        the soft-argmax of image ``index[b]``, so the convolutions run once per distinct image
        of a batch of data points (training, ``train.py``). A given ``position`` (B, 2)
        replaces the soft-argmax and the convolutions do not run (``images`` may be None):
        training stage 2 feeds the marker position (paper 2, III-A.3).
        """
        if position is None:
            if images is None:
                raise LearningInputError("forward: give images or positions.")
            position = self.position(images)
            if index is not None:
                position = position[index]
        return self.forcing(position, clock), position

    @torch.no_grad()
    def set_forcing_statistics(self, forcing: NDArray[np.float64]) -> None:
        """Set the output de-normalisation from training forcing terms (M, N, 3): mean and std per DoF."""
        values = np.asarray(forcing, dtype=np.float64).reshape(-1, DDMP_DOFS)
        if values.shape[0] < 1 or not np.all(np.isfinite(values)):
            raise LearningInputError("forcing: expected finite (M, N, 3) training forcing terms.")
        std = np.maximum(values.std(axis=0), 1e-6)  # a constant DoF gets unit scale, not 0 / 0
        self.forcing_mean.copy_(torch.as_tensor(values.mean(axis=0), dtype=torch.float32))
        self.forcing_std.copy_(torch.as_tensor(std, dtype=torch.float32))


def _dof_values(name: str, value: object, default: tuple[float, ...], batch: int) -> torch.Tensor:
    """(B, 3) float64 start or goal from an option (None, (3,) or (B, 3))."""
    array = np.asarray(default if value is None else value, dtype=np.float64)
    if array.shape == (DDMP_DOFS,):
        array = np.broadcast_to(array, (batch, DDMP_DOFS))
    if array.shape != (batch, DDMP_DOFS) or not np.all(np.isfinite(array)):
        raise LearningInputError(
            f"{name}: expected finite (3,) or ({batch}, 3) values (x [m], y [m], yaw [rad]), "
            f"got {array.shape}."
        )
    return torch.tensor(array)


class DdmpPlanner(Planner[DdmpOutputs]):
    """Paper 2's planner behind :class:`~tableclean.learning.planner.Planner`.

    ``plan(image, PlanOptions(start, goal, tau))`` returns the (N, 3) motion (x [m], y [m],
    yaw [rad]) from the DMP rollout, no covariance, and
    :class:`~tableclean.learning.planner.DdmpOutputs` (forcing terms, clock, soft-argmax).

    Args:
        config: architecture and DMP defaults.
        network: an existing network of that config; None builds one.
    """

    kind: ClassVar[str] = "ddmp"
    image_shape: ClassVar[tuple[int, int, int]] = DDMP_IMAGE_SHAPE

    def __init__(self, config: DdmpPlannerConfig | None = None, network: DdmpNetwork | None = None) -> None:
        self.config = config or DdmpPlannerConfig()
        self._network = network if network is not None else DdmpNetwork(self.config)

    @property
    def network(self) -> DdmpNetwork:
        """The :class:`DdmpNetwork`."""
        return self._network

    @classmethod
    def from_payload(cls, payload: dict[str, Any]) -> DdmpPlanner:
        """The planner of a checkpoint payload (see ``checkpoint.py``), in eval mode."""
        planner = cls(DdmpPlannerConfig.from_json(payload["planner_config"]))
        planner.network.load_state_dict(payload["model"])
        planner.network.eval()
        return planner

    def clock(self) -> NDArray[np.float64]:
        """(N,) clock samples s_n = exp(-alpha_s n / (N - 1)) of a planned motion (any tau)."""
        n = self.config.n_samples
        return np.exp(-self.config.dmp.alpha_s * np.arange(n) / (n - 1))

    @torch.no_grad()
    def _plan_batch(self, images: torch.Tensor, options: PlanOptions) -> PlanResult[DdmpOutputs]:
        if options.task is not None:
            raise LearningInputError("task: the Deep-DMP planner has one task, the sweep; pass no task.")
        cfg = self.config
        batch = images.shape[0]
        tau = cfg.tau if options.tau is None else float(options.tau)
        if not (np.isfinite(tau) and tau > 0):
            raise LearningInputError(f"tau: expected a duration > 0 [s], got {options.tau!r}.")
        start = _dof_values("start", options.start, cfg.start, batch)
        goal = _dof_values("goal", options.goal, cfg.goal, batch)
        s = self.clock()
        forcing, position = self.network(images, torch.as_tensor(s, dtype=torch.float32))
        dt = tau / (cfg.n_samples - 1)
        forcing64 = forcing.double()
        if batch <= _NUMPY_ROLLOUT_MAX_BATCH:
            # numpy's loop over the 480 steps takes ~2 ms per motion, torch's ~20 ms per batch
            steps = [
                rollout(f, x0, g, tau, dt, cfg.dmp)
                for f, x0, g in zip(forcing64.numpy(), start.numpy(), goal.numpy(), strict=True)
            ]
            positions, times = np.stack([step.x for step in steps]), steps[0].t
        else:
            motion = rollout_torch(forcing64, start, goal, tau, dt, cfg.dmp)
            positions, times = motion.x.numpy(), motion.t.numpy()
        position64 = position.double()
        raw = DdmpOutputs(
            forcing.double().numpy(),
            np.broadcast_to(s, (batch, s.size)).copy(),
            position64.numpy(),
            position_to_px(position64).numpy(),
        )
        return PlanResult(positions, times, None, raw)
