"""The KUKA LWR4+ of paper 2, from the URDF in this folder (written from its DH table).

Frame O is the robot base (``lwr_link_0``, DH frame 0): z up along joint 1. The
sweeping table is the plane z = 0 in front of the robot (x > 0); the ``brush``
frame is the contact point of the brush, z pointing out of the flange.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np

from tableclean.robots.robot_model import RobotModel
from tableclean.robots.table_workspace import TableWorkspace
from tableclean.robots.urdf_editor import UrdfEditor

KUKA_URDF_PATH = Path(__file__).with_name("kuka_lwr4.urdf")
_DEG = np.pi / 180.0

#: Neutral posture [rad]: the arm bent over the table with the brush pointing
#: down, every joint well inside its limits.
NEUTRAL = np.array([0.0, -45.0, 0.0, 80.0, 0.0, -55.0, 0.0]) * _DEG

#: Acceleration limit of commanded trajectories [rad/s^2]. The LWR4+ datasheet
#: gives none; 10 rad/s^2 is a conservative value for its FRI position mode.
ACCELERATION_LIMIT = 10.0

#: The sweeping table in the base frame [m]: a 0.55 x 0.8 m table top level with
#: the base; the brush reaches x in [0.40, 0.70], y in [-0.30, 0.30] pointing
#: down (nearer, the elbow hits its 120 deg limit; farther corners are beyond
#: the 0.79 m of upper arm plus forearm).
KUKA_WORKSPACE = TableWorkspace(
    table_x=(0.25, 0.80),
    table_y=(-0.40, 0.40),
    reach_x=(0.40, 0.70),
    reach_y=(-0.30, 0.30),
    heights=(0.0,),
)


@lru_cache(maxsize=1)
def kuka_urdf() -> str:
    """The KUKA LWR4+ URDF text (validated XML)."""
    return UrdfEditor.from_file(KUKA_URDF_PATH).to_string()


class KukaLwrModel(RobotModel):
    """The KUKA LWR4+ with a sweeping brush: seven free joints, no camera of its own.

    Paper 2's camera is fixed in the world; it belongs to the sweep scene in ``sim``.
    """

    def __init__(self) -> None:
        super().__init__(
            kuka_urdf(),
            name="KUKA LWR4+",
            tool_frame="brush",
            camera_frames={},
            workspace=KUKA_WORKSPACE,
            neutral=NEUTRAL,
            acceleration_limit=ACCELERATION_LIMIT,
        )
