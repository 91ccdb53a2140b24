"""Speed and accuracy of the scene renderer and the segmented metrics; prints one JSON object.

- ``frame_ms``: median time of ``SceneRenderer.robot_image`` (320 x 240, true kinematics and
  lens, lighting, noise) once the textures are built (target < 5 ms).
- ``texture_build_ms``: median time to rebuild the textures of a new world state (ink blended,
  lentils drawn, mip pyramid, ground-truth virtual image), what every ``world.wipe`` costs once.
- ``virtual_ms``: ``ground_truth_virtual`` of a cached state.
- ``mae_rgb_error_free``, ``mae_rgb_after_g``, ``mae_rgb_without_g``: mean absolute difference [RGB levels]
  on the table between the ground-truth virtual image and the warped robot image, with no
  kinematic error, with camera errors corrected by a calibrated G, and uncorrected.
- ``area_error_pct``, ``centroid_error_mm``: the segmentation's worst errors over three
  lightings, on the ground truth and on the G-corrected robot image.

    python benchmarks/bench_scene_rendering.py
"""

from __future__ import annotations

import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from timing import median_ms

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from test_scene_rendering import CAMERA_ERRORS, calibrate_g, stain_scene

from tableclean.robots import ICubArmModel
from tableclean.sim import TableWorld, world_metrics
from tableclean.sim.scene import Lighting, RobotErrors
from tableclean.sim.scene_rendering import SceneRenderer
from tableclean.sim.segmentation_metrics import SegmentationMetrics, observe_virtual
from tableclean.vision import PinholeCamera, VirtualCamera


def mae(renderer: SceneRenderer, camera: VirtualCamera, q: np.ndarray) -> float:
    mask = camera.remap_maps(q).valid & renderer.table_mask_virtual(2.0)
    warped = camera.warp(renderer.robot_image(q), q).astype(int)
    return float(np.abs(warped - renderer.ground_truth_virtual().astype(int))[mask].mean())


def main() -> None:
    model = ICubArmModel("right")
    q = model.neutral()
    scene = stain_scene()
    renderer = SceneRenderer(scene, model=model)
    rng = np.random.default_rng(0)
    renderer.robot_image(q)
    frame = median_ms(lambda: renderer.robot_image(q, rng=rng), 300)
    world = TableWorld.from_scene(scene)
    # 40 distinct ink states (each a new InkGrid, as a wipe makes): every call is a cache miss.
    states = iter([replace(world, ink=world.ink.with_ink(world.ink.ink * (1 - k / 100))) for k in range(40)])
    build = median_ms(lambda: renderer.ground_truth_virtual(next(states)), 40)
    virtual = median_ms(lambda: renderer.ground_truth_virtual(world), 300)
    h = scene.table.height
    corrected = VirtualCamera(model, PinholeCamera(), h, G=calibrate_g(model, CAMERA_ERRORS, h))
    plain = VirtualCamera(model, PinholeCamera(), h)
    free = SceneRenderer(replace(scene, kinematic_errors=RobotErrors()), model=model)
    area_err, centroid_err = 0.0, 0.0
    for light in (Lighting(), Lighting(0.7, (1.1, 1.0, 0.9)), Lighting(1.25, (0.9, 1.0, 1.1))):
        lit = SceneRenderer(stain_scene(lighting=light), model=model)
        fresh = TableWorld.from_scene(lit.scene)
        truth = world_metrics(fresh)
        for camera in (None, corrected):
            image = observe_virtual(lit, fresh, virtual_camera=camera)
            m = SegmentationMetrics(lit.scene, image).measure(image)
            if truth.marker is None or truth.lentils is None:
                raise SystemExit("the benchmark scene lost its marker or lentils")
            area_err = max(area_err, abs(m.marker_area / truth.marker.area - 1) * 100)
            centroid_err = max(
                centroid_err, float(np.linalg.norm(m.lentil_centroid - truth.lentils.centroid))
            )
    print(
        json.dumps(
            {
                "frame_ms": round(frame, 3),
                "texture_build_ms": round(build, 3),
                "virtual_ms": round(virtual, 4),
                "mae_rgb_error_free": round(mae(free, plain, q), 2),
                "mae_rgb_after_g": round(mae(renderer, corrected, q), 2),
                "mae_rgb_without_g": round(mae(renderer, plain, q), 2),
                "area_error_pct": round(area_err, 2),
                "centroid_error_mm": round(centroid_err * 1e3, 2),
            }
        )
    )


if __name__ == "__main__":
    main()
