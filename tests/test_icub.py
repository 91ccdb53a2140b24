"""The iCub model: eye chain against iKin, mirrored arms, limits, locked joints."""

from __future__ import annotations

import importlib.metadata
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from tableclean.errors import TableCleanError, UnknownArmError, UnknownFrameError
from tableclean.robots import ICubArmModel, icub_full_model
from tableclean.robots.icub import arm_joint_names, icub_urdf
from tableclean.robots.icub_eye_chain import V1_CAMERA_OFFSET_BOUND, V2_CAMERA_OFFSET_BOUND

import ikin_reference as ik

EYE_CHAIN_JOINTS = (
    "torso_pitch",
    "torso_roll",
    "torso_yaw",
    "neck_pitch",
    "neck_roll",
    "neck_yaw",
    "eyes_tilt",
)
PAN = {"right": "r_eye_pan", "left": "l_eye_pan"}


def _full_q(values: np.ndarray, eye: str) -> np.ndarray:
    full = icub_full_model()
    q = full.neutral()
    index = {name: i for i, name in enumerate(full.joint_names)}
    for name, value in zip((*EYE_CHAIN_JOINTS, PAN[eye]), values, strict=True):
        q[index[name]] = value
    return q


def _angle(Ra: np.ndarray, Rb: np.ndarray) -> float:
    """The angle of Ra^T Rb [rad], from its skew part and trace (accurate near 0, where the
    arccos of the trace alone resolves only ~3e-8 rad)."""
    R = Ra.T @ Rb
    sine = np.linalg.norm([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]) / 2.0
    return float(np.arctan2(sine, (np.trace(R) - 1.0) / 2.0))


@pytest.mark.parametrize("eye", ["right", "left"])
def test_eye_links_anchored_on_urdf_head_match_ikin(eye: str) -> None:
    full = icub_full_model()
    rng = np.random.default_rng(7)
    for _ in range(200):
        q_ikin = ik.random_q(rng, "v1", eye)
        q = _full_q(q_ikin, eye)
        T_camera = full.camera_pose(q, eye)
        # iKin's DH frame 4 turned by the neck yaw, placed at the URDF's head origin
        T_anchor = ik.frame_before_link(q_ikin, 5, "v1", eye) @ ik.dh(0.0, 0.0, 0.0, q_ikin[5])
        T_anchor[:3, 3] = full.frame_pose(q, "head")[:3, 3]
        T_ref = ik.eye_from_anchor(T_anchor, q_ikin[6:], eye, ik.V2_NECK[2])
        assert np.linalg.norm(T_camera[:3, 3] - T_ref[:3, 3]) < 1e-9  # the same chain: round-off
        assert _angle(T_camera[:3, :3], T_ref[:3, :3]) < 1e-9


@pytest.mark.parametrize("eye", ["right", "left"])
@pytest.mark.parametrize(
    ("version", "bound"), [("v1", V1_CAMERA_OFFSET_BOUND), ("v2", V2_CAMERA_OFFSET_BOUND)]
)
def test_whole_eye_chain_differs_from_ikin_by_at_most_the_neck_offset(
    eye: str, version: str, bound: float
) -> None:
    full = icub_full_model()
    rng = np.random.default_rng(11)
    worst = 0.0
    for _ in range(200):
        q_ikin = ik.random_q(rng, version, eye)
        T_camera = full.camera_pose(_full_q(q_ikin, eye), eye)
        T_ref = ik.eye_pose(q_ikin, version, eye)
        worst = max(worst, float(np.linalg.norm(T_camera[:3, 3] - T_ref[:3, 3])))
        assert _angle(T_camera[:3, :3], T_ref[:3, :3]) < 1e-6  # the rotations are the same chain
    assert worst <= bound + 1e-9
    assert worst > 0.5 * bound  # the offset is real, and the bound is not loose by orders


