"""The iCub of paper 1 (``iCubLisboa01`` from ``icub-models``), with eyes, sponges
and real velocity limits, as a full model and as per-arm control models.

Frame O is the URDF's ``root_link``: x backward, y to the robot's right, z up.
"""

from __future__ import annotations

from collections.abc import Mapping
from functools import lru_cache
from pathlib import Path

import icub_models
import numpy as np
import pinocchio as pin

from tableclean.errors import UnknownArmError, UnknownFrameError
from tableclean.robots.icub_eye_chain import EYES, add_eye_chain, camera_frame_name
from tableclean.robots.robot_model import FloatArray, LinearInequalities, RobotModel
from tableclean.robots.table_workspace import TableWorkspace
from tableclean.robots.urdf_editor import UrdfEditor, make_transform

ICUB_MODEL_NAME = "iCubLisboa01"
ARMS = ("right", "left")
_PREFIX = {"right": "r", "left": "l"}
_DEG = np.pi / 180.0

TORSO_JOINTS = ("torso_pitch", "torso_roll", "torso_yaw")
ARM_JOINTS = (
    "shoulder_pitch",
    "shoulder_roll",
    "shoulder_yaw",
    "elbow",
    "wrist_prosup",
    "wrist_pitch",
    "wrist_yaw",
)
HEAD_JOINTS = ("neck_pitch", "neck_roll", "neck_yaw", "eyes_tilt", "r_eye_pan", "l_eye_pan")

#: Joint velocity limits [deg/s]. The URDF says 100 rad/s, which no iCub motor
#: does. These follow the iCub's position-control limits (jntVelMax-style
#: caps): the torso carries the upper body through high-ratio gears and is
#: kept slow; shoulder, elbow and wrist reach ~100 deg/s; the head and eyes
#: are capped at the 100 deg/s of the iCub simulator.
VELOCITY_LIMITS_DEG = {
    "torso": 50.0,
    "shoulder": 100.0,
    "elbow": 100.0,
    "wrist": 100.0,
    "neck": 100.0,
    "leg": 50.0,
}

#: Acceleration limit of commanded trajectories [rad/s^2]: 10 rad/s^2 (573 deg/s^2),
#: above what the iCub's minimum-jerk position controller asks for in a wipe,
#: below what its harmonic drives deliver.
ACCELERATION_LIMIT = 10.0

#: Sponge thickness [m]: a kitchen sponge block held flat under the palm.
SPONGE_THICKNESS = 0.03

#: Default posture of the joints the control model locks [rad]: the head looks
#: down at the table (neck pitch -35 deg, eyes tilted -25 deg); anything not
#: named here is set to 0, clipped into its limits. The other arm is locked at
#: :data:`IDLE_ARM`.
DEFAULT_HEAD_POSTURE = {"neck_pitch": -35 * _DEG, "eyes_tilt": -25 * _DEG}

#: Neutral arm posture [rad], inside the limits and the shoulder cable
#: constraints, with the hand above the table: shoulder pitch -40 deg, roll
#: 30 deg, yaw 0, elbow 60 deg, wrist 0. The torso is upright.
NEUTRAL_ARM = np.array([-40.0, 30.0, 0.0, 60.0, 0.0, 0.0, 0.0]) * _DEG

#: Posture the control model locks the idle arm at [rad]: :data:`NEUTRAL_ARM` with the
#: shoulder rolled out to 70 deg, the upper arm raised to the side. The torso bends and turns
#: to bring the other hand to the lower tables (up to about 55 deg of one torso joint), and
#: the idle arm rides along: at the neutral posture its hand dipped up to 12 cm below the
#: table top at the table's side edge, through the table. Raised, the idle arm's elbow,
#: forearm, wrist and hand frames stayed at least 15 cm above the table wherever they came
#: within 6 cm of it, over 32 scripted left-arm wipes at the four table heights, and 12 cm
#: or more over the wipes of both arms that ``tests/test_trajectory_tracker.py`` tracks. Not
#: always: at the highest table, right-arm wipes near the table's near right corner rolled the
#: torso enough to bring the left forearm to 2.8 cm above it, so the tracker keeps these frames
#: clear with QP rows (``control.placo_constraints.TableClearanceRows``).
IDLE_ARM = np.array([-40.0, 70.0, 0.0, 60.0, 0.0, 0.0, 0.0]) * _DEG

