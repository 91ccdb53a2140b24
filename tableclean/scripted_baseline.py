"""The non-learned baseline of paper 1's experiments: segment the dirt, then script the wipe or drag.

Paper 1 learns the wiping motion from images. To show what learning buys, the
experiments (:mod:`tableclean.cleaning_experiment`) run the same closed loop with a
planner that uses no learning at all:

1. segment the dirt in the G-corrected virtual image by colour, as the metrics do
   (:class:`~tableclean.sim.SegmentationMetrics`);
2. treat the segmented pixels, taken to the table through eq. 3, as the stain (marker
   ink) or the cluster (lentils);
3. script the motion with the demonstrators' own rules (:mod:`tableclean.sim.wipe_teacher`)
   at zero variability: back-and-forth strokes that cover the stain, or a drag from
   behind the cluster to corner o.

It sees only what the segmentation sees: faint ink below the segmenter's threshold
and anything off the camera's view are invisible to it, and a distractor segmented as
dirt is wiped.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from tableclean.errors import SimulationError
from tableclean.sim.scene import LentilSet, MarkerStroke, TableScene
from tableclean.sim.segmentation_metrics import MIN_DIRT_PIXELS, SegmentationMetrics
from tableclean.sim.wipe_teacher import TeacherConfig, demonstrate
from tableclean.vision.virtual_camera import VIRTUAL_FRAME

FloatArray = NDArray[np.float64]
ImageU8 = NDArray[np.uint8]

#: Stroke width given to the segmented ink [m]: one virtual pixel, so the stain is the pixels' extent.
PIXEL_WIDTH = 1.0 / VIRTUAL_FRAME.pixels_per_metre
#: Radius given to the segmented lentil pixels [m]: a typical lentil (3-4 mm).
LENTIL_RADIUS = 0.0035


class ScriptedBaseline:
    """Segment-then-script planner with the closed loop's interface (``plan_path``).

    Args:
        scene: the table scene: its table, arm, corner o and dirt colours (the segmenter
            needs them, as a user would tell a colour segmenter what the table and the dirt
            look like). The dirt's positions are not used: they come from the image.
        teacher: the scripting rules; default the demonstrators' at zero variability.

    The segmenter's reference (the marker area A(0)) is the first image planned on.
    """

    name = "scripted baseline"

    def __init__(self, scene: TableScene, teacher: TeacherConfig | None = None) -> None:
        if not isinstance(scene, TableScene):
            raise SimulationError(f"the scripted baseline needs a TableScene; got {type(scene).__name__}")
        self.scene = scene
        self._segmentation: SegmentationMetrics | None = None
        self.teacher = teacher or TeacherConfig(variability=0.0)
        self._last: FloatArray | None = None

    def perceived_scene(self, image: ImageU8) -> TableScene | None:
        """The scene as the segmentation sees it: its dirt replaced by the segmented pixels.

        Returns:
            The scene, or None when fewer than :data:`MIN_DIRT_PIXELS` pixels are dirt.
        """
        if self._segmentation is None:
            self._segmentation = SegmentationMetrics(self.scene, image)
        seen = self._segmentation.measure(image)
        scene = self.scene
        if scene.lentil_sets:
            points, colour = seen.lentil_points, scene.lentil_sets[0].color
            if len(points) < MIN_DIRT_PIXELS:
                return None
            dirt: tuple[MarkerStroke | LentilSet, ...] = (
                LentilSet(tuple(map(tuple, points)), LENTIL_RADIUS, colour),
            )
        else:
            points, colour = seen.marker_points, scene.strokes[0].color
            if len(points) < max(MIN_DIRT_PIXELS, 2):
                return None
            dirt = (MarkerStroke(tuple(map(tuple, points)), PIXEL_WIDTH, colour),)
        return replace(scene, dirt=dirt)

    def plan_path(self, image: ImageU8) -> FloatArray:
        """The scripted (200, 2) path (x, y) [m] for the dirt segmented in ``image``.

        With no dirt seen the previous path is repeated (the loop runs its repetitions).

        Raises:
            SimulationError: no dirt seen on the first call (or no marker ink at all in the
                first image of a marker scene).
        """
        perceived = self.perceived_scene(image)
        if perceived is None:
            if self._last is None:
                raise SimulationError("the scripted baseline sees no dirt in the virtual image")
            return self._last
        path = demonstrate(perceived, np.random.default_rng(0), self.teacher).points
        self._last = np.asarray(path, dtype=float)
        return self._last