def test_camera_frame_is_optical_z_forward_x_right_y_down() -> None:
    full = icub_full_model()
    q = _full_q(np.zeros(8), "right")
    R = full.camera_pose(q, "right")[:3, :3]
    # frame O: x backward, y to the robot's right, z up
    np.testing.assert_allclose(R[:, 2], [-1.0, 0.0, 0.0], atol=1e-9)  # looks forward
    np.testing.assert_allclose(R[:, 0], [0.0, 1.0, 0.0], atol=1e-9)  # image x to the right
    np.testing.assert_allclose(R[:, 1], [0.0, 0.0, -1.0], atol=1e-9)  # image y down


def test_cameras_sit_a_baseline_apart_at_the_ikin_v1_position() -> None:
    full = icub_full_model()
    q = _full_q(np.zeros(8), "right")
    right = full.camera_pose(q, "right")[:3, 3]
    left = full.camera_pose(q, "left")[:3, 3]
    np.testing.assert_allclose(right - left, [0.0, 0.068, 0.0], atol=1e-9)
    # DESIGN.md: v1 puts the right eye at (-0.0628, 0.034, 0.3408) at q = 0
    assert np.linalg.norm(right - [-0.0628, 0.034, 0.3408]) < V1_CAMERA_OFFSET_BOUND


def test_left_and_right_arms_mirror_each_other() -> None:
    right, left = ICubArmModel("right"), ICubArmModel("left")
    rng = np.random.default_rng(3)
    mirror_torso = np.array([1.0, -1.0, -1.0] + [1.0] * 7)  # torso roll and yaw flip sign
    for _ in range(100):
        q = rng.uniform(right.limits.lower, right.limits.upper)
        p_right = right.tool_pose(q)[:3, 3]
        p_left = left.tool_pose(q * mirror_torso)[:3, 3]
        np.testing.assert_allclose(p_left, p_right * [1.0, -1.0, 1.0], atol=1e-6)


def _example_robot_data_icub() -> pin.Model:
    """Pinocchio's standard iCub (``example-robot-data``'s ``icub.urdf``), kinematics only."""
    share = "cmeel.prefix/share/example-robot-data/robots/icub_description/robots/icub.urdf"
    path = Path(str(importlib.metadata.distribution("example-robot-data").locate_file(share)))
    assert path.is_file(), f"example-robot-data has no {share}"
    return pin.buildModelFromUrdf(str(path))


@pytest.mark.parametrize("arm", ["right", "left"])
def test_arm_kinematics_and_limits_match_example_robot_data(arm: str) -> None:
    """The torso-and-arm chain, root_link to the hand's DH frame, is the reference iCub's, at
    random postures within the limits, and so are the limits. The reference prints pi/2 as
    1.5708 (``UrdfEditor.snap_origin_angles``), a few 1e-6 rad per joint, so its hand lies
    1.5e-5 rad and 5e-6 m off ours at most on these postures."""
    model, reference = ICubArmModel(arm), _example_robot_data_icub()
    data = reference.createData()
    hand = f"{arm[0]}_hand_dh_frame"
    at = [reference.idx_qs[reference.getJointId(name)] for name in model.joint_names]
    np.testing.assert_allclose(reference.lowerPositionLimit[at], model.limits.lower, atol=1e-9)
    np.testing.assert_allclose(reference.upperPositionLimit[at], model.limits.upper, atol=1e-9)
    rng = np.random.default_rng(11)
    for _ in range(50):
        q = rng.uniform(model.limits.lower, model.limits.upper)
        q_reference = pin.neutral(reference)
        q_reference[at] = q
        pin.framesForwardKinematics(reference, data, q_reference)
        root = data.oMf[reference.getFrameId("root_link")]
        expected = root.inverse() * data.oMf[reference.getFrameId(hand)]
        pose = model.full.frame_pose(model.full_q(q), hand)
        assert np.linalg.norm(pose[:3, 3] - expected.translation) < 1e-5
        assert np.linalg.norm(pin.log3(pose[:3, :3].T @ expected.rotation)) < 5e-5


