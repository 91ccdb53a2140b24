"""An independent numpy implementation of iKin's ``iCubEye`` chain (v1 and v2).

Written from the iKin link tables (DESIGN.md), not from tableclean's code, so
the tests can check the URDF-based model against it.
"""

from __future__ import annotations

import numpy as np

H0 = np.array([[0.0, -1.0, 0.0, 0.0], [0.0, 0.0, -1.0, 0.0], [1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]])
P2 = np.pi / 2
DEG = np.pi / 180

# (a, d, alpha, offset, lower_deg, upper_deg); joint order: torso pitch, roll, yaw,
# neck pitch, roll, yaw, eye tilt, eye pan.
TORSO = [
    (0.032, 0.0, P2, 0.0, -22, 84),
    (0.0, -0.0055, P2, -P2, -39, 39),
]
V1_TORSO_YAW = (0.00231, -0.1933, -P2, -P2, -59, 59)
V2_TORSO_YAW = (0.0, -0.2233, -P2, -P2, -59, 59)
V1_NECK = [
    (0.033, 0.0, P2, P2, -40, 30),
    (0.0, 0.001, -P2, -P2, -70, 60),
    (-0.054, 0.0825, -P2, P2, -55, 55),
]
V2_NECK = [
    (0.0095, 0.0, P2, P2, -40, 30),
    (0.0, 0.0, -P2, -P2, -70, 60),
    (-0.0509, 0.08205, -P2, P2, -55, 55),
]


def eye_links(eye: str) -> list[tuple[float, float, float, float, float, float]]:
    d = 0.034 if eye == "right" else -0.034
    return [(0.0, d, -P2, 0.0, -35, 15), (0.0, 0.0, P2, -P2, -50, 50)]


def chain(version: str, eye: str) -> list[tuple[float, float, float, float, float, float]]:
    if version == "v1":
        return [*TORSO, V1_TORSO_YAW, *V1_NECK, *eye_links(eye)]
    return [*TORSO, V2_TORSO_YAW, *V2_NECK, *eye_links(eye)]


def dh(a: float, d: float, alpha: float, theta: float) -> np.ndarray:
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0, sa, ca, d],
            [0, 0, 0, 1.0],
        ]
    )


def eye_pose(q: np.ndarray, version: str = "v1", eye: str = "right") -> np.ndarray:
    """T_root_eye of iKin's iCubEye for the 8 joint values q [rad]."""
    T = H0.copy()
    for (a, d, alpha, offset, _, _), theta in zip(chain(version, eye), q, strict=True):
        T = T @ dh(a, d, alpha, theta + offset)
    return T


def frame_before_link(q: np.ndarray, link: int, version: str = "v1", eye: str = "right") -> np.ndarray:
    """T_root_(DH frame link-1): the pose after the first ``link`` links."""
    T = H0.copy()
    for (a, d, alpha, offset, _, _), theta in zip(chain(version, eye)[:link], q[:link], strict=True):
        T = T @ dh(a, d, alpha, theta + offset)
    return T


def eye_from_anchor(
    T_root_dh4_rotated: np.ndarray, q_tail: np.ndarray, eye: str, neck_yaw: tuple
) -> np.ndarray:
    """The eye pose from DH frame 4 already turned by the neck yaw angle.

    ``q_tail`` holds (eye tilt, eye pan) [rad]; ``neck_yaw`` is the (a, d, alpha,
    offset, ...) row whose fixed part follows the yaw rotation.
    """
    a, d, alpha, offset = neck_yaw[:4]
    T = T_root_dh4_rotated @ dh(a, d, alpha, offset)
    for (a, d, alpha, offset, _, _), theta in zip(eye_links(eye), q_tail, strict=True):
        T = T @ dh(a, d, alpha, theta + offset)
    return T


def random_q(rng: np.random.Generator, version: str = "v1", eye: str = "right") -> np.ndarray:
    """Random joint values inside iKin's ranges [rad]."""
    return np.array([rng.uniform(lo, hi) * DEG for (*_, lo, hi) in chain(version, eye)])
