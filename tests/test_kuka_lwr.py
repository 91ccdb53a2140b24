"""The KUKA LWR4+ URDF against its standard DH table."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from tableclean.robots import KukaLwrModel
from tableclean.robots.kuka_lwr import KUKA_URDF_PATH

D = [0.3105, 0.0, 0.4, 0.0, 0.39, 0.0, 0.078]
ALPHA = [np.pi / 2, -np.pi / 2, -np.pi / 2, np.pi / 2, np.pi / 2, -np.pi / 2, 0.0]


def dh_flange(q: np.ndarray) -> np.ndarray:
    """T_0_7 of the standard DH table (a = 0), written independently of the URDF."""
    T = np.eye(4)
    for theta, d, alpha in zip(q, D, ALPHA, strict=True):
        ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
        T = T @ np.array(
            [
                [ct, -st * ca, st * sa, 0.0],
                [st, ct * ca, -ct * sa, 0.0],
                [0.0, sa, ca, d],
                [0, 0, 0, 1.0],
            ]
        )
    return T


def test_forward_kinematics_equals_numpy_dh_at_50_configurations() -> None:
    model = KukaLwrModel()
    rng = np.random.default_rng(0)
    for _ in range(50):
        q = rng.uniform(model.limits.lower, model.limits.upper)
        T_dh = dh_flange(q)
        np.testing.assert_allclose(model.frame_pose(q, "lwr_flange"), T_dh, atol=1e-9)
        brush = T_dh.copy()
        brush[:3, 3] += 0.15 * T_dh[:3, 2]
        np.testing.assert_allclose(model.tool_pose(q), brush, atol=1e-9)


def test_urdf_loads_in_pinocchio_file_parser_and_placo() -> None:
    from_file = pin.buildModelFromUrdf(str(KUKA_URDF_PATH))
    assert from_file.nq == 7
    model = KukaLwrModel()
    robot = model.make_placo_robot()
    q = model.neutral()
    np.testing.assert_allclose(robot.get_T_world_frame("brush"), model.tool_pose(q), atol=1e-9)


def test_limits_are_the_datasheet_values() -> None:
    limits = KukaLwrModel().limits
    np.testing.assert_allclose(np.rad2deg(limits.upper), [170, 120, 170, 120, 170, 120, 170])
    np.testing.assert_allclose(limits.lower, -limits.upper)
    np.testing.assert_allclose(np.rad2deg(limits.velocity), [110, 110, 128, 128, 204, 184, 184])
    np.testing.assert_allclose(limits.effort, [176, 176, 100, 100, 100, 38, 38])


def test_mass_matrix_is_positive_definite_and_arm_weighs_about_16_kg() -> None:
    model = KukaLwrModel()
    rng = np.random.default_rng(1)
    for _ in range(10):
        q = rng.uniform(model.limits.lower, model.limits.upper)
        M = pin.crba(model.model, model.data, q)
        M = np.triu(M) + np.triu(M, 1).T
        assert np.linalg.eigvalsh(M).min() > 0.0
    masses = [inertia.mass for inertia in model.model.inertias[1:]]
    assert 13.0 < sum(masses) < 17.0  # arm + brush; the 2 kg base is fixed to the world


def test_neutral_brush_points_down_over_the_table() -> None:
    model = KukaLwrModel()
    T = model.tool_pose(model.neutral())
    assert T[2, 2] < -0.99
    assert model.workspace.contains(T[None, :2, 3])[0]
