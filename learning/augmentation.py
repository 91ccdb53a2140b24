r"""Data augmentation of the demonstration sets, on the fly and deterministic.

Every variant is a pure function of (seed, index, epoch): its random generator is
``numpy.random.default_rng((seed, index, epoch))``, so a DataLoader with any number
of workers, or a resumed run, sees the same images. ``index`` is the augmented
index ``k = demo * factor + variant``; variant 0 is the demo unchanged. With
``vary_with_epoch=False`` the epoch is ignored and the augmented set is fixed, as
the materialised set of paper 1 was; :func:`materialise` writes it to disk.

Paper 1 (III-B), wipe sets. "First the position of both images and trajectories
was randomly shifted to augment the cleaning area, second the illumination
intensity and color was artificially modified, and third the background around
the dirty spots was substituted with random perlin noise or a random uniform
color", with additive noise (paper 1, I): 659 demos became 13,839, a factor of 21.
:class:`WipeAugmenter` applies, in this order:

1. a shift by a whole number of pixels (dr, dc), with the trajectory moved by the
   same distance in metres. The virtual image has h = 240 px/m and
   (column, row) = ((y + 2/3) h, (x + 1) h) (paper 1 eq. 3), so
   (x, y) -> (x + dr / h, y + dc / h). Pixels that enter at the border repeat the
   edge. The shift range is cut so that the trajectory stays in the image;
2. the background replaced by fractal Perlin noise or a uniform colour, keeping
   the dirt. The dirt mask is the caller's, or else :func:`dirt_mask`: the pixels
   whose largest per-channel |log| ratio to the table colour exceeds a threshold,
   grown by a pixel. Off-table pixels far from the table colour count as dirt
   then and are kept; pass a mask to replace them too;
3. the illumination: a gain and a per-channel tint multiply the image;
4. optionally (``blur_sigma_max`` > 0, not in paper 1) a Gaussian blur of random width:
   the virtual view of a lower table is upsampled more from the camera image, so it is
   softer than the recording height's;
5. additive Gaussian noise.

Paper 2 (III-A.2), sweep sets. The marker is covered by a patch of table colour
(Fig. 5a, :func:`cover_marker`); an object image is inserted at a random position
for pretraining the convolutions (Fig. 5b); or the marker is replaced by an
object (Fig. 5c). Objects are :class:`ObjectPatch` images with an alpha mask,
given by the caller. :class:`SweepAugmenter` does either of the last two.
"""

from __future__ import annotations

import hashlib
import math
import os
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, replace
from typing import Any, Literal, NamedTuple

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from tableclean.errors import LearningInputError
from tableclean.learning.demo_dataset import (
    SWEEP_IMAGE_SHAPE,
    TRAJECTORY_POINTS,
    VIRTUAL_IMAGE_SHAPE,
    DatasetWriter,
    DemoDataset,
    DemoSplit,
    DemoT,
    SweepDemo,
    WipeDemo,
)

FloatArray = NDArray[np.float64]
ByteImage = NDArray[np.uint8]
BoolImage = NDArray[np.bool_]

#: Virtual camera resolution [px/m] (paper 1 eq. 3).
VIRTUAL_PX_PER_M = 240.0
#: Offsets of paper 1 eq. 3 [m]: row = (x + 1) h, column = (y + 2/3) h.
VIRTUAL_ORIGIN_M = (1.0, 2.0 / 3.0)
#: Default table colour (RGB), the same light beech top the simulator draws.
TABLE_RGB = (206, 184, 150)
#: Variants per demo in paper 1: 659 demos -> 13,839 images.
PAPER_FACTOR = 21


def split_augmented_index(index: int, factor: int) -> tuple[int, int]:
    """(demo, variant) of augmented index ``index``: ``(index // factor, index % factor)``."""
    return index // factor, index % factor


def _rng(seed: int, index: int, epoch: int, vary_with_epoch: bool) -> np.random.Generator:
    if index < 0 or epoch < 0:
        raise LearningInputError(f"index and epoch: expected non-negative integers, got {index} and {epoch}.")
    return np.random.default_rng((seed, index, epoch if vary_with_epoch else 0))


def _check_range(name: str, value: tuple[float, float], low: float, high: float) -> None:
    if len(value) != 2 or not low <= value[0] <= value[1] <= high:
        raise LearningInputError(
            f"{name}: expected (min, max) with {low} <= min <= max <= {high}, got {value}."
        )


def _check_common(factor: int, seed: int) -> None:
    if isinstance(factor, bool) or not isinstance(factor, int) or factor < 1:
        raise LearningInputError(f"factor: expected an integer >= 1, got {factor!r}.")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise LearningInputError(f"seed: expected a non-negative integer, got {seed!r}.")


