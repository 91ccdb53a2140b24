"""The simulated marked table: images from the true pose, marker positions from the hand."""

from __future__ import annotations

import numpy as np
import pytest

from tableclean.errors import PlacementError, SimulationError
from tableclean.robots import ICubArmModel
from tableclean.sim import CalibrationWorld, KinematicErrors
from tableclean.vision import TableMarkers

DEG = np.pi / 180


@pytest.fixture(scope="module")
def left() -> ICubArmModel:
    return ICubArmModel("left")


def test_error_free_hand_measures_the_true_marker_positions(left: ICubArmModel) -> None:
    world = CalibrationWorld(left, -0.10, errors=KinematicErrors.none())
    m = world.measure_markers()
    expected = np.column_stack([world.markers.centres, np.full(len(world.markers), -0.10)])
    np.testing.assert_allclose(m.positions, expected, atol=2e-3)
    np.testing.assert_allclose(m.positions, m.true_positions, atol=1e-12)


def test_encoder_offsets_make_the_hand_report_wrong_positions(left: ICubArmModel) -> None:
    world = CalibrationWorld(left, -0.10, errors=KinematicErrors({"l_shoulder_pitch": 2 * DEG}))
    m = world.measure_markers()
    offsets = np.linalg.norm(m.positions - m.true_positions, axis=1)
    assert (offsets > 5e-3).all() and (offsets < 3e-2).all()
    np.testing.assert_allclose(m.true_positions[:, :2], world.markers.centres, atol=2e-3)
    for q in m.q_encoder:  # the readings put the model's hand where it reports
        left.check_q(world.truth.true_q(q))


def test_images_come_from_the_true_pose_and_lens(left: ICubArmModel) -> None:
    errors = KinematicErrors({"neck_pitch": 2 * DEG}, fx_error=0.03)
    world = CalibrationWorld(left, -0.10, errors=errors)
    truthful = CalibrationWorld(left, -0.10, errors=KinematicErrors.none())
    q = left.neutral()
    assert world.capture(q).shape == (240, 320, 3)
    assert np.abs(world.capture(q).astype(int) - truthful.capture(q)).mean() > 5.0
    np.testing.assert_array_equal(world.ground_truth_virtual(), truthful.ground_truth_virtual())


def test_postures_are_seeded_and_inside_the_limits(left: ICubArmModel) -> None:
    world = CalibrationWorld(left, -0.10)
    a, b = world.postures(5, seed=3), world.postures(5, seed=3)
    np.testing.assert_array_equal(a, b)
    for q in a:
        left.check_q(q)


def test_unreachable_markers_and_bad_heights_are_errors(left: ICubArmModel) -> None:
    far = TableMarkers((0, 1, 2, 3), np.array([[-0.5, 0.2], [-0.5, 0.1], [-0.4, 0.2], [-0.4, 0.1]]))
    with pytest.raises(PlacementError, match="cannot reach marker"):
        CalibrationWorld(left, -0.10, markers=far).measure_markers()
    with pytest.raises(SimulationError, match="finite"):
        CalibrationWorld(left, float("inf"))
