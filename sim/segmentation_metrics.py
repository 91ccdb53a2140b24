"""Paper 1's cleaning metrics measured as the paper measures them: by RGB segmentation of the virtual image.

Paper 1 (section III-D) scores a cleaning repetition r from the (G-corrected)
virtual camera image:

- m1 (eq. 8): m1(r) = A(r) / A(0) * 100, the dirty area left in percent of the
  dirty area of the first image, 100 % before cleaning;
- m2 (eq. 9): m2(r) = sqrt((c(r) - o)^T (c(r) - o)) [m], the distance of the
  lentils' centroid c from the table corner o of largest x and largest y
  (:attr:`~tableclean.sim.scene.TableScene.corner_o`).

Here A and c come from :class:`~tableclean.vision.dirt_segmentation.DirtSegmenter`
on the table region of the virtual image (the scene's table rectangle through
eq. 3, less what the robot camera does not see), so distractors beyond the edge
(a red shirt) are ignored and only those on the table could count. When a scene
holds both marker ink and lentils, each dirt pixel is given to the kind whose
mixing line with the table passes nearest to its colour, in contrast to the
table colour (pixel / table - 1, which lighting gain and tint do not change;
an edge pixel half covered by ink lies half way along the ink's line). :func:`compare_with_ground_truth` puts
the segmented metrics beside the simulator's (:func:`~tableclean.sim.ground_truth_metrics.world_metrics`)
so the segmentation error is visible.

The segmenter sees ink only where it darkens the table by more than its seed
threshold; a half-wiped cell may be invisible. :func:`visible_ink_threshold` is
the ink amount at which a scene's strokes become visible; the comparison uses
it for the ground truth's thresholded area by default.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from tableclean.errors import ImageFormatError, SimulationError
from tableclean.sim.cleaning_physics import TableWorld
from tableclean.sim.ground_truth_metrics import GroundTruthMetrics, m1_percent, m2_distance, world_metrics
from tableclean.sim.scene import TableScene
from tableclean.sim.scene_rendering import SceneRenderer, table_mask_virtual
from tableclean.vision.dirt_segmentation import DirtSegmentation, DirtSegmenter
from tableclean.vision.virtual_camera import VirtualCamera

FloatArray = NDArray[np.float64]

#: Margin inside the table edge that the segmentation ignores [virtual px]: 3 px (12.5 mm)
#: keep the floor, blurred in by the camera's sampling and moved in by G's misregistration
#: (with 2 px the floor passed for ink along the near edge of a seeded scene), off the
#: table colour.
TABLE_INSET_PX = 3.0
#: Band along the edge of the robot camera's view that the segmentation ignores [virtual px]:
#: the warp's bilinear taps mix the black fill into the first pixel; 2 px leave a margin.
VIEW_EDGE_PX = 2
#: Fewest segmented pixels taken as dirt: fewer are speckle, and the table is taken as clean
#: (the scripted baseline and the closed loop's ``repeat_when_clean`` rule).
MIN_DIRT_PIXELS = 3


class SegmentedMetrics(NamedTuple):
    """m1 and m2 of one virtual image, by segmentation.

    Attributes:
        m1: dirty area left [%] (paper 1 eq. 8); NaN when the scene has no marker strokes.
        marker_area: A(r), the area segmented as marker ink [m^2].
        initial_marker_area: A(0), that of the first image [m^2].
        m2: distance of the lentil centroid from corner o [m] (paper 1 eq. 9); NaN when the
            scene has no lentils or none is seen.
        lentil_centroid: (2,) centroid (x, y) of the pixels segmented as lentils [m]; NaN if none.
        lentil_area: the area segmented as lentils [m^2].
        segmentation: the segmenter's full result (masks, table colour).
        marker_points: (N, 2) table points (x, y) [m] of the pixels segmented as marker ink.
        lentil_points: (M, 2) table points (x, y) [m] of the pixels segmented as lentils.
    """

    m1: float
    marker_area: float
    initial_marker_area: float
    m2: float
    lentil_centroid: FloatArray
    lentil_area: float
    segmentation: DirtSegmentation
    marker_points: FloatArray
    lentil_points: FloatArray


class MetricsComparison(NamedTuple):
    """Segmented metrics beside the simulator's ground truth.

    Attributes:
        segmented: the metrics from the image.
        ground_truth: the metrics from the ink grid and the particles (with counts fallen off).
        m1_error: segmented m1 - true m1 [percentage points]; NaN without strokes.
        marker_area_error: (segmented A(r) - true A(r)) / true A(0), a fraction; NaN without strokes.
        m2_error: segmented m2 - true m2 [m]; NaN without lentils on the table.
        centroid_error: distance between the segmented and the true lentil centroid [m]; NaN
            without lentils on the table.
    """

    segmented: SegmentedMetrics
    ground_truth: GroundTruthMetrics
    m1_error: float
    marker_area_error: float
    m2_error: float
    centroid_error: float


def visible_ink_threshold(scene: TableScene, segmenter: DirtSegmenter | None = None) -> float:
    """The least ink amount in [0, 1] at which the scene's strokes seed a dirt blob.

    A cell with ink a shows (1 - a) t + a c for table colour t and ink colour c; a channel's
    log ratio passes the seed threshold T when a (1 - c / t) > 1 - exp(-T) (darker ink) or
    a (c / t - 1) > exp(T) - 1 (lighter ink). The result is the smallest such a over the
    strokes' channels, clipped to (0, 1]; 1 when no stroke differs enough from the table.

    Raises:
        SimulationError: the scene has no marker strokes.
    """
    if not scene.strokes:
        raise SimulationError("visible_ink_threshold needs a scene with marker strokes; this one has none")
    threshold = (segmenter or DirtSegmenter()).config.threshold
    table = np.asarray(scene.table.color, dtype=float) + 1.0
    best = 1.0
    for stroke in scene.strokes:
        ratio = (np.asarray(stroke.color, dtype=float) + 1.0) / table
        with np.errstate(divide="ignore"):
            darker = np.where(ratio < 1, -math.expm1(-threshold) / (1.0 - ratio), np.inf)
            lighter = np.where(ratio > 1, math.expm1(threshold) / (ratio - 1.0), np.inf)
        best = min(best, float(np.min(np.minimum(darker, lighter))))
    return float(np.clip(best, 1e-6, 1.0))


class SegmentationMetrics:
    """m1 (eq. 8) and m2 (eq. 9) of virtual images of one scene, against its first image.

    Args:
        scene: the table scene (its table rectangle, corner o and dirt colours).
        first_image: (240, 320, 3) uint8 virtual image before cleaning; its marker area is A(0).
        segmenter: the RGB segmenter; default settings.
        inset_px: margin inside the table edge not examined [virtual px].

    Raises:
        SimulationError: not a TableScene, or a first image with no marker ink in a scene
            with strokes (m1 would divide by zero).
        ImageFormatError: not a (240, 320, 3) uint8 image.
    """

    def __init__(
        self,
        scene: TableScene,
        first_image: NDArray[np.uint8],
        *,
        segmenter: DirtSegmenter | None = None,
        inset_px: float = TABLE_INSET_PX,
    ) -> None:
        if not isinstance(scene, TableScene):
            raise SimulationError(f"SegmentationMetrics needs a TableScene, got {type(scene).__name__}")
        if not (math.isfinite(inset_px) and inset_px >= 0):
            raise SimulationError(f"inset_px must be >= 0 [px], got {inset_px!r}")
        self.scene = scene
        self.segmenter = segmenter or DirtSegmenter()
        self.table_mask = table_mask_virtual(scene.table, self.segmenter.frame, inset_px)
        table = np.asarray(scene.table.color, dtype=float) + 1.0
        # Each dirt colour as its linear contrast c / t - 1 to the table: lighting does not change it.
        self._kinds = np.array([0] * len(scene.strokes) + [1] * len(scene.lentil_sets))
        colours = [s.color for s in scene.strokes] + [s.color for s in scene.lentil_sets]
        self._contrasts = (np.asarray(colours, dtype=float).reshape(-1, 3) + 1.0) / table - 1.0
        self.initial_marker_area = math.nan
        first = self._segment(first_image)
        self.initial_marker_area = first[1]
        if scene.strokes and not first[1] > 0:
            raise SimulationError(
                "the first image shows no marker ink on the table, so m1 (eq. 8) is undefined; "
                "check that the stain is in view and contrasts with the table"
            )

    def _segment(
        self, image: NDArray[np.uint8]
    ) -> tuple[DirtSegmentation, float, float, FloatArray, FloatArray, FloatArray]:
        """Segment and split into (result, marker area [m^2], lentil area [m^2], lentil centroid,
        marker points, lentil points)."""
        if not isinstance(image, np.ndarray) or image.dtype != np.uint8 or image.ndim != 3:
            raise ImageFormatError("the virtual image must be an (H, W, 3) uint8 RGB array")
        frame = self.segmenter.frame
        if image.shape[:2] != (frame.height, frame.width):
            raise ImageFormatError(
                f"the virtual image must be {frame.width} x {frame.height} px; "
                f"got {image.shape[1]} x {image.shape[0]}"
            )
        # What the camera sees, less a band along the warp's black fill, which the
        # interpolation darkens (the band would pass for dirt).
        in_view = np.any(image > self.segmenter.config.black_level, axis=2).astype(np.uint8)
        band = 2 * VIEW_EDGE_PX + 1
        seen = self.table_mask & cv2.erode(in_view, np.ones((band, band), np.uint8)).astype(bool)
        if not seen.any():
            raise ImageFormatError("no table pixel of the scene is seen in the virtual image")
        result = self.segmenter.segment(image, seen)
        px_area = 1.0 / frame.pixels_per_metre**2
        rows, cols = np.nonzero(result.mask)
        if len(self._kinds) and (self._kinds == 1).any() and (self._kinds == 0).any() and len(rows):
            # A pixel covered by a fraction a of dirt colour k has contrast v = a s_k: give it to
            # the colour whose mixing line a s_k (0 <= a <= 1) passes nearest to v.
            v = (image[rows, cols].astype(float) + 1.0) / (result.table_rgb + 1.0) - 1.0
            s_k = self._contrasts
            a = np.clip((v @ s_k.T) / np.maximum((s_k * s_k).sum(axis=1), 1e-12), 0.0, 1.0)
            residual = ((v[:, None, :] - a[:, :, None] * s_k[None]) ** 2).sum(axis=2)
            is_lentil = self._kinds[np.argmin(residual, axis=1)] == 1
        else:
            is_lentil = np.full(len(rows), bool(self.scene.lentil_sets) and not self.scene.strokes)
        points = np.asarray(frame.pixels_to_table(np.column_stack([cols, rows])), dtype=float).reshape(-1, 2)
        marker_points = points[~is_lentil] if self.scene.strokes else points[:0]
        marker_area = float((~is_lentil).sum()) * px_area if self.scene.strokes else 0.0
        lentil_area = float(is_lentil.sum()) * px_area
        if is_lentil.any():
            centre_px = np.array([cols[is_lentil].mean(), rows[is_lentil].mean()])
            centroid = np.asarray(frame.pixels_to_table(centre_px), dtype=float)
        else:
            centroid = np.full(2, math.nan)
        return result, marker_area, lentil_area, centroid, marker_points, points[is_lentil]

    def measure(self, image: NDArray[np.uint8]) -> SegmentedMetrics:
        """m1 and m2 of one (G-corrected) virtual image of the scene.

        Args:
            image: (240, 320, 3) uint8 RGB virtual image, e.g. ``VirtualCamera.warp`` of a robot
                image or :meth:`SceneRenderer.ground_truth_virtual`.

        Raises:
            ImageFormatError: not a (240, 320, 3) uint8 image, or no table pixel in view.
        """
        result, marker_area, lentil_area, centroid, marker_points, lentil_points = self._segment(image)
        m1 = m1_percent(self.initial_marker_area, marker_area) if self.scene.strokes else math.nan
        m2 = (
            m2_distance(centroid, self.scene.corner_o)
            if self.scene.lentil_sets and np.isfinite(centroid).all()
            else math.nan
        )
        return SegmentedMetrics(
            m1,
            marker_area,
            self.initial_marker_area,
            m2,
            centroid,
            lentil_area,
            result,
            marker_points,
            lentil_points,
        )


def observe_virtual(
    renderer: SceneRenderer,
    world: TableWorld | None = None,
    *,
    virtual_camera: VirtualCamera | None = None,
    q_encoder: ArrayLike | None = None,
    rng: np.random.Generator | None = None,
) -> NDArray[np.uint8]:
    """The virtual image the metrics segment: the warped robot image, or the ground truth.

    Args:
        renderer: the scene's renderer.
        world: the cleaning state; default the scene as given.
        virtual_camera: the robot's (G-corrected) virtual camera; None for the error-free
            :meth:`SceneRenderer.ground_truth_virtual`.
        q_encoder: (10,) encoder readings the robot image is taken at [rad]; default the
            model's neutral posture. Used only with ``virtual_camera``.
        rng: the sensor noise's random source (see :meth:`SceneRenderer.robot_image`).

    Returns:
        (240, 320, 3) uint8 RGB virtual image.
    """
    if virtual_camera is None:
        return renderer.ground_truth_virtual(world)
    q = renderer.model.neutral() if q_encoder is None else q_encoder
    image = renderer.robot_image(q, world, eye=virtual_camera.eye, rng=rng)
    return virtual_camera.warp(image, q)


def compare_with_ground_truth(
    segmented: SegmentedMetrics, world: TableWorld, ink_threshold: float | None = None
) -> MetricsComparison:
    """The segmented metrics beside :func:`world_metrics` of the same state.

    Args:
        segmented: :meth:`SegmentationMetrics.measure` of an image of ``world``.
        world: the simulator's state the image shows.
        ink_threshold: the ground truth's dirty-area threshold (see
            :func:`~tableclean.sim.ground_truth_metrics.dirty_area`); default
            :func:`visible_ink_threshold` of the scene, what the segmenter can see.
            Pass a value in (0, 1]; the ink-weighted area is :func:`world_metrics` with None.
    """
    scene = world.initial_scene
    if ink_threshold is None and scene.strokes:
        ink_threshold = visible_ink_threshold(scene)
    truth = world_metrics(world, ink_threshold)
    nan = math.nan
    m1_error = area_error = m2_error = centroid_error = nan
    if truth.marker is not None:
        m1_error = segmented.m1 - truth.marker.m1
        area_error = (segmented.marker_area - truth.marker.area) / truth.marker.initial_area
    if truth.lentils is not None and truth.lentils.n_on_table:
        m2_error = segmented.m2 - truth.lentils.m2
        centroid_error = float(np.linalg.norm(segmented.lentil_centroid - truth.lentils.centroid))
    return MetricsComparison(segmented, truth, m1_error, area_error, m2_error, centroid_error)


def report_metrics(
    renderer: SceneRenderer,
    world: TableWorld,
    *,
    virtual_camera: VirtualCamera | None = None,
    q_encoder: ArrayLike | None = None,
    ink_threshold: float | None = None,
) -> MetricsComparison:
    """Segment the first image and ``world``'s image, and compare with the ground truth.

    The first image is the scene before cleaning (``renderer``'s scene as given), taken
    the same way as the current one (through ``virtual_camera`` at ``q_encoder``, or the
    ground truth); noise comes from the scene's seed.

    Args:
        renderer: the scene's renderer; ``world`` must come from its scene.
        world: the state after some repetitions.
        virtual_camera: see :func:`observe_virtual`.
        q_encoder: see :func:`observe_virtual`.
        ink_threshold: see :func:`compare_with_ground_truth`.
    """
    first = observe_virtual(renderer, None, virtual_camera=virtual_camera, q_encoder=q_encoder)
    now = observe_virtual(renderer, world, virtual_camera=virtual_camera, q_encoder=q_encoder)
    metrics = SegmentationMetrics(renderer.scene, first, segmenter=None)
    return compare_with_ground_truth(metrics.measure(now), world, ink_threshold)
