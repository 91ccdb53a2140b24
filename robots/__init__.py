"""Robot models: the iCub (``iCubLisboa01`` with eyes and sponges) and the KUKA
LWR4+ (a URDF written from its DH table), behind one interface, :class:`RobotModel`.
"""

from tableclean.robots.icub import ARMS, ICubArmModel, icub_full_model
from tableclean.robots.kuka_lwr import KukaLwrModel
from tableclean.robots.robot_model import JointLimits, LinearInequalities, RobotModel
from tableclean.robots.robot_registry import ROBOT_NAMES, load_robot
from tableclean.robots.table_workspace import TableWorkspace

__all__ = [
    "ARMS",
    "ROBOT_NAMES",
    "ICubArmModel",
    "JointLimits",
    "KukaLwrModel",
    "LinearInequalities",
    "RobotModel",
    "TableWorkspace",
    "icub_full_model",
    "load_robot",
]