def test_velocity_limits_are_real_not_the_urdf_placeholder() -> None:
    for arm in ("right", "left"):
        model = ICubArmModel(arm)
        assert np.all(model.limits.velocity <= np.deg2rad(100.0) + 1e-12)
        assert np.all(model.limits.velocity >= np.deg2rad(10.0))
    assert np.all(icub_full_model().limits.velocity < 3.0)  # the URDF says 100 rad/s


def test_control_model_frees_torso_and_one_arm_only() -> None:
    model = ICubArmModel("left")
    assert model.joint_names == arm_joint_names("left")
    assert model.nq == 10
    assert "r_elbow" in model.locked and "neck_pitch" in model.locked and "eyes_tilt" in model.locked


def test_locked_head_posture_moves_the_camera_in_the_control_model() -> None:
    down = ICubArmModel("right", {"neck_pitch": -0.6})
    level = ICubArmModel("right", {"neck_pitch": 0.0})
    q = down.neutral()
    z_down = down.camera_pose(q)[:3, 2]
    z_level = level.camera_pose(q)[:3, 2]
    assert z_down[2] < z_level[2] - 0.3  # looks further down
    # and it is the full model's camera at the same joint values
    np.testing.assert_allclose(
        down.camera_pose(q), down.full.camera_pose(down.full_q(q), "right"), atol=1e-12
    )


def test_control_model_tool_matches_full_model() -> None:
    model = ICubArmModel("right")
    rng = np.random.default_rng(5)
    for _ in range(20):
        q = rng.uniform(model.limits.lower, model.limits.upper)
        np.testing.assert_allclose(
            model.tool_pose(q), model.full.frame_pose(model.full_q(q), "r_sponge"), atol=1e-12
        )


def test_sponge_is_one_thickness_out_of_each_palm() -> None:
    full = icub_full_model()
    q = full.neutral()
    for prefix in ("r", "l"):
        T_hand = full.frame_pose(q, f"{prefix}_hand_dh_frame")
        T_sponge = full.frame_pose(q, f"{prefix}_sponge")
        offset = T_hand[:3, :3].T @ (T_sponge[:3, 3] - T_hand[:3, 3])
        assert np.linalg.norm(offset) == pytest.approx(0.03)
        # sponge z and the offset point the same way, out of the palm
        assert offset @ (T_hand[:3, :3].T @ T_sponge[:3, 2]) == pytest.approx(0.03)


def test_meshes_resolve_without_ros_package_path(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    icub_urdf.cache_clear()
    urdf = icub_urdf()
    assert "package://" not in urdf
    mesh_paths = [part.split('"')[0] for part in urdf.split('filename="')[1:]]
    assert len(mesh_paths) > 20
    assert all(Path(p).is_file() for p in mesh_paths)


def test_placo_loads_the_control_model_and_agrees_with_pinocchio() -> None:
    model = ICubArmModel("right")
    q = model.neutral()
    robot = model.make_placo_robot(q)
    np.testing.assert_allclose(robot.get_T_world_frame(model.tool_frame), model.tool_pose(q), atol=1e-9)
    np.testing.assert_allclose(model.placo_q(robot), q)


def test_bad_arm_and_bad_locked_joints_raise_clear_errors() -> None:
    with pytest.raises(UnknownArmError, match="right, left"):
        ICubArmModel("middle")
    with pytest.raises(UnknownFrameError, match="free joint"):
        ICubArmModel("right", {"r_elbow": 0.5})
    with pytest.raises(UnknownFrameError, match="Lockable joints"):
        ICubArmModel("right", {"nose": 0.0})
    with pytest.raises(TableCleanError, match="neck_pitch"):
        ICubArmModel("right", {"neck_pitch": 3.0})  # outside its limits