def _check_image(name: str, image: ArrayLike, shape: tuple[int, int, int]) -> ByteImage:
    array = np.asarray(image)
    if array.shape != shape or array.dtype != np.uint8:
        raise LearningInputError(
            f"{name}: expected a uint8 RGB image of shape {shape}, got {array.dtype} {array.shape}."
        )
    return array


# --------------------------------------------------------------------------- noise and masks


def _fade(t: NDArray[np.float32]) -> NDArray[np.float32]:
    faded: NDArray[np.float32] = (t * t * t * (t * (t * 6.0 - 15.0) + 10.0)).astype(np.float32, copy=False)
    return faded


def perlin_noise(shape: tuple[int, int], cells: tuple[int, int], rng: np.random.Generator) -> FloatArray:
    """Gradient (Perlin) noise on a grid of ``cells``, vectorised.

    Random unit gradients sit on the (cells + 1) lattice corners; each pixel blends the
    four corner dot products with the quintic fade 6t^5 - 15t^4 + 10t^3.

    Args:
        shape: (H, W) of the output [px].
        cells: (rows, columns) of lattice cells across the image, each >= 1.
        rng: generator of the gradients.

    Returns:
        (H, W) float64 noise in [-1, 1], zero on the lattice corners.
    """
    height, width = shape
    cy, cx = cells
    if min(height, width, cy, cx) < 1:
        raise LearningInputError(f"shape and cells: expected positive sizes, got {shape} and {cells}.")
    angles = rng.uniform(0.0, 2.0 * np.pi, (cy + 1, cx + 1))
    # float32 throughout: the noise is a texture, and the image is 8-bit.
    grad_x, grad_y = np.cos(angles).astype(np.float32), np.sin(angles).astype(np.float32)
    ys = ((np.arange(height) + 0.5) * cy / height).astype(np.float32)
    xs = ((np.arange(width) + 0.5) * cx / width).astype(np.float32)
    iy = np.minimum(ys.astype(np.int64), cy - 1)
    ix = np.minimum(xs.astype(np.int64), cx - 1)
    fy, fx = (ys - iy.astype(np.float32))[:, None], (xs - ix.astype(np.float32))[None, :]

    def corner(a: int, b: int) -> NDArray[np.float32]:
        # Row gather then column gather: two cheap 1-D takes instead of one 2-D fancy index.
        rows = iy + a
        return grad_x[rows][:, ix + b] * (fx - b) + grad_y[rows][:, ix + b] * (fy - a)

    u, v = _fade(fx), _fade(fy)
    n00, n01, n10, n11 = corner(0, 0), corner(0, 1), corner(1, 0), corner(1, 1)
    top = n00 + u * (n01 - n00)
    bottom = n10 + u * (n11 - n10)
    return np.clip((top + v * (bottom - top)) * math.sqrt(2.0), -1.0, 1.0)


def fractal_noise(
    shape: tuple[int, int], base_cells: int, octaves: int, rng: np.random.Generator, persistence: float = 0.5
) -> FloatArray:
    """Fractal Perlin noise: octaves of doubling frequency and ``persistence``-scaled amplitude.

    Args:
        shape: (H, W) [px].
        base_cells: lattice cells across the shorter side in the first octave.
        octaves: number of octaves, >= 1.
        rng: generator of the gradients.
        persistence: amplitude ratio between octaves.

    Returns:
        (H, W) float64 noise stretched to [0, 1].
    """
    if octaves < 1 or base_cells < 1:
        raise LearningInputError(f"octaves and base_cells: expected >= 1, got {octaves} and {base_cells}.")
    height, width = shape
    total = np.zeros(shape)
    for octave in range(octaves):
        cells = base_cells * 2**octave
        scale = cells / min(height, width)
        total += persistence**octave * perlin_noise(
            shape, (max(1, round(height * scale)), max(1, round(width * scale))), rng
        )
    low, high = float(total.min()), float(total.max())
    return (total - low) / (high - low) if high > low else np.zeros(shape)


@dataclass(frozen=True)
class DirtMaskConfig:
    """How :func:`dirt_mask` finds dirt by colour distance from the table.

    Attributes:
        table_rgb: the table colour (RGB, 0-255).
        threshold: smallest max-over-channels |log((pixel + 1) / (table + 1))| of dirt; 0.3
            is a 35 % change in one channel, above the table grain (under 10 %), the rule of
            ``vision``'s segmentation.
        grow_px: dilation of the mask [px], to keep the anti-aliased rim of strokes and lentils.
    """

    table_rgb: tuple[int, int, int] = TABLE_RGB
    threshold: float = 0.3
    grow_px: int = 1

    def __post_init__(self) -> None:
        if len(self.table_rgb) != 3 or not all(0 <= c <= 255 for c in self.table_rgb):
            raise LearningInputError(f"table_rgb: expected 3 values in 0..255, got {self.table_rgb}.")
        if not self.threshold > 0.0 or self.grow_px < 0:
            raise LearningInputError(
                f"threshold > 0 and grow_px >= 0 expected, got {self.threshold} and {self.grow_px}."
            )