#: Frames of the idle arm (after its ``r_`` or ``l_`` prefix) that an arm model asks the
#: table clearance check to keep above the table (``RobotModel.clearance_frames``).
IDLE_ARM_CLEARANCE_FRAMES = ("elbow", "forearm", "wrist_pitch", "hand", "hand_dh_frame", "sponge")

#: The paper's table (50 x 50 cm) in front of the robot; the right arm reaches
#: x in [-0.45, -0.20], y in [0, 0.25] (the left arm: y mirrored). The table's
#: near edge is the band's near edge, so that corner o (the lentils' target, the
#: table corner nearest the robot on the arm's side) is the band's own corner and
#: the sponge can drag lentils into it. The band's near edge is about as near the
#: body as the hand gets at the lowest table: at h_t = -0.15 m a drag to x = -0.20
#: misses by 10 mm at y = 0.02 and 8 mm at y = 0.05 (0.2 mm from y = 0.12 out).
#: Heights are the paper's recording height (-1 cm) and test heights (-5, -10, -15 cm).
ICUB_TABLE_X = (-0.70, -0.20)
ICUB_TABLE_Y = (-0.25, 0.25)
ICUB_REACH_X = (-0.45, -0.20)
ICUB_REACH_Y = {"right": (0.0, 0.25), "left": (-0.25, 0.0)}
ICUB_TABLE_HEIGHTS = (-0.15, -0.10, -0.05, -0.01)


def shoulder_cable_constraints(joint_names: tuple[str, ...], prefix: str) -> LinearInequalities:
    """iKin's ``iCubShoulderConstr``: the shoulder's cable-driven coupling limits.

    In degrees, with t0, t1, t2 the shoulder pitch, roll and yaw, iKin keeps
    1.71 t0 - 1.71 t1 >= -347, -366.57 <= 1.71 (t0 - t1 - t2) <= 112.42 and
    -66.6 <= t1 + t2 <= 213.3 (the same for both arms). Here they are rows of
    A q <= b with q in radians (a row c . t <= b becomes c . q <= b pi / 180).

    Args:
        joint_names: the model's joint order.
        prefix: ``r`` or ``l``.
    """
    t0, t1, t2 = (joint_names.index(f"{prefix}_shoulder_{j}") for j in ("pitch", "roll", "yaw"))
    rows_deg = [  # (coefficients on t0, t1, t2), bound, name; each row reads c . t <= bound
        ((-1.71, 1.71, 0.0), 347.0, "1.71 (t0 - t1) >= -347"),
        ((1.71, -1.71, -1.71), 112.42, "1.71 (t0 - t1 - t2) <= 112.42"),
        ((-1.71, 1.71, 1.71), 366.57, "1.71 (t0 - t1 - t2) >= -366.57"),
        ((0.0, 1.0, 1.0), 213.3, "t1 + t2 <= 213.3"),
        ((0.0, -1.0, -1.0), 66.6, "t1 + t2 >= -66.6"),
    ]
    A = np.zeros((len(rows_deg), len(joint_names)))
    for row, (coefficients, _, _) in enumerate(rows_deg):
        A[row, [t0, t1, t2]] = coefficients
    b = np.array([bound for _, bound, _ in rows_deg]) * _DEG
    return LinearInequalities(A, b, tuple(f"shoulder cable: {name} [deg]" for *_, name in rows_deg))


def check_arm(arm: str) -> str:
    """Return ``arm`` if it is ``right`` or ``left``; raise otherwise."""
    if arm not in ARMS:
        raise UnknownArmError(f"unknown arm {arm!r}; expected one of: {', '.join(ARMS)}")
    return arm


