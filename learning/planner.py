"""The planner interface: image in, trajectory out, whichever network is behind it.

The pipeline holds a :class:`Planner` and calls :meth:`Planner.plan` (one image) or
:meth:`Planner.plan_many` (a batch) without knowing which planner it has:

- :class:`~tableclean.learning.gmm_planner.GmmPlanner` (paper 1, II-B): the virtual image,
  (240, 320, 3), to a 5-component GMM over (t, x, y); GMR gives a 200-point (x, y) path [m] with
  a (2, 2) covariance per point [m^2].
- :class:`~tableclean.learning.ddmp_planner.DdmpPlanner` (paper 2, III-A): the 200 x 200
  camera image to the forcing terms of the x, y and yaw DMPs, rolled out into a 480-sample
  (x, y, yaw) motion [m, m, rad]; it has no covariance.

:func:`load` opens a checkpoint written by ``tableclean train`` (``tableclean.learning.train``)
and returns the right planner. Images are RGB, channels last, uint8 (0-255) or float in [0, 1];
anything else (wrong size, channels first, RGBA, another dtype, NaN) raises
:class:`~tableclean.errors.ImageFormatError` with what was expected.
"""

from __future__ import annotations

import abc
import hashlib
import os
from dataclasses import dataclass
from typing import Any, ClassVar, Generic, NamedTuple, TypeVar

import numpy as np
import torch
from numpy.typing import ArrayLike, NDArray

from tableclean.errors import CheckpointError, ImageFormatError, LearningInputError

FloatArray = NDArray[np.float64]


class GmmOutputs(NamedTuple):
    """Raw outputs of the GMM planner (paper 1, II-B), batched over B images.

    Time is normalised inside the model: t = n / (N - 1) in [0, 1] for sample n.

    Attributes:
        outputs: (B, 45) float64 network outputs (means, then Cholesky entries with log diagonal).
        means: (B, 5, 3) float64 component means over (t [-], x [m], y [m]).
        covariances: (B, 5, 3, 3) float64 component covariances.
    """

    outputs: FloatArray
    means: FloatArray
    covariances: FloatArray


class DdmpOutputs(NamedTuple):
    """Raw outputs of the Deep-DMP planner (paper 2, III-A), batched over B images.

    Attributes:
        forcing_terms: (B, N, 3) float64 forcing terms F of the x, y and yaw DMPs [m, m, rad].
        clock: (B, N) float64 DMP clock s at each sample (paper 2 eq. 1).
        position: (B, 2) float64 soft-argmax position (x, y) in [-1, 1) (paper 2 eqs. 3-4:
            x from the row index, y from the column index, (index - 100) / 100).
        position_px: (B, 2) float64 the same position as (column, row) [px], the layout of
            ``SweepDemo.object_px``.
    """

    forcing_terms: FloatArray
    clock: FloatArray
    position: FloatArray
    position_px: FloatArray


RawT = TypeVar("RawT", GmmOutputs, DdmpOutputs)


class PlanResult(NamedTuple, Generic[RawT]):
    """A planned motion; batched (leading B) from :meth:`Planner.plan_many`, single from ``plan``.

    Attributes:
        trajectory: (N, D) float64 positions: (200, 2) (x, y) [m] for the GMM planner,
            (480, 3) (x [m], y [m], yaw [rad]) for the Deep-DMP planner.
        times: (N,) float64 sample times [s] for a DMP, or the sample index n for the GMM.
        covariance: (N, D, D) float64 per-point covariance [m^2], or None (Deep-DMP).
        raw: the network's own outputs, :class:`GmmOutputs` or :class:`DdmpOutputs`.
    """

    trajectory: FloatArray
    times: FloatArray
    covariance: FloatArray | None
    raw: RawT


