"""The segment-then-script baseline of the paper-1 experiments (``tableclean.scripted_baseline``)."""

from __future__ import annotations

import numpy as np
import pytest

from tableclean.cleaning_pipeline import CleanConfig, CleaningPipeline, random_table_scene
from tableclean.errors import SimulationError
from tableclean.scripted_baseline import ScriptedBaseline
from tableclean.vision.virtual_camera import VIRTUAL_FRAME


def test_baseline_wipes_a_marker_stain_off_in_two_repetitions() -> None:
    scene = random_table_scene(5, "marker", "right", -0.10)
    run = CleaningPipeline(scene, ScriptedBaseline(scene), config=CleanConfig(2)).run()
    m1 = [r.m1_true for r in run.repetitions]
    assert m1[0] < 30.0 and m1[1] < m1[0] and m1[1] < 5.0


def test_perceived_stain_lies_where_the_true_ink_is() -> None:
    scene = random_table_scene(6, "marker", "left", -0.10)
    pipeline = CleaningPipeline(scene, ScriptedBaseline(scene))
    perceived = ScriptedBaseline(scene).perceived_scene(pipeline.image)
    assert perceived is not None
    seen = np.vstack([s.points_array() for s in perceived.strokes])
    true = np.vstack([s.points_array() for s in scene.strokes])
    # through G, the segmented ink's extent matches the true strokes' to a centimetre
    np.testing.assert_allclose(seen.min(axis=0), true.min(axis=0), atol=0.012)
    np.testing.assert_allclose(seen.max(axis=0), true.max(axis=0), atol=0.012)


def test_baseline_drags_lentils_toward_the_corner() -> None:
    scene = random_table_scene(7, "lentils", "right", -0.10)
    run = CleaningPipeline(scene, ScriptedBaseline(scene), config=CleanConfig(1)).run()
    assert run.repetitions[0].m2_true < run.initial_m2_true - 0.05


def test_a_clean_table_gives_a_clear_error() -> None:
    scene = random_table_scene(8, "lentils", "right", -0.10)
    image = CleaningPipeline(scene, ScriptedBaseline(scene)).image.copy()
    (x0, x1), (y0, y1) = scene.table.x_range, scene.table.y_range
    (c0, r0), (c1, r1) = VIRTUAL_FRAME.table_to_pixels([(x0, y0), (x1, y1)]).astype(int)
    table = image[r0:r1, c0:c1]
    table[:] = np.median(table[table.max(axis=2) > 150], axis=0).astype(np.uint8)  # paint the lentils over
    with pytest.raises(SimulationError, match="sees no dirt"):
        ScriptedBaseline(scene).plan_path(image)