def icub_package_dir() -> Path:
    """Folder that holds the ``iCub`` package of ``icub-models`` (its meshes)."""
    return Path(icub_models.get_models_path()).parent.parent


def _velocity_limit(joint: str) -> float:
    for part in ("torso", "shoulder", "elbow", "wrist", "neck"):
        if part in joint:
            return VELOCITY_LIMITS_DEG[part] * _DEG
    return VELOCITY_LIMITS_DEG["leg"] * _DEG


def _add_sponges(urdf: UrdfEditor) -> None:
    """A ``<p>_sponge`` frame under each palm, z out of the palm.

    iKin's hand frame (``<p>_hand_dh_frame``) has x along the fingers; the palm
    faces +z on the right hand and -z on the left (the left hand is palm-down
    when its frame is the root rotated by pi about z). The sponge frame sits
    one sponge thickness out of the palm, at the sponge's contact face, with z
    pointing out of the palm: palm-down means sponge z = -z of frame O.
    """
    for arm, prefix in _PREFIX.items():
        normal = 1.0 if arm == "right" else -1.0
        R = np.diag([1.0, normal, normal])
        T = make_transform(R, np.array([0.0, 0.0, normal * SPONGE_THICKNESS]))
        urdf.add_joint(f"{prefix}_sponge_joint", f"{prefix}_hand_dh_frame", f"{prefix}_sponge", T)


@lru_cache(maxsize=1)
def icub_urdf() -> str:
    """The full iCub URDF text: eyes, sponges, real velocity limits, absolute mesh
    paths, and the file's rounded right angles snapped to exact ones."""
    urdf = UrdfEditor.from_file(Path(icub_models.get_model_file(ICUB_MODEL_NAME)))
    urdf.resolve_package_uris({"iCub": icub_package_dir() / "iCub"})
    # The file prints pi/2 as 1.5708 and pi as 3.14159; snap them so that the
    # mirrored arms and the iKin chain agree to round-off, not to 3e-6 m.
    urdf.snap_origin_angles()
    add_eye_chain(urdf)
    _add_sponges(urdf)
    for joint in urdf.joint_names():
        urdf.set_limits(joint, velocity=_velocity_limit(joint))
    return urdf.to_string()


def idle_arm_of(arm: str) -> str:
    """The arm a control model of ``arm`` locks: the other one."""
    return "left" if check_arm(arm) == "right" else "right"


def arm_joint_names(arm: str) -> tuple[str, ...]:
    """The joints a control model of ``arm`` leaves free: torso, then the arm."""
    prefix = _PREFIX[check_arm(arm)]
    return TORSO_JOINTS + tuple(f"{prefix}_{j}" for j in ARM_JOINTS)


