"""Table calibration: G from ArUco markers with injected kinematic errors, the JSON file, bad input."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from tableclean.errors import (
    CalibrationFileError,
    DegenerateMarkersError,
    ImageFormatError,
    MarkerDetectionError,
    TableNotInViewError,
)
from tableclean.robots import ICubArmModel
from tableclean.robots.icub import ICUB_REACH_X, ICUB_REACH_Y
from tableclean.sim import CalibrationWorld, KinematicErrors, MarkerMeasurement, PlanarRenderer, TableTexture
from tableclean.vision import (
    SCHEMA_VERSION,
    VIRTUAL_FRAME,
    MarkerView,
    PinholeCamera,
    TableCalibration,
    TableMarkers,
    VirtualCamera,
    apply_homography,
    calibrate_table,
    marker_errors,
)

DEG = np.pi / 180
HEIGHT = -0.10


@pytest.fixture(scope="module")
def left() -> ICubArmModel:
    return ICubArmModel("left")


@pytest.fixture(scope="module")
def world(left: ICubArmModel) -> CalibrationWorld:
    # the errors: 2 deg on a neck and an arm joint, 3 % on fx
    errors = KinematicErrors({"neck_pitch": 2 * DEG, "l_shoulder_pitch": 2 * DEG}, fx_error=0.03)
    return CalibrationWorld(left, HEIGHT, errors=errors)


@pytest.fixture(scope="module")
def measured(world: CalibrationWorld) -> MarkerMeasurement:
    return world.measure_markers()


@pytest.fixture(scope="module")
def calibration(world: CalibrationWorld, measured: MarkerMeasurement, left: ICubArmModel) -> TableCalibration:
    q = left.neutral()
    return calibrate_table(
        VirtualCamera(left, world.model_camera, HEIGHT),
        [MarkerView(q, world.capture(q))],
        positions(measured),
    )


def positions(measured: MarkerMeasurement) -> dict[int, np.ndarray]:
    return dict(zip(measured.ids, measured.positions, strict=True))


def test_g_brings_the_marker_error_from_several_pixels_to_under_one(calibration: TableCalibration) -> None:
    assert calibration.inliers.all() and len(calibration.marker_ids) == 6
    assert calibration.error_before.min() > 3.0  # several pixels (12 mm and more)
    assert calibration.mean_error_before > 5.0
    assert calibration.error_after.max() < 1.0
    assert calibration.mean_error_after < 0.5


def test_the_same_g_holds_in_ten_other_postures(
    world: CalibrationWorld, measured: MarkerMeasurement, calibration: TableCalibration, left: ICubArmModel
) -> None:
    corrected = calibration.virtual_camera(left)
    for q in world.postures(10, seed=11):
        before, after = marker_errors(corrected, [MarkerView(q, world.capture(q))], positions(measured))
        assert len(before) >= 4
        assert before.mean() > 3.0
        assert after.mean() < 1.5, (np.rad2deg(q[:3]), after)


def test_without_errors_g_leaves_the_reach_band_where_it_is(left: ICubArmModel) -> None:
    # G's entries may sit far from the identity's (a scale about a point in the band and a
    # shift cancel there), so the check is what G does to the band's pixels, not its entries.
    cal = CalibrationWorld(left, HEIGHT, errors=KinematicErrors(), eye="left").calibrate(views=3)
    assert cal.mean_error_before < 0.5  # nothing to correct: detection noise only
    xs, ys = np.meshgrid(np.linspace(*ICUB_REACH_X, 15), np.linspace(*ICUB_REACH_Y["left"], 15))
    band = np.asarray(VIRTUAL_FRAME.table_to_pixels(np.column_stack([xs.ravel(), ys.ravel()])))
    moved = np.linalg.norm(apply_homography(cal.G, band) - band, axis=1)
    assert moved.max() < 1.0, moved.max()  # under 1 px (4.2 mm) anywhere in the band


def test_several_views_are_fitted_together(
    world: CalibrationWorld, measured: MarkerMeasurement, left: ICubArmModel
) -> None:
    qs = [left.neutral(), *world.postures(2, seed=5, spread=0.5)]
    views = [MarkerView(q, world.capture(q)) for q in qs]
    result = calibrate_table(VirtualCamera(left, world.model_camera, HEIGHT), views, positions(measured))
    assert set(result.observations.view.tolist()) == {0, 1, 2} and result.views_q.shape == (3, 10)
    assert result.mean_error_after < 0.6 < 5.0 < result.mean_error_before


def test_a_wrongly_measured_marker_is_rejected_as_an_outlier(
    world: CalibrationWorld, measured: MarkerMeasurement, left: ICubArmModel
) -> None:
    wrong = positions(measured)
    wrong[4] = wrong[4] + np.array([0.03, -0.02, 0.0])  # the hand touched 3.6 cm off
    q = left.neutral()
    result = calibrate_table(
        VirtualCamera(left, world.model_camera, HEIGHT), [MarkerView(q, world.capture(q))], wrong
    )
    assert result.outlier_ids == [4] and result.mean_error_after < 1.0


def test_calibration_file_round_trips(
    calibration: TableCalibration, tmp_path: Path, left: ICubArmModel
) -> None:
    path = calibration.save(tmp_path / "cal" / "calibration_left.json")
    assert [p.name for p in path.parent.iterdir()] == ["calibration_left.json"]  # written atomically
    loaded = TableCalibration.load(path)
    assert loaded.to_dict() == calibration.to_dict()
    assert json.loads(path.read_text())["version"] == SCHEMA_VERSION
    np.testing.assert_allclose(loaded.virtual_camera(left).G, calibration.G)
    with pytest.raises(CalibrationFileError, match="for 'iCub left arm'"):
        loaded.virtual_camera(ICubArmModel("right"))
    with pytest.raises(CalibrationFileError, match="neck_pitch"):
        loaded.virtual_camera(ICubArmModel("left", locked={"neck_pitch": -30 * DEG}))


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (lambda d: d.update(version=0), "version 0; this tableclean reads version 1"),
        (lambda d: d.update(schema="something"), "not a tableclean table calibration"),
        (lambda d: d.pop("G"), "missing keys \\['G'\\]"),
        (lambda d: d.update(G=[[0, 0, 0]] * 3), "singular"),
        (lambda d: d.update(G=[[1, 0], [0, 1]]), "shape \\(3, 3\\)"),
        (lambda d: d.update(table_height_m="low"), "finite number"),
        (lambda d: d["camera"].update(fx=-1), "camera"),
        (lambda d: d["observations"].update(inlier=[1, 0]), "booleans"),
    ],
)
def test_corrupt_or_old_files_are_rejected(
    calibration: TableCalibration, tmp_path: Path, edit: object, match: str
) -> None:
    data = calibration.to_dict()
    edit(data)  # type: ignore[operator]
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    with pytest.raises(CalibrationFileError, match=match):
        TableCalibration.load(path)


def test_truncated_file_is_reported_as_corrupt(calibration: TableCalibration, tmp_path: Path) -> None:
    path = calibration.save(tmp_path / "c.json")
    path.write_text(path.read_text()[:200])
    with pytest.raises(CalibrationFileError, match="corrupt or truncated"):
        TableCalibration.load(path)
    with pytest.raises(CalibrationFileError, match="cannot read"):
        TableCalibration.load(tmp_path / "missing.json")


def test_fewer_than_four_markers_found_is_a_clear_error(world: CalibrationWorld, left: ICubArmModel) -> None:
    q = left.neutral()
    three = {i: np.array([*world.markers.centre_of(i), HEIGHT]) for i in (0, 1, 2)}
    with pytest.raises(MarkerDetectionError, match="found 3 of the measured markers"):
        calibrate_table(
            VirtualCamera(left, world.model_camera, HEIGHT), [MarkerView(q, world.capture(q))], three
        )


def test_collinear_markers_are_rejected(left: ICubArmModel) -> None:
    line = TableMarkers(
        (0, 1, 2, 3), np.array([[-0.44, -0.06], [-0.38, -0.10], [-0.32, -0.14], [-0.26, -0.18]])
    )
    world = CalibrationWorld(left, HEIGHT, markers=line, errors=KinematicErrors.none())
    q = left.neutral()
    measured = {i: np.append(line.centre_of(i), HEIGHT) for i in line.ids}
    with pytest.raises(DegenerateMarkersError, match="collinear"):
        calibrate_table(
            VirtualCamera(left, world.model_camera, HEIGHT), [MarkerView(q, world.capture(q))], measured
        )


def test_duplicated_markers_are_rejected(world: CalibrationWorld, left: ICubArmModel) -> None:
    q = left.neutral()
    copy = TableMarkers((2,), np.array([[-0.26, 0.15]]))  # a second marker 2, on the other side
    texture = TableTexture.plain(left.workspace).with_markers(world.markers).with_markers(copy)
    image = PlanarRenderer(texture, HEIGHT).render_camera(world.truth.camera_pose(q), world.true_camera)
    measured = {i: np.append(world.markers.centre_of(i), HEIGHT) for i in world.markers.ids}
    with pytest.raises(DegenerateMarkersError, match="detected more than once"):
        calibrate_table(VirtualCamera(left, world.model_camera, HEIGHT), [MarkerView(q, image)], measured)


@pytest.mark.parametrize(
    "image",
    [
        np.zeros((480, 640, 3), np.uint8),
        np.zeros((240, 320, 3), np.float64),
        np.zeros((240, 320, 2), np.uint8),
    ],
)
def test_wrong_image_size_or_type_is_rejected(image: np.ndarray, left: ICubArmModel) -> None:
    with pytest.raises(ImageFormatError):
        calibrate_table(VirtualCamera(left), [MarkerView(left.neutral(), image)], {})


def test_table_not_in_view_is_rejected() -> None:
    up = ICubArmModel("left", locked={"neck_pitch": 30 * DEG, "eyes_tilt": 15 * DEG})
    image = np.zeros((240, 320, 3), np.uint8)
    with pytest.raises(TableNotInViewError, match="table"):
        calibrate_table(VirtualCamera(up, PinholeCamera(), HEIGHT), [MarkerView(up.neutral(), image)], {})