@dataclass(frozen=True)
class PlanOptions:
    """Per-call settings of :meth:`Planner.plan`; the GMM planner takes only ``task``.

    Attributes:
        start: (D,) or (B, D) start of the DMPs (x [m], y [m], yaw [rad]); None: the planner's default.
        goal: (D,) or (B, D) goal of the DMPs; None: the planner's default. Changing it keeps
            convergence to it, as for a plain DMP (paper 2 eq. 2).
        tau: duration of the motion [s] (temporal scaling, paper 2 eq. 1); None: the default.
        task: GMM planner only: the wipe task of the dirt (``"wipe-marker"`` or
            ``"wipe-lentils"``), for a planner whose sets of outputs are split by task
            (``GmmPlannerConfig.dedicated_tasks``); None: the image alone decides.
    """

    start: ArrayLike | None = None
    goal: ArrayLike | None = None
    tau: float | None = None
    task: str | None = None


def check_images(images: object, shape: tuple[int, int, int], *, batched: bool) -> torch.Tensor:
    """Validate images where they enter a planner; return them as (B, 3, H, W) float32 in [0, 1].

    Args:
        images: (H, W, 3) (``batched=False``) or (B, H, W, 3) RGB, uint8 or float in [0, 1];
            numpy array or torch tensor.
        shape: (H, W, 3) the planner expects.
        batched: whether a leading batch axis is expected.

    Raises:
        ImageFormatError: wrong type, size, channel order or count, dtype, range, or NaN.
    """
    if isinstance(images, torch.Tensor):
        images = images.detach().cpu().numpy()
    if not isinstance(images, np.ndarray):
        raise ImageFormatError(
            f"image: expected a numpy array or torch tensor of shape {shape}, got {type(images).__name__}."
        )
    array: NDArray[Any] = images
    want = (*(("B",) if batched else ()), *shape)
    lead = 1 if batched else 0
    if array.ndim != len(want) or (batched and array.shape[0] < 1):
        raise ImageFormatError(f"image: expected shape {want}, got {array.shape}.")
    got = tuple(array.shape[lead:])
    if got != shape:
        height, width, _ = shape
        if got == (3, height, width):
            hint = "it is channels-first (3, H, W); pass channels-last RGB, e.g. image.transpose(1, 2, 0)"
        elif got == (width, height, 3):
            hint = "its rows and columns are swapped; pass (rows, columns, 3)"
        elif got[:2] == (height, width):
            hint = f"it has {got[2]} channels; pass RGB (drop alpha, or stack a grey image 3 times)"
        else:
            hint = "resize it first (the GMM planner takes the 320 x 240 virtual image, the D-DMP 200 x 200)"
        raise ImageFormatError(f"image: expected shape {shape} (rows, columns, RGB), got {got}: {hint}.")
    if array.dtype == np.uint8:
        pixels = array.astype(np.float32) / np.float32(255.0)
    elif np.issubdtype(array.dtype, np.floating):
        pixels = array.astype(np.float32)
        if not np.all(np.isfinite(pixels)):
            raise ImageFormatError("image: holds NaN or infinite values; pass a finite image.")
        if pixels.size and (float(pixels.min()) < 0.0 or float(pixels.max()) > 1.0):
            raise ImageFormatError(
                f"image: a float image must lie in [0, 1], got [{pixels.min():.3g}, {pixels.max():.3g}]; "
                "divide 0-255 values by 255 or pass uint8."
            )
    else:
        raise ImageFormatError(
            f"image: expected dtype uint8 (0-255) or float in [0, 1], got {array.dtype}; convert it first."
        )
    if not batched:
        pixels = pixels[None]
    return torch.from_numpy(np.ascontiguousarray(pixels.transpose(0, 3, 1, 2)))


def _first(result: PlanResult[RawT]) -> PlanResult[RawT]:
    raw = type(result.raw)(*(field[0] for field in result.raw))
    covariance = None if result.covariance is None else result.covariance[0]
    return PlanResult(result.trajectory[0], result.times, covariance, raw)