def dirt_mask(image: ArrayLike, config: DirtMaskConfig = DirtMaskConfig()) -> BoolImage:
    """Pixels that differ from the table colour: the dirt to keep when the background changes.

    Args:
        image: (H, W, 3) uint8 RGB.
        config: table colour, threshold and growth.

    Returns:
        (H, W) bool, True on dirt.
    """
    array = np.asarray(image)
    if array.ndim != 3 or array.shape[2] != 3 or array.dtype != np.uint8:
        raise LearningInputError(f"image: expected (H, W, 3) uint8 RGB, got {array.dtype} {array.shape}.")
    # A 256-entry table per channel: is level v more than threshold away from the table's level?
    levels = np.arange(256, dtype=np.float64)[None, :] + 1.0
    far = (
        np.abs(np.log(levels / (np.asarray(config.table_rgb, dtype=np.float64)[:, None] + 1.0)))
        > config.threshold
    )
    mask: BoolImage = far[0][array[..., 0]] | far[1][array[..., 1]] | far[2][array[..., 2]]
    for _ in range(config.grow_px):
        grown = mask.copy()
        grown[1:] |= mask[:-1]
        grown[:-1] |= mask[1:]
        grown[:, 1:] |= mask[:, :-1]
        grown[:, :-1] |= mask[:, 1:]
        mask = grown
    return mask


def _upsample2(image: FloatArray) -> FloatArray:
    """(h, w) -> (2h, 2w) bilinear, pixel centres aligned, edges repeated."""
    out = image
    for axis in (0, 1):
        n = out.shape[axis]
        centres = (np.arange(2 * n) + 0.5) / 2.0 - 0.5
        low = np.clip(np.floor(centres).astype(np.int64), 0, n - 1)
        high = np.minimum(low + 1, n - 1)
        weight = np.clip(centres - low, 0.0, 1.0)
        shape = (-1, 1) if axis == 0 else (1, -1)
        a, b = np.take(out, low, axis=axis), np.take(out, high, axis=axis)
        out = a + weight.reshape(shape) * (b - a)
    return out


def shift_image(image: NDArray[Any], shift_px: tuple[int, int]) -> NDArray[Any]:
    """Shift an image by whole pixels: ``out[r + dr, c + dc] = image[r, c]``; the edges repeat.

    Args:
        image: (H, W, ...) array.
        shift_px: (dr, dc) [px], rows down and columns right.

    Returns:
        An array of the same shape and dtype.
    """
    height, width = image.shape[:2]
    rows = np.clip(np.arange(height) - shift_px[0], 0, height - 1)
    cols = np.clip(np.arange(width) - shift_px[1], 0, width - 1)
    shifted: NDArray[Any] = image[rows][:, cols]  # two 1-D gathers: cheaper than one 2-D fancy index
    return shifted


# --------------------------------------------------------------------------- paper 1