class ICubArmModel(RobotModel):
    """Control model of one iCub arm: the torso and that arm free, the rest locked.

    The locked joints (legs, the other arm, neck and eyes) are fixed joints in the
    URDF text at the values the caller gives, so placo and pinocchio use the same
    model, and the camera frames follow the given head posture.

    Args:
        arm: ``right`` or ``left``.
        locked: joint name -> value [rad] for any locked joint; the neck and eye
            joints default to :data:`DEFAULT_HEAD_POSTURE`, the other arm to
            :data:`IDLE_ARM`, everything else to 0 clipped into the limits.

    Attributes:
        arm: the arm.
        full: the full iCub model (every joint free), for camera kinematics and the viewer.
        locked: every locked joint's value [rad].
    """

    def __init__(self, arm: str, locked: Mapping[str, float] | None = None) -> None:
        self.arm = check_arm(arm)
        self.full = icub_full_model()
        free = arm_joint_names(arm)
        self.locked = default_locked_posture(arm)
        for name, value in (locked or {}).items():
            if name in free:
                raise UnknownFrameError(
                    f"{name!r} is a free joint of the {arm} arm model and cannot be locked. "
                    f"Lockable joints: {', '.join(self.locked)}"
                )
            if name not in self.locked:
                raise UnknownFrameError(
                    f"iCub has no joint {name!r}. Lockable joints: {', '.join(self.locked)}"
                )
            self.locked[name] = float(value)
        self.full.check_q(self.full_q_of(self.locked, {}), name="locked joint values")

        urdf = UrdfEditor(icub_urdf(), source=f"{ICUB_MODEL_NAME} ({arm} arm)")
        urdf.lock_joints(self.locked)
        prefix = _PREFIX[arm]
        neutral = np.concatenate([np.zeros(len(TORSO_JOINTS)), NEUTRAL_ARM])
        super().__init__(
            urdf.to_string(),
            name=f"iCub {arm} arm",
            tool_frame=f"{prefix}_sponge",
            camera_frames={eye: camera_frame_name(eye) for eye in EYES},
            workspace=TableWorkspace(
                table_x=ICUB_TABLE_X,
                table_y=ICUB_TABLE_Y,
                reach_x=ICUB_REACH_X,
                reach_y=ICUB_REACH_Y[arm],
                heights=ICUB_TABLE_HEIGHTS,
            ),
            neutral=neutral,
            joint_inequalities=shoulder_cable_constraints(free, prefix),
            acceleration_limit=ACCELERATION_LIMIT,
            clearance_frames=[f"{_PREFIX[idle_arm_of(arm)]}_{f}" for f in IDLE_ARM_CLEARANCE_FRAMES],
        )
        if self.joint_names != free:
            raise UnknownFrameError(f"expected free joints {free}, the model has {self.joint_names}")

    def full_q(self, q: FloatArray) -> FloatArray:
        """The full model's configuration for this arm model's (n,) ``q`` [rad]."""
        arr = self.check_q(q, within_limits=False)
        return self.full_q_of(self.locked, dict(zip(self.joint_names, arr, strict=True)))

    def full_q_of(self, *values: Mapping[str, float]) -> FloatArray:
        """Full-model configuration from joint-name -> value maps (later maps win);
        joints in no map keep the full model's neutral value."""
        q = self.full.neutral()
        index = {name: i for i, name in enumerate(self.full.joint_names)}
        for mapping in values:
            for name, value in mapping.items():
                q[index[name]] = value
        return q


@lru_cache(maxsize=1)
def icub_full_model() -> RobotModel:
    """The whole iCub, every joint free, with eyes and both sponges.

    Its tool frame is the right sponge; use :class:`ICubArmModel` for control.
    """
    urdf = icub_urdf()
    # The neutral posture needs the joint order and limits before the model exists.
    model = pin.buildModelFromXML(urdf)
    names = list(model.names[1:])
    zero_clipped = np.clip(np.zeros(len(names)), model.lowerPositionLimit, model.upperPositionLimit)
    values = dict(zip(names, zero_clipped, strict=True))
    values.update(DEFAULT_HEAD_POSTURE)
    for arm in ARMS:
        values.update(dict(zip(arm_joint_names(arm)[3:], NEUTRAL_ARM, strict=True)))
    return RobotModel(
        urdf,
        name="iCub",
        tool_frame="r_sponge",
        camera_frames={eye: camera_frame_name(eye) for eye in EYES},
        workspace=TableWorkspace(
            table_x=ICUB_TABLE_X,
            table_y=ICUB_TABLE_Y,
            reach_x=ICUB_REACH_X,
            reach_y=(ICUB_REACH_Y["left"][0], ICUB_REACH_Y["right"][1]),
            heights=ICUB_TABLE_HEIGHTS,
        ),
        neutral=np.array([values[n] for n in names]),
    )


def default_locked_posture(arm: str) -> dict[str, float]:
    """Joint name -> value [rad] of every joint the ``arm`` control model locks."""
    full = icub_full_model()
    free = set(arm_joint_names(arm))
    neutral = dict(zip(full.joint_names, full.neutral(), strict=True))
    other = idle_arm_of(arm)
    neutral.update(zip(arm_joint_names(other)[3:], map(float, IDLE_ARM), strict=True))
    return {name: value for name, value in neutral.items() if name not in free}
