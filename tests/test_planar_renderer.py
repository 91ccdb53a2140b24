"""The planar renderer: camera images through the true pose and lens, and the ground-truth virtual image."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tableclean.errors import SimulationError
from tableclean.robots import ICubArmModel
from tableclean.sim import PlanarRenderer, RenderSettings, TableTexture
from tableclean.vision import VIRTUAL_FRAME, PinholeCamera, TableMarkers, VirtualCamera

DEG = np.pi / 180
#: Largest mean absolute error [RGB levels] between the warped camera image and the
#: ground-truth virtual image: the marker edges (black/white) are resampled twice
#: through different filters; 8 is 3 % of the range (measured 4-5 here).
MAE_LIMIT = 8.0


@pytest.fixture(scope="module")
def models() -> dict[str, ICubArmModel]:
    return {arm: ICubArmModel(arm) for arm in ("right", "left")}


@pytest.fixture(scope="module")
def textures(models: dict[str, ICubArmModel]) -> dict[str, TableTexture]:
    return {
        arm: TableTexture.plain(m.workspace, seed=2).with_markers(TableMarkers.grid(m.workspace))
        for arm, m in models.items()
    }


def test_a_table_point_is_rendered_where_the_camera_model_projects_it(
    models: dict[str, ICubArmModel],
) -> None:
    robot = models["right"]
    ws = robot.workspace
    image = np.zeros((500, 500, 3), np.uint8)
    image[295:306, 245:256] = 255  # an 11 mm white square centred on texel (300, 250)
    renderer = PlanarRenderer(
        TableTexture(image, ws.table_x[0], ws.table_y[0]), -0.10, RenderSettings((0, 0, 0))
    )
    camera = PinholeCamera(fx=230.0, cx=150.0, p1=0.001)
    T = robot.camera_pose(robot.neutral())
    rendered = renderer.render_camera(T, camera)[..., 0].astype(float)
    rows, cols = np.nonzero(rendered > 20)
    w = rendered[rows, cols]
    centroid = np.array([np.average(cols, weights=w), np.average(rows, weights=w)])
    centre = np.array([ws.table_x[0] + 0.3005, ws.table_y[0] + 0.2505, -0.10])  # texel centres at +0.5 mm
    expected = camera.project(((centre - T[:3, 3]) @ T[:3, :3])[None])[0]
    assert np.linalg.norm(centroid - expected) < 0.15


def test_rays_above_the_horizon_see_the_wall() -> None:
    robot = ICubArmModel("right", locked={"neck_pitch": 30 * DEG, "eyes_tilt": 15 * DEG})
    renderer = PlanarRenderer(TableTexture.plain(robot.workspace), -0.10)
    image = renderer.render_camera(robot.camera_pose(robot.neutral()), PinholeCamera())
    assert (image[:40] == renderer.settings.wall_rgb).all()


def test_ground_truth_virtual_image_shows_the_table_by_eq3(textures: dict[str, TableTexture]) -> None:
    renderer = PlanarRenderer(textures["right"], -0.10)
    virtual = renderer.render_virtual()
    mask = renderer.table_mask_virtual()
    assert virtual.shape == (240, 320, 3)
    # the table x [-0.70, -0.20], y [-0.25, 0.25] is rows 72-192, columns 100-220; the mask keeps
    # the pixels one pixel or more inside (row 191's centre lies exactly 1 px inside: round-off
    # decides that tie)
    rows, cols = np.nonzero(mask)
    assert (rows.min(), cols.min(), cols.max()) == (74, 101, 218) and rows.max() in (190, 191)
    outside = ~renderer.table_mask_virtual(inset_px=-1.0)
    assert (virtual[outside] == renderer.settings.floor_rgb).all()


@settings(max_examples=12, deadline=None)
@given(
    arm=st.sampled_from(["right", "left"]),
    height=st.sampled_from([-0.05, -0.10, -0.15]),
    torso_deg=st.tuples(st.floats(0, 15), st.floats(-5, 5), st.floats(-10, 10)),
)
def test_warped_rendered_table_equals_the_ground_truth_virtual_image(
    models: dict[str, ICubArmModel],
    textures: dict[str, TableTexture],
    arm: str,
    height: float,
    torso_deg: tuple[float, float, float],
) -> None:
    robot = models[arm]
    q = robot.neutral()
    q[:3] = np.array(torso_deg) * DEG
    camera = PinholeCamera()
    renderer = PlanarRenderer(textures[arm], height)
    virtual_camera = VirtualCamera(robot, camera, height)
    warped = virtual_camera.warp(renderer.render_camera(robot.camera_pose(q), camera), q)
    seen = virtual_camera.remap_maps(q).valid & renderer.table_mask_virtual()
    assert seen.sum() > 0.3 * renderer.table_mask_virtual().sum()  # the table is in view
    error = np.abs(warped.astype(float) - renderer.render_virtual().astype(float))[seen]
    assert error.mean() < MAE_LIMIT
    assert np.median(error) <= 3.0


def test_bad_render_inputs_are_rejected(textures: dict[str, TableTexture]) -> None:
    with pytest.raises(SimulationError, match="finite"):
        PlanarRenderer(textures["right"], float("nan"))
    with pytest.raises(SimulationError, match=r"\(4, 4\)"):
        PlanarRenderer(textures["right"], -0.1).render_camera(np.eye(3), PinholeCamera())


def test_virtual_frame_is_the_paper_image() -> None:
    assert VIRTUAL_FRAME.size == (320, 240) and VIRTUAL_FRAME.pixels_per_metre == 240.0