class Planner(abc.ABC, Generic[RawT]):
    """An image-to-motion planner; subclasses implement :meth:`_plan_batch` only.

    ``Planner[GmmOutputs]`` or ``Planner[DdmpOutputs]``: the type of :attr:`PlanResult.raw`.

    Attributes:
        kind: ``"gmm"`` or ``"ddmp"``, the name in checkpoints and on the command line.
        image_shape: (H, W, 3) of the input image.
    """

    kind: ClassVar[str]
    image_shape: ClassVar[tuple[int, int, int]]

    @abc.abstractmethod
    def _plan_batch(self, images: torch.Tensor, options: PlanOptions) -> PlanResult[RawT]:
        """Plan for validated (B, 3, H, W) float32 images in [0, 1]; batched result."""

    @property
    @abc.abstractmethod
    def network(self) -> torch.nn.Module:
        """The torch module (for training and state dicts)."""

    def weights_checksum(self) -> str:
        """SHA-256 hex digest of the planner's kind and weights (each tensor's name, dtype, shape, bytes).

        Two checkpoints of the same weights have the same digest whatever else they hold
        (training history, the data set's record): it names the planner itself.
        """
        digest = hashlib.sha256(self.kind.encode())
        for name, tensor in sorted(self.network.state_dict().items()):
            values = tensor.detach().cpu().contiguous()
            digest.update(f"\n{name}|{values.dtype}|{tuple(values.shape)}\n".encode())
            digest.update(values.numpy().tobytes())
        return digest.hexdigest()

    def plan_many(
        self, images: ArrayLike | torch.Tensor, options: PlanOptions | None = None
    ) -> PlanResult[RawT]:
        """Plan one motion per image, in one batched forward pass.

        Args:
            images: (B, H, W, 3) RGB images, uint8 or float in [0, 1].
            options: start, goal and duration of a DMP planner; None for the defaults.

        Returns:
            A :class:`PlanResult` whose fields have a leading batch axis B (``times`` excepted).

        Raises:
            ImageFormatError: bad images (see :func:`check_images`).
            LearningInputError: options the planner does not take or of the wrong shape.
        """
        batch = check_images(images, self.image_shape, batched=True)
        return self._plan_batch(batch, options or PlanOptions())

    def plan(self, image: ArrayLike | torch.Tensor, options: PlanOptions | None = None) -> PlanResult[RawT]:
        """Plan the motion for one image: :meth:`plan_many` on a batch of one.

        Args:
            image: (H, W, 3) RGB image, uint8 or float in [0, 1].
            options: see :meth:`plan_many`.

        Returns:
            A :class:`PlanResult` without the batch axis.
        """
        batch = check_images(image, self.image_shape, batched=False)
        return _first(self._plan_batch(batch, options or PlanOptions()))


def load(path: str | os.PathLike[str]) -> Planner[Any]:
    """Load a planner from a checkpoint of ``tableclean train``, in eval mode on the CPU.

    Args:
        path: ``checkpoint.pt`` (read with ``torch.load(weights_only=True)``).

    Returns:
        A :class:`~tableclean.learning.gmm_planner.GmmPlanner` or
        :class:`~tableclean.learning.ddmp_planner.DdmpPlanner`.

    Raises:
        CheckpointError: missing, corrupt or of an unknown planner.
    """
    # Imported here: both planner modules import this one for the base class.
    from tableclean.learning.checkpoint import read_checkpoint
    from tableclean.learning.ddmp_planner import DdmpPlanner
    from tableclean.learning.gmm_planner import GmmPlanner

    payload = read_checkpoint(path)
    kinds: dict[str, type[GmmPlanner] | type[DdmpPlanner]] = {"gmm": GmmPlanner, "ddmp": DdmpPlanner}
    kind = payload.get("planner")
    if kind not in kinds:
        raise CheckpointError(f"{path}: planner {kind!r} is unknown; expected one of {', '.join(kinds)}.")
    try:
        return kinds[kind].from_payload(payload)
    except (KeyError, RuntimeError, LearningInputError) as exc:
        raise CheckpointError(
            f"{path}: the checkpoint does not hold a valid {kind} planner ({exc})."
        ) from exc
