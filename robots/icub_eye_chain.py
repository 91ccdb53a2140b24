"""The iCub eye joints and camera frames that the ``iCubLisboa01`` URDF lacks.

The links come from iKin's ``iCubEye`` chain (standard DH, A_i = Rz(theta_i +
offset_i) Tz(d_i) Tx(a_i) Rx(alpha_i); H0 rows [0,-1,0,0], [0,0,-1,0], [1,0,0,0],
[0,0,0,1]). They are anchored on the URDF's own ``head`` frame, the frame that the
URDF's ``neck_yaw`` joint turns:

- the neck-yaw link of iKin's ``v2`` head: (a, d, alpha, offset) =
  (-0.0509, 0.08205, -pi/2, pi/2). The URDF's neck pitch and roll links are v2's
  (0.0095 m and 0 m), so its neck-yaw link is taken from v2 as well;
- eye tilt: (0, +0.034 right / -0.034 left, -pi/2, 0), range [-35, 15] deg;
- eye pan: (0, 0, pi/2, -pi/2), range [-50, 50] deg.

The last iKin frame is the camera's optical frame: z forward, x right, y down.

**Disagreement with iKin.** The URDF is neither pure v1 nor pure v2 above the
torso: its torso-yaw link is v1's (a = 0.00231 m, d = -0.1933 m), its neck pitch
and roll are v2's (a = 0.0095 m, d = 0 m). Measured on 2000 random torso, neck and
eye configurations inside iKin's ranges (seeded; see tests/test_icub.py):

- anchored on the URDF ``head`` frame, the camera matches the iKin links above to
  1e-15 m and 5e-8 rad (after :func:`~tableclean.robots.icub.icub_urdf` snaps the
  file's 1.5708 to pi/2; before, the rounding left 2e-6 m and 2e-5 rad);
- the URDF ``head`` origin is 2.352 cm from iKin v1's (v1's neck pitch is 0.033 m);
- from the whole iKin v1 chain the camera differs by up to 2.62 cm, within
  :data:`V1_CAMERA_OFFSET_BOUND` = 2.76 cm (triangle inequality over the differing
  neck links);
- from the whole iKin v2 chain it differs by up to 3.01 cm, which is
  :data:`V2_CAMERA_OFFSET_BOUND`, the torso-yaw link difference.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from tableclean.robots.urdf_editor import FloatArray, UrdfEditor, make_transform


class DhLink(NamedTuple):
    """One iKin link, standard DH: Rz(theta + offset) Tz(d) Tx(a) Rx(alpha).

    Attributes:
        a: [m].
        d: [m].
        alpha: [rad].
        offset: added to the joint value [rad].
        lower: lower joint limit [rad].
        upper: upper joint limit [rad].
    """

    a: float
    d: float
    alpha: float
    offset: float
    lower: float
    upper: float


_DEG = np.pi / 180.0
HALF_PI = np.pi / 2.0

#: iKin v2 neck-yaw link, anchored on the URDF's head frame.
NECK_YAW_V2 = DhLink(-0.0509, 0.08205, -HALF_PI, HALF_PI, -55 * _DEG, 55 * _DEG)
#: Eye tilt, one joint for both eyes (the offset along the tilt axis is per eye).
EYE_TILT_RANGE = (-35 * _DEG, 15 * _DEG)
#: Half the baseline between the cameras, along the tilt axis [m]: + right, - left.
EYE_HALF_BASELINE = 0.034
EYE_PAN = DhLink(0.0, 0.0, HALF_PI, -HALF_PI, -50 * _DEG, 50 * _DEG)

#: Camera position bound against iKin v1 from the root [m]:
#: |0.033 - 0.0095| (neck pitch a) + |0.001 - 0| (neck roll d)
#: + |(-0.054, 0.0825) - (-0.0509, 0.08205)| (neck yaw a, d).
V1_CAMERA_OFFSET_BOUND = 0.0235 + 0.001 + float(np.hypot(0.054 - 0.0509, 0.0825 - 0.08205))
#: Camera position bound against iKin v2 from the root [m]: the torso-yaw link
#: differs by 0.03 m along its z (d) and 0.00231 m along its x (a).
V2_CAMERA_OFFSET_BOUND = float(np.hypot(0.2233 - 0.1933, 0.00231))

#: Rotation from the URDF ``head`` frame to iKin's DH frame 4 (the neck-yaw axis
#: frame before the yaw rotation), found by comparing the two chains.
R_HEAD_DH4 = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [-1.0, 0.0, 0.0]])

#: Eye velocity limit [rad/s]: 100 deg/s, the iCub simulator's head and eye limit.
EYE_VELOCITY_LIMIT = 100 * _DEG
#: Eye motor torque placeholder [N m]; eyes are position controlled and carry no load.
EYE_EFFORT_LIMIT = 1.0

EYES = {"right": "r", "left": "l"}


def dh_transform(a: float, d: float, alpha: float, theta: float) -> FloatArray:
    """Standard DH transform Rz(theta) Tz(d) Tx(a) Rx(alpha), shape (4, 4)."""
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def camera_frame_name(eye: str) -> str:
    """Name of the optical frame of ``eye`` (``right`` or ``left``)."""
    return f"{EYES[eye]}_eye_camera"


def add_eye_chain(urdf: UrdfEditor) -> None:
    """Add ``eyes_tilt``, ``r_eye_pan``, ``l_eye_pan`` and both camera frames.

    The joint frames are iKin's DH frames rotated by their joint: the tilt joint
    turns about the z axis of iKin frame 5, each pan joint about frame 6.
    """
    head_to_dh5 = make_transform(R_HEAD_DH4, np.zeros(3)) @ dh_transform(
        NECK_YAW_V2.a, NECK_YAW_V2.d, NECK_YAW_V2.alpha, NECK_YAW_V2.offset
    )
    z_axis = np.array([0.0, 0.0, 1.0])
    urdf.add_joint(
        "eyes_tilt",
        "head",
        "eyes_tilt_link",
        head_to_dh5,
        joint_type="revolute",
        axis=z_axis,
        limits=(*EYE_TILT_RANGE, EYE_VELOCITY_LIMIT, EYE_EFFORT_LIMIT),
    )
    for eye, prefix in EYES.items():
        sign = 1.0 if eye == "right" else -1.0
        # rest of the tilt link (theta = 0), then the pan offset
        tilt_to_pan = dh_transform(0.0, sign * EYE_HALF_BASELINE, -HALF_PI, 0.0) @ dh_transform(
            0.0, 0.0, 0.0, EYE_PAN.offset
        )
        urdf.add_joint(
            f"{prefix}_eye_pan",
            "eyes_tilt_link",
            f"{prefix}_eye_pan_link",
            tilt_to_pan,
            joint_type="revolute",
            axis=z_axis,
            limits=(EYE_PAN.lower, EYE_PAN.upper, EYE_VELOCITY_LIMIT, EYE_EFFORT_LIMIT),
        )
        pan_to_camera = dh_transform(EYE_PAN.a, EYE_PAN.d, EYE_PAN.alpha, 0.0)
        urdf.add_joint(
            f"{prefix}_eye_camera_joint",
            f"{prefix}_eye_pan_link",
            camera_frame_name(eye),
            pan_to_camera,
        )