@dataclass(frozen=True)
class WipeAugmentationConfig:
    """Settings of :class:`WipeAugmenter` (paper 1, III-B).

    Attributes:
        factor: variants per demo, the original included; 21 as in the paper.
        seed: seed of the augmentation.
        vary_with_epoch: new variants each epoch; False gives the paper's fixed set.
        max_shift_m: largest shift (x, y) [m]. 0.08 m spans most of the 0.3 m deep band the
            hand reaches, 0.12 m a quarter of the table's width, to "augment the cleaning area".
        edge_margin_px: the shifted trajectory stays this far inside the image [px].
        gain_range: illumination gain (min, max) [-]: dimmer to brighter room light.
        tint_range: per-channel colour factor (min, max) [-]: warm to cold light.
        uniform_probability: share of variants whose background becomes a uniform colour.
        perlin_probability: share whose background becomes Perlin noise (the rest keep the table).
        perlin_cells: lattice cells across the image height in the first octave; 3 gives
            blotches of a third of the image, like paper 1 Fig. 4c.
        perlin_octaves: octaves of the fractal noise.
        noise_sigma_max: largest standard deviation of the additive noise [0-255 levels];
            drawn uniformly in [0, max] per variant (the noise is triangular, not Gaussian).
        blur_sigma_max: largest standard deviation of the Gaussian blur [px], drawn uniformly
            in [0, max] per variant; 0 (the default, as paper 1) draws nothing and blurs
            nothing, so the variants are those of a config without it.
        dirt: the colour rule of :func:`dirt_mask` when the caller gives no mask.
    """

    factor: int = PAPER_FACTOR
    seed: int = 0
    vary_with_epoch: bool = True
    max_shift_m: tuple[float, float] = (0.08, 0.12)
    edge_margin_px: int = 2
    gain_range: tuple[float, float] = (0.6, 1.4)
    tint_range: tuple[float, float] = (0.85, 1.15)
    uniform_probability: float = 1.0 / 3.0
    perlin_probability: float = 1.0 / 3.0
    perlin_cells: int = 3
    perlin_octaves: int = 4
    noise_sigma_max: float = 6.0
    blur_sigma_max: float = 0.0
    dirt: DirtMaskConfig = field(default_factory=DirtMaskConfig)

    def __post_init__(self) -> None:
        _check_common(self.factor, self.seed)
        shift = tuple(self.max_shift_m)
        if len(shift) != 2 or not all(0.0 <= float(m) <= 1.0 for m in shift):
            raise LearningInputError(f"max_shift_m: expected (x, y) with each in [0, 1] [m], got {shift}.")
        _check_range("gain_range", self.gain_range, 0.0, 10.0)
        _check_range("tint_range", self.tint_range, 0.0, 10.0)
        p_u, p_p = self.uniform_probability, self.perlin_probability
        if not (0.0 <= p_u and 0.0 <= p_p and p_u + p_p <= 1.0):
            raise LearningInputError(
                f"background probabilities: expected >= 0 summing to <= 1, got {p_u}, {p_p}."
            )
        if self.perlin_cells < 1 or self.perlin_octaves < 1 or self.edge_margin_px < 0:
            raise LearningInputError("perlin_cells, perlin_octaves >= 1 and edge_margin_px >= 0 expected.")
        if not 0.0 <= self.noise_sigma_max <= 255.0:
            raise LearningInputError(f"noise_sigma_max: expected [0, 255], got {self.noise_sigma_max}.")
        if not 0.0 <= self.blur_sigma_max <= 5.0:  # also refuses NaN
            raise LearningInputError(f"blur_sigma_max: expected [0, 5] px, got {self.blur_sigma_max}.")


Background = Literal["table", "uniform", "perlin"]


class WipeAugmentationParams(NamedTuple):
    """What one wipe variant did.

    Attributes:
        variant: ``index % factor``; 0 is the original.
        shift_px: (dr, dc) [px]; the trajectory moved by (dr, dc) / 240 m in (x, y).
        gain: illumination gain [-].
        tint: (3,) per-channel factors [-].
        background: ``"table"`` (kept), ``"uniform"`` or ``"perlin"``.
        noise_sigma: standard deviation of the additive noise [levels].
        blur_sigma: standard deviation of the Gaussian blur [px]; 0: none.
    """

    variant: int
    shift_px: tuple[int, int]
    gain: float
    tint: tuple[float, float, float]
    background: Background
    noise_sigma: float
    blur_sigma: float = 0.0


class AugmentedWipe(NamedTuple):
    """A wipe variant.

    Attributes:
        image: (240, 320, 3) uint8 virtual image.
        trajectory: (200, 2) float64 trajectory (x, y) [m].
        params: what was done.
    """

    image: ByteImage
    trajectory: FloatArray
    params: WipeAugmentationParams


