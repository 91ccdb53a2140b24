"""The pinhole camera with OpenCV's distortion model and the icubEyes.ini format."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tableclean.errors import CameraModelError, ImageFormatError
from tableclean.vision import LEFT_SECTION, RIGHT_SECTION, PinholeCamera

ICUB_EYES_INI = """
// icubEyes.ini of a real iCub (values shortened)
[CAMERA_CALIBRATION_RIGHT]
projection         pinhole
drawCenterCross    0
w  320
h  240
fx 225.904   // focal length
fy 227.041
cx 157.858
cy 113.51
k1 -0.377318
k2 0.155149
p1 -0.000726
p2 0.000479

[CAMERA_CALIBRATION_LEFT]
projection pinhole
w 320
h 240
fx 219.057
fy 219.649
cx 173.742
cy 101.198
k1 -0.374173
k2 0.205428
p1 0.00282356
p2 0.00270998
"""


@pytest.fixture
def camera() -> PinholeCamera:
    return PinholeCamera(p1=0.0012, p2=-0.0008)


def test_defaults_are_the_typical_icub_right_camera() -> None:
    cam = PinholeCamera()
    assert (cam.width, cam.height, cam.fx, cam.fy, cam.cx, cam.cy) == (320, 240, 225.9, 227.0, 157.9, 113.5)
    assert (cam.k1, cam.k2) == (-0.35, 0.12)
    np.testing.assert_array_equal(cam.K, [[225.9, 0, 157.9], [0, 227.0, 113.5], [0, 0, 1]])


def test_projection_matches_opencv_project_points(camera: PinholeCamera) -> None:
    rng = np.random.default_rng(0)
    points = np.column_stack([rng.uniform(-0.3, 0.3, (200, 2)), rng.uniform(0.3, 1.0, 200)])
    ours = camera.project(points)
    ref, _ = cv2.projectPoints(points, np.zeros(3), np.zeros(3), camera.K, camera.dist_coeffs)
    np.testing.assert_allclose(ours, ref.reshape(-1, 2), atol=1e-9)
    ideal = camera.project(points, distort=False)
    np.testing.assert_allclose(ideal, (points @ camera.K.T)[:, :2] / points[:, 2:3], atol=1e-9)


def test_undistort_points_inverts_the_lens_to_round_off_and_agrees_with_opencv(camera: PinholeCamera) -> None:
    cols, rows = np.meshgrid(np.linspace(0, 319, 17), np.linspace(0, 239, 13))
    pixels = np.column_stack([cols.ravel(), rows.ravel()])
    ideal = camera.undistort_points(pixels)
    np.testing.assert_allclose(camera.distort_points(ideal), pixels, atol=1e-9)
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-14)
    ref = cv2.undistortPoints(
        pixels.reshape(-1, 1, 2), camera.K, camera.dist_coeffs, None, None, camera.K, criteria
    )
    np.testing.assert_allclose(ideal, ref.reshape(-1, 2), atol=1e-4)


@settings(max_examples=60, deadline=None)
@given(u=st.floats(0, 319), v=st.floats(0, 239))
def test_distort_undistort_round_trip_anywhere_in_the_image(u: float, v: float) -> None:
    cam = PinholeCamera()
    back = cam.distort_points(cam.undistort_points([[u, v]]))
    np.testing.assert_allclose(back, [[u, v]], atol=1e-9)


def test_undistort_image_straightens_a_distorted_line(camera: PinholeCamera) -> None:
    # a straight line in the world is curved by the lens and straight again after undistortion
    ideal = np.column_stack([np.linspace(20, 300, 50), np.full(50, 30.0)])
    image = np.zeros((240, 320), np.uint8)
    for u, v in np.round(camera.distort_points(ideal)).astype(int):
        cv2.circle(image, (int(u), int(v)), 2, 255, -1)
    rows = np.nonzero(camera.undistort_image(image)[:, 60:260].max(axis=1) > 128)[0]
    assert rows.min() >= 26 and rows.max() <= 34
    rows_raw = np.nonzero(image[:, 60:260].max(axis=1) > 128)[0]
    assert rows_raw.max() - rows_raw.min() >= 8  # it was visibly curved


def test_icub_ini_sections_load_with_comments_and_extra_keys() -> None:
    right = PinholeCamera.from_ini(ICUB_EYES_INI)
    left = PinholeCamera.from_ini(ICUB_EYES_INI, LEFT_SECTION)
    assert (right.fx, right.cy, right.k1, right.p2) == (225.904, 113.51, -0.377318, 0.000479)
    assert (left.fx, left.k2) == (219.057, 0.205428)


def test_ini_save_load_round_trip_keeps_the_other_sections(tmp_path: Path, camera: PinholeCamera) -> None:
    path = tmp_path / "icubEyes.ini"
    path.write_text(ICUB_EYES_INI)
    camera.save_ini(path, RIGHT_SECTION)
    assert PinholeCamera.load_ini(path, RIGHT_SECTION) == camera
    assert PinholeCamera.load_ini(path, LEFT_SECTION) == PinholeCamera.from_ini(ICUB_EYES_INI, LEFT_SECTION)
    assert [p.name for p in tmp_path.iterdir()] == ["icubEyes.ini"]  # no temporary file left


def test_bad_ini_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(CameraModelError, match="sections found: CAMERA_CALIBRATION_RIGHT"):
        PinholeCamera.from_ini("[CAMERA_CALIBRATION_RIGHT]\nw 320\n", LEFT_SECTION)
    with pytest.raises(CameraModelError, match="lacks fx"):
        PinholeCamera.from_ini(ICUB_EYES_INI.replace("fx 225.904", "focal 225.904"))
    with pytest.raises(CameraModelError, match="must be a number"):
        PinholeCamera.from_ini(ICUB_EYES_INI.replace("fx 225.904", "fx abc"))
    with pytest.raises(CameraModelError, match="cannot read"):
        PinholeCamera.load_ini(tmp_path / "missing.ini")


@pytest.mark.parametrize(
    "kwargs",
    [{"fx": 0.0}, {"fy": -3.0}, {"cx": float("nan")}, {"width": 1}, {"k1": -1.5, "k2": 0.0}, {"k1": "a"}],
)
def test_invalid_intrinsics_are_rejected(kwargs: dict[str, object]) -> None:
    with pytest.raises(CameraModelError):
        PinholeCamera(**kwargs)  # type: ignore[arg-type]


def test_points_behind_the_camera_cannot_be_projected() -> None:
    with pytest.raises(CameraModelError, match="in front"):
        PinholeCamera().project([[0.0, 0.0, -1.0]])


@pytest.mark.parametrize(
    ("image", "match"),
    [
        (np.zeros((240, 320, 3), np.float32), "uint8"),
        (np.zeros((480, 640, 3), np.uint8), "320 x 240"),
        (np.zeros((240, 320, 4), np.uint8), "RGB"),
        ([[0, 1]], "numpy"),
    ],
)
def test_wrong_image_size_or_type_is_rejected(image: object, match: str) -> None:
    with pytest.raises(ImageFormatError, match=match):
        PinholeCamera().check_image(image)
