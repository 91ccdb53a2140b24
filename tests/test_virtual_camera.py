"""The virtual bird's-eye camera: paper 1 eqs. 1-3, the single-remap warp, conversions."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from tableclean.errors import CalibrationError, ImageFormatError, TableNotInViewError
from tableclean.robots import ICubArmModel
from tableclean.vision import VIRTUAL_FRAME, PinholeCamera, VirtualCamera, normalized

DEG = np.pi / 180


@pytest.fixture(scope="module")
def left() -> ICubArmModel:
    return ICubArmModel("left")


def postures(robot: ICubArmModel, n: int, seed: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        q = robot.neutral()
        q[:3] = np.array([rng.uniform(0, 15), rng.uniform(-5, 5), rng.uniform(-10, 10)]) * DEG
        out.append(q)
    return out


def test_eq3_maps_the_virtual_rectangle_onto_the_image() -> None:
    corners = np.array([[-1.0, -2 / 3], [0.0, 2 / 3], [-0.5, 0.0]])
    np.testing.assert_allclose(
        VIRTUAL_FRAME.table_to_pixels(corners), [[0, 0], [320, 240], [160, 120]], atol=1e-12
    )
    np.testing.assert_allclose(VIRTUAL_FRAME.pixels_to_table(VIRTUAL_FRAME.table_to_pixels(corners)), corners)
    H = VIRTUAL_FRAME.H_virtual_table
    np.testing.assert_allclose(
        (np.column_stack([corners, np.ones(3)]) @ H.T)[:, :2], [[0, 0], [320, 240], [160, 120]]
    )


@pytest.mark.parametrize("height", [-0.05, -0.10, -0.15])
def test_h_from_kinematics_agrees_with_opencv_find_homography(left: ICubArmModel, height: float) -> None:
    vc = VirtualCamera(left, PinholeCamera(), height)
    for q in postures(left, 3, seed=1):
        inputs = vc.homography_inputs(q)
        ref, _ = cv2.findHomography(inputs.robot_pixels, inputs.virtual_pixels, 0)
        np.testing.assert_allclose(inputs.H_virtual_robotcam, normalized(ref), atol=1e-6)
        # and the plane-induced homography in closed form from the camera pose (R, t): a table
        # point (x, y, h) images at K R^T ((x, y, h) - t) = K [r1 r2 R^T (h e3 - t)] (x, y, 1)
        T = left.camera_pose(q)
        R, t = T[:3, :3], T[:3, 3]
        table_to_image = PinholeCamera().K @ np.column_stack(
            [R.T[:, 0], R.T[:, 1], R.T @ ([0, 0, height] - t)]
        )
        closed_form = normalized(VIRTUAL_FRAME.H_virtual_table @ np.linalg.inv(table_to_image))
        np.testing.assert_allclose(normalized(vc.H_virtual_robotcam(q)), closed_form, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("arm", ["right", "left"])
def test_table_to_robot_pixel_to_virtual_pixel_to_table_is_exact(arm: str) -> None:
    robot = ICubArmModel(arm)
    camera = PinholeCamera()
    for height in (-0.01, -0.10):
        vc = VirtualCamera(robot, camera, height)
        xs, ys = np.meshgrid(np.linspace(-0.5, -0.15, 8), np.linspace(-0.2, 0.2, 8))
        xy = np.column_stack([xs.ravel(), ys.ravel()])
        for q in postures(robot, 3, seed=2):
            # eq. 2 with the lens, computed here from the forward kinematics alone
            T = robot.camera_pose(q)
            pc = (np.column_stack([xy, np.full(len(xy), height)]) - T[:3, 3]) @ T[:3, :3]
            pixels = camera.project(pc)
            opencv, _ = cv2.projectPoints(pc, np.zeros(3), np.zeros(3), camera.K, camera.dist_coeffs)
            np.testing.assert_allclose(pixels, opencv.reshape(-1, 2), atol=1e-9)  # the lens is OpenCV's
            inside = (pixels[:, 0] >= 0) & (pixels[:, 0] <= 319) & (pixels[:, 1] >= 0) & (pixels[:, 1] <= 239)
            assert inside.sum() > 20
            virtual = vc.robot_pixels_to_virtual(pixels[inside], q)
            np.testing.assert_allclose(VIRTUAL_FRAME.pixels_to_table(virtual), xy[inside], atol=1e-6)
            np.testing.assert_allclose(vc.robot_pixels_to_table(pixels[inside], q), xy[inside], atol=1e-6)
            np.testing.assert_allclose(vc.table_to_robot_pixels(xy[inside], q), pixels[inside], atol=1e-6)


def test_warp_maps_are_cached_per_posture_and_correction(left: ICubArmModel) -> None:
    vc = VirtualCamera(left)
    q0, q1 = postures(left, 2, seed=3)
    assert vc.remap_maps(q0) is vc.remap_maps(q0.copy())
    assert vc.remap_maps(q1) is not vc.remap_maps(q0)
    shifted = vc.with_correction(np.array([[1, 0, 2.0], [0, 1, -1.0], [0, 0, 1]]))
    assert not np.array_equal(shifted.remap_maps(q0).map_xy, vc.remap_maps(q0).map_xy)


def test_warp_moves_a_robot_image_dot_to_its_table_position(left: ICubArmModel) -> None:
    vc = VirtualCamera(left, table_height=-0.10)
    q = left.neutral()
    target = np.array([[-0.30, -0.10]])
    u, v = vc.table_to_robot_pixels(target, q)[0]
    image = np.zeros((240, 320), np.uint8)
    cv2.circle(image, (round(u), round(v)), 3, 255, -1)
    warped = vc.warp(image, q).astype(float)
    rows, cols = np.nonzero(warped > 0)
    centroid = np.array(
        [np.average(cols, weights=warped[rows, cols]), np.average(rows, weights=warped[rows, cols])]
    )
    rounding = vc.robot_pixels_to_virtual([[round(u), round(v)]], q)[0]
    assert np.linalg.norm(centroid - rounding) < 0.5
    assert np.linalg.norm(centroid - VIRTUAL_FRAME.table_to_pixels(target[0])) < 1.5


def test_warp_with_a_correction_is_opencvs_undistort_then_warp_perspective_by_g_h(
    left: ICubArmModel,
) -> None:
    """One remap does what OpenCV does in two steps: cv2.undistort, then cv2.warpPerspective
    by G H(q). Inside both images they differ by the second interpolation only."""
    camera = PinholeCamera()
    G = np.array([[1.01, 0.005, -1.0], [-0.004, 0.99, 2.0], [1e-5, -2e-5, 1.0]])
    vc = VirtualCamera(left, camera, -0.10, G=G)
    q = left.neutral()
    q[:3] = np.array([10, 2, -5]) * DEG
    noise = np.random.default_rng(0).integers(0, 255, (240, 320), dtype=np.uint8)
    image = np.asarray(cv2.GaussianBlur(noise, (0, 0), 2.0), dtype=np.uint8)
    ours = vc.warp(image, q).astype(float)
    undistorted = cv2.undistort(image, camera.K, camera.dist_coeffs)
    GH = vc.H_virtual_robotcam(q)
    np.testing.assert_allclose(
        normalized(GH), normalized(G @ VirtualCamera(left, camera, -0.10).H_virtual_robotcam(q))
    )
    opencv = cv2.warpPerspective(undistorted, GH, (320, 240), flags=cv2.INTER_LINEAR).astype(float)
    both = vc.remap_maps(q).valid & (opencv > 0)
    inner = cv2.erode(both.astype(np.uint8), np.ones((9, 9), np.uint8)).astype(bool)  # off the borders
    assert inner.sum() > 10_000
    difference = np.abs(ours - opencv)[inner]
    assert difference.mean() < 0.5 and difference.max() <= 3.0


def test_a_posture_without_the_table_in_view_is_a_clear_error() -> None:
    looking_up = ICubArmModel("right", locked={"neck_pitch": 30 * DEG, "eyes_tilt": 15 * DEG})
    vc = VirtualCamera(looking_up, table_height=-0.10)
    with pytest.raises(TableNotInViewError, match=r"covers 0\.0 %"):
        vc.homography_inputs(looking_up.neutral())
    with pytest.raises(TableNotInViewError):
        vc.warp(np.zeros((240, 320, 3), np.uint8), looking_up.neutral())


def test_wrong_image_is_rejected_before_warping(left: ICubArmModel) -> None:
    vc = VirtualCamera(left)
    with pytest.raises(ImageFormatError, match="320 x 240"):
        vc.warp(np.zeros((480, 640, 3), np.uint8), left.neutral())
    with pytest.raises(ImageFormatError, match="uint8"):
        vc.warp(np.zeros((240, 320, 3)), left.neutral())  # type: ignore[arg-type]


def test_singular_correction_is_rejected(left: ICubArmModel) -> None:
    with pytest.raises(CalibrationError, match="invertible"):
        VirtualCamera(left, G=np.zeros((3, 3)))


def test_mirror_image_maps_each_table_point_to_its_sagittal_mirror() -> None:
    image = np.zeros((240, 320, 3), np.uint8)
    points = np.array([[-0.30, 0.12], [-0.42, 0.031], [-0.21, 0.2]])
    for col, row in np.round(VIRTUAL_FRAME.table_to_pixels(points)).astype(int):
        image[row, col] = (255, 120, 30)
    mirrored = VIRTUAL_FRAME.mirror_image(image)
    for col, row in np.round(VIRTUAL_FRAME.table_to_pixels(points * [1.0, -1.0])).astype(int):
        np.testing.assert_array_equal(mirrored[row, col], (255, 120, 30))
    assert mirrored.sum() == image.sum()  # nothing blurred: whole-pixel mirror
    twice = VIRTUAL_FRAME.mirror_image(mirrored)
    np.testing.assert_array_equal(twice[:, 1:], image[:, 1:])  # column 0's mirror lies outside