class WipeAugmenter:
    """Paper 1's augmentation of (virtual image, trajectory) pairs; see the module docstring.

    Args:
        config: the settings; defaults follow the paper (factor 21).
    """

    def __init__(self, config: WipeAugmentationConfig | None = None) -> None:
        self.config = config if config is not None else WipeAugmentationConfig()

    @property
    def factor(self) -> int:
        """Variants per demo, the original included."""
        return self.config.factor

    def _shift(self, rng: np.random.Generator, trajectory: FloatArray) -> tuple[int, int]:
        cfg = self.config
        shift = []
        for axis, size in ((0, VIRTUAL_IMAGE_SHAPE[0]), (1, VIRTUAL_IMAGE_SHAPE[1])):
            pixels = (trajectory[:, axis] + VIRTUAL_ORIGIN_M[axis]) * VIRTUAL_PX_PER_M
            reach = math.floor(cfg.max_shift_m[axis] * VIRTUAL_PX_PER_M)
            low = max(-reach, math.ceil(cfg.edge_margin_px - float(pixels.min())))
            high = min(reach, math.floor(size - 1 - cfg.edge_margin_px - float(pixels.max())))
            shift.append(int(rng.integers(low, high + 1)) if low <= high else 0)
        return shift[0], shift[1]

    def augment(
        self,
        image: ArrayLike,
        trajectory: ArrayLike,
        index: int,
        epoch: int = 0,
        mask: ArrayLike | None = None,
    ) -> AugmentedWipe:
        """Variant ``index % factor`` of one demo, keyed on (seed, index, epoch).

        Args:
            image: (240, 320, 3) uint8 virtual image.
            trajectory: (200, 2) trajectory (x, y) [m].
            index: augmented index ``demo * factor + variant``.
            epoch: the epoch (ignored with ``vary_with_epoch=False``).
            mask: (240, 320) bool dirt to keep; None finds it with :func:`dirt_mask`.

        Returns:
            The variant; variant 0 returns copies of the inputs.
        """
        cfg = self.config
        source = _check_image("image", image, VIRTUAL_IMAGE_SHAPE)
        path = np.asarray(trajectory, dtype=np.float64)
        if path.shape != (TRAJECTORY_POINTS, 2) or not np.all(np.isfinite(path)):
            raise LearningInputError(f"trajectory: expected finite (200, 2) [m], got {path.shape}.")
        variant = index % cfg.factor
        rng = _rng(cfg.seed, index, epoch, cfg.vary_with_epoch)
        if variant == 0:
            params = WipeAugmentationParams(0, (0, 0), 1.0, (1.0, 1.0, 1.0), "table", 0.0)
            return AugmentedWipe(source.copy(), path.copy(), params)
        shift = self._shift(rng, path)
        gain = float(rng.uniform(*cfg.gain_range))
        tint = tuple(float(t) for t in rng.uniform(*cfg.tint_range, size=3))
        draw = float(rng.uniform())
        background: Background = (
            "uniform"
            if draw < cfg.uniform_probability
            else "perlin"
            if draw < cfg.uniform_probability + cfg.perlin_probability
            else "table"
        )
        sigma = float(rng.uniform(0.0, cfg.noise_sigma_max))
        blur = float(rng.uniform(0.0, cfg.blur_sigma_max)) if cfg.blur_sigma_max > 0.0 else 0.0
        params = WipeAugmentationParams(
            variant, shift, gain, (tint[0], tint[1], tint[2]), background, sigma, blur
        )

        pixels = shift_image(source, shift).astype(np.float32)
        if background != "table":
            keep = dirt_mask(source, cfg.dirt) if mask is None else np.asarray(mask, dtype=bool)
            if keep.shape != VIRTUAL_IMAGE_SHAPE[:2]:
                raise LearningInputError(f"mask: expected (240, 320) bool, got {keep.shape}.")
            keep = shift_image(keep, shift)
            if background == "uniform":
                fill = np.broadcast_to(rng.uniform(0.0, 255.0, 3).astype(np.float32), pixels.shape)
            else:
                low, high = rng.uniform(0.0, 255.0, (2, 3))
                # Half resolution, then bilinear: the finest octave still has 5 samples a cell.
                half = (VIRTUAL_IMAGE_SHAPE[0] // 2, VIRTUAL_IMAGE_SHAPE[1] // 2)
                noise = _upsample2(fractal_noise(half, cfg.perlin_cells, cfg.perlin_octaves, rng))
                fill = (low + (high - low) * noise[:, :, None]).astype(np.float32)
            pixels = np.where(keep[:, :, None], pixels, fill)
        pixels *= np.float32(gain) * np.asarray(tint, dtype=np.float32)
        if blur > 0.0:  # before the sensor's noise, as the view's softness is the scene's
            pixels = np.asarray(
                cv2.GaussianBlur(pixels, (0, 0), blur, borderType=cv2.BORDER_REPLICATE), dtype=np.float32
            )
        if sigma > 0.0:
            # Zero mean, standard deviation sigma: the sum of two uniforms (triangular), which
            # is ten times cheaper to draw than Gaussian samples and looks the same in 8 bits.
            two = rng.random((2, *pixels.shape), dtype=np.float32)
            pixels += (two[0] + two[1] - np.float32(1.0)) * np.float32(sigma * math.sqrt(6.0))
        out = np.clip(np.rint(pixels), 0, 255).astype(np.uint8)
        moved = path + np.array([shift[0], shift[1]]) / VIRTUAL_PX_PER_M
        return AugmentedWipe(out, moved, params)

    def augment_arrays(
        self, image: ByteImage, trajectory: FloatArray, index: int, epoch: int
    ) -> tuple[ByteImage, FloatArray]:
        """:meth:`augment` without the parameters, for ``WipeTorchDataset``."""
        result = self.augment(image, trajectory, index, epoch)
        return result.image, result.trajectory

    def augment_demo(self, demo: WipeDemo, index: int, epoch: int = 0) -> WipeDemo:
        """A demo with its virtual image and trajectory augmented; joints, raw image and scene
        stay those of the recorded demonstration."""
        result = self.augment(demo.virtual_image, demo.trajectory, index, epoch)
        return replace(demo, virtual_image=result.image, trajectory=result.trajectory)

    def settings(self) -> dict[str, Any]:
        """The configuration as JSON-ready values."""
        return {"augmenter": "wipe", **asdict(self.config)}


# --------------------------------------------------------------------------- paper 2


@dataclass(frozen=True, eq=False)
class ObjectPatch:
    """An object image with its alpha mask, for inserting into sweep images (paper 2 Fig. 4).

    Attributes:
        rgb: (h, w, 3) uint8 RGB.
        alpha: (h, w) float64 opacity in [0, 1]; 0 outside the object.
    """

    rgb: ByteImage
    alpha: FloatArray

    def __post_init__(self) -> None:
        rgb, alpha = np.asarray(self.rgb), np.asarray(self.alpha, dtype=np.float64)
        if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8 or min(rgb.shape[:2]) < 1:
            raise LearningInputError(f"rgb: expected (h, w, 3) uint8, got {rgb.dtype} {rgb.shape}.")
        if alpha.shape != rgb.shape[:2] or not np.all((alpha >= 0.0) & (alpha <= 1.0)):
            raise LearningInputError(f"alpha: expected {rgb.shape[:2]} values in [0, 1], got {alpha.shape}.")
        if max(rgb.shape[:2]) > 100:
            raise LearningInputError(f"rgb: expected a patch of at most 100 px a side, got {rgb.shape[:2]}.")
        object.__setattr__(self, "rgb", rgb.copy())
        object.__setattr__(self, "alpha", alpha.copy())

    @classmethod
    def from_rgba(cls, rgba: ArrayLike) -> ObjectPatch:
        """From an (h, w, 4) uint8 RGBA image (alpha 0-255)."""
        array = np.asarray(rgba)
        if array.ndim != 3 or array.shape[2] != 4 or array.dtype != np.uint8:
            raise LearningInputError(f"rgba: expected (h, w, 4) uint8, got {array.dtype} {array.shape}.")
        return cls(array[:, :, :3], array[:, :, 3] / 255.0)

    def digest(self) -> str:
        """SHA-256 hex of the patch, to name it in settings."""
        return hashlib.sha256(self.rgb.tobytes() + self.alpha.tobytes()).hexdigest()


def cover_marker(
    image: ArrayLike,
    centre_px: ArrayLike,
    size_px: float,
    colour: tuple[int, int, int] | None = None,
    margin_px: int = 2,
) -> ByteImage:
    """Cover a square marker with a patch of table colour (paper 2 Fig. 5a).

    Args:
        image: (H, W, 3) uint8 RGB.
        centre_px: (2,) marker centre (column, row) [px].
        size_px: side of the marker [px].
        colour: the patch colour; None takes the median of a 2-px ring around the patch.
        margin_px: the patch is this much larger than the marker on each side [px].

    Returns:
        A new (H, W, 3) uint8 image.
    """
    out = np.array(image, dtype=np.uint8, copy=True)
    if out.ndim != 3 or out.shape[2] != 3:
        raise LearningInputError(f"image: expected (H, W, 3) uint8 RGB, got {out.shape}.")
    col, row = np.asarray(centre_px, dtype=np.float64)
    half = size_px / 2.0 + margin_px
    height, width = out.shape[:2]
    r0, r1 = max(0, math.floor(row - half)), min(height, math.ceil(row + half) + 1)
    c0, c1 = max(0, math.floor(col - half)), min(width, math.ceil(col + half) + 1)
    if r0 >= r1 or c0 >= c1:
        raise LearningInputError(
            f"centre_px: the marker at ({col}, {row}) lies outside the {width}x{height} image."
        )
    if colour is None:
        ring = np.zeros((height, width), dtype=bool)
        ring[max(0, r0 - 2) : r1 + 2, max(0, c0 - 2) : c1 + 2] = True
        ring[r0:r1, c0:c1] = False
        fill = np.median(out[ring], axis=0) if ring.any() else np.asarray(TABLE_RGB)
    else:
        fill = np.asarray(colour)
    out[r0:r1, c0:c1] = np.rint(fill).astype(np.uint8)
    return out


def paste_object(image: ArrayLike, patch: ObjectPatch, centre_px: ArrayLike) -> tuple[ByteImage, FloatArray]:
    """Alpha-composite ``patch`` into ``image`` with its centre near ``centre_px``; clipped at the edges.

    Args:
        image: (H, W, 3) uint8 RGB.
        patch: the object.
        centre_px: (2,) wanted centre (column, row) [px].

    Returns:
        The new image and the (2,) centre (column, row) of the patch as placed [px] (whole-pixel placement).
    """
    out = np.array(image, dtype=np.uint8, copy=True)
    height, width = out.shape[:2]
    h, w = patch.alpha.shape
    col, row = np.asarray(centre_px, dtype=np.float64)
    top, left = round(row - (h - 1) / 2.0), round(col - (w - 1) / 2.0)
    r0, r1, c0, c1 = max(0, top), min(height, top + h), max(0, left), min(width, left + w)
    if r0 < r1 and c0 < c1:
        alpha = patch.alpha[r0 - top : r1 - top, c0 - left : c1 - left, None]
        rgb = patch.rgb[r0 - top : r1 - top, c0 - left : c1 - left].astype(np.float64)
        region = out[r0:r1, c0:c1].astype(np.float64)
        out[r0:r1, c0:c1] = np.rint(alpha * rgb + (1.0 - alpha) * region).astype(np.uint8)
    return out, np.array([left + (w - 1) / 2.0, top + (h - 1) / 2.0])


@dataclass(frozen=True)
class SweepAugmentationConfig:
    """Settings of :class:`SweepAugmenter` (paper 2, III-A.2).

    Attributes:
        factor: variants per motion, the original included. Paper 2 gives no number;
            5 puts each of 4 objects in about once per motion.
        seed: seed of the augmentation.
        vary_with_epoch: new variants each epoch.
        mode: ``"replace"``: the marker becomes an object at its position, for learning the
            motions for real objects (Fig. 5c); ``"insert"``: the marker is covered and an
            object goes to a random position, for pretraining the convolutions on the object
            position (Fig. 5b; the forcing terms then do not match the image).
        insert_margin_px: inserted objects' centres stay this far from the border [px].
        cover_margin_px: the table-colour patch exceeds the marker by this much per side [px].
    """

    factor: int = 5
    seed: int = 0
    vary_with_epoch: bool = True
    mode: Literal["replace", "insert"] = "replace"
    insert_margin_px: int = 15
    cover_margin_px: int = 2

    def __post_init__(self) -> None:
        _check_common(self.factor, self.seed)
        if self.mode not in ("replace", "insert"):
            raise LearningInputError(f"mode: expected 'replace' or 'insert', got {self.mode!r}.")
        if not 0 <= self.insert_margin_px < SWEEP_IMAGE_SHAPE[0] // 2 or self.cover_margin_px < 0:
            raise LearningInputError("insert_margin_px in [0, 100) and cover_margin_px >= 0 expected.")


class AugmentedSweep(NamedTuple):
    """A sweep variant.

    Attributes:
        image: (200, 200, 3) uint8 image.
        object_px: (2,) float64 centre (column, row) of the object in the image [px].
        patch_index: which patch went in, or -1 for the original.
    """

    image: ByteImage
    object_px: FloatArray
    patch_index: int


class SweepAugmenter:
    """Paper 2's marker covering, object insertion and marker replacement.

    Args:
        patches: the object images (paper 2 used four real objects), at least one.
        config: the settings.
    """

    def __init__(self, patches: Sequence[ObjectPatch], config: SweepAugmentationConfig | None = None) -> None:
        if not patches or not all(isinstance(p, ObjectPatch) for p in patches):
            raise LearningInputError("patches: expected at least one ObjectPatch.")
        self.patches = tuple(patches)
        self.config = config if config is not None else SweepAugmentationConfig()

    @property
    def factor(self) -> int:
        """Variants per motion, the original included."""
        return self.config.factor

    def augment(
        self, image: ArrayLike, object_px: ArrayLike, marker_size_px: float, index: int, epoch: int = 0
    ) -> AugmentedSweep:
        """Variant ``index % factor`` of one motion's image, keyed on (seed, index, epoch).

        Args:
            image: (200, 200, 3) uint8 image with the marker.
            object_px: (2,) marker centre (column, row) [px].
            marker_size_px: side of the marker [px].
            index: augmented index ``motion * factor + variant``.
            epoch: the epoch.

        Returns:
            The variant; variant 0 is a copy of the input.
        """
        cfg = self.config
        source = _check_image("image", image, SWEEP_IMAGE_SHAPE)
        centre = np.asarray(object_px, dtype=np.float64)
        if centre.shape != (2,) or not np.all(np.isfinite(centre)):
            raise LearningInputError(f"object_px: expected a finite (2,) (column, row), got {centre.shape}.")
        rng = _rng(cfg.seed, index, epoch, cfg.vary_with_epoch)
        if index % cfg.factor == 0:
            return AugmentedSweep(source.copy(), centre.copy(), -1)
        which = int(rng.integers(len(self.patches)))
        covered = cover_marker(source, centre, marker_size_px, margin_px=cfg.cover_margin_px)
        if cfg.mode == "insert":
            low, high = cfg.insert_margin_px, SWEEP_IMAGE_SHAPE[0] - 1 - cfg.insert_margin_px
            centre = rng.uniform(low, high, 2)
        out, placed = paste_object(covered, self.patches[which], centre)
        return AugmentedSweep(out, placed, which)

    def augment_arrays(
        self, image: ByteImage, object_px: FloatArray, marker_size_px: float, index: int, epoch: int
    ) -> tuple[ByteImage, FloatArray]:
        """:meth:`augment` without the patch index, for ``SweepTorchDataset``."""
        result = self.augment(image, object_px, marker_size_px, index, epoch)
        return result.image, result.object_px

    def augment_demo(self, demo: SweepDemo, index: int, epoch: int = 0) -> SweepDemo:
        """A motion with its image and object position augmented; the rest is unchanged."""
        result = self.augment(demo.image, demo.object_px, demo.marker_size_px, index, epoch)
        return replace(demo, image=result.image, object_px=result.object_px)

    def settings(self) -> dict[str, Any]:
        """The configuration and the patches' digests as JSON-ready values."""
        return {"augmenter": "sweep", **asdict(self.config), "patches": [p.digest() for p in self.patches]}


# --------------------------------------------------------------------------- materialising


def _write_variants(
    writer: DatasetWriter[DemoT],
    variant: Callable[[int], DemoT],
    total: int,
    batch_size: int,
    split: DemoSplit,
) -> None:
    for start in range(writer.existing_count(), total, batch_size):
        writer.append_batch([variant(k) for k in range(start, min(start + batch_size, total))])
    writer.finalise(split)


def materialise(
    source: DemoDataset[WipeDemo] | DemoDataset[SweepDemo],
    augmenter: WipeAugmenter | SweepAugmenter,
    out: str | os.PathLike[str],
    *,
    epoch: int = 0,
    batch_size: int = 64,
) -> int:
    """Write the augmented set to ``out``: demo k is variant ``k % factor`` of source demo ``k // factor``.

    The writer is resumable, so an interrupted call continues where it stopped. The split
    follows the source (every variant of a test demo is in test), so nothing leaks.

    Args:
        source: a finalised set.
        augmenter: of the source's kind.
        out: the output file.
        epoch: the epoch the variants are keyed on.
        batch_size: demos per atomic batch.

    Returns:
        The number of demos written in all (``len(source) * factor``).
    """
    wipe = isinstance(augmenter, WipeAugmenter)
    if (source.kind == "wipe") != wipe:
        raise LearningInputError(
            f"augmenter: a {type(augmenter).__name__} cannot augment a {source.kind} set."
        )
    factor = augmenter.factor
    total = len(source) * factor
    split = DemoSplit(
        *(
            (part[:, None] * factor + np.arange(factor)[None, :]).ravel()
            for part in (source.split("train"), source.split("test"))
        )
    )
    settings = {"source": source.settings, "source_checksum": source.checksum, "epoch": epoch}
    settings.update(augmenter.settings())
    seed = augmenter.config.seed

    def wipe_variant(k: int) -> WipeDemo:
        demo = source[k // factor]
        if not isinstance(demo, WipeDemo) or not isinstance(augmenter, WipeAugmenter):
            raise LearningInputError("augmenter: a wipe set needs a WipeAugmenter.")
        return augmenter.augment_demo(demo, k, epoch)

    def sweep_variant(k: int) -> SweepDemo:
        demo = source[k // factor]
        if not isinstance(demo, SweepDemo) or not isinstance(augmenter, SweepAugmenter):
            raise LearningInputError("augmenter: a sweep set needs a SweepAugmenter.")
        return augmenter.augment_demo(demo, k, epoch)

    if wipe:
        with DatasetWriter(out, WipeDemo, settings=settings, seed=seed) as wipe_writer:
            _write_variants(wipe_writer, wipe_variant, total, batch_size, split)
    else:
        with DatasetWriter(out, SweepDemo, settings=settings, seed=seed) as sweep_writer:
            _write_variants(sweep_writer, sweep_variant, total, batch_size, split)
    return total
