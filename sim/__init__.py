"""The simulated world: the table texture, the planar renderer into a camera
(true kinematics and lens), the robot's simulated kinematic errors, and the
marked-table world that ``tableclean calibrate`` uses without a camera image.
"""

from tableclean.sim.calibration_world import CalibrationWorld, MarkerMeasurement
from tableclean.sim.kinematic_errors import KinematicErrors, TrueKinematics
from tableclean.sim.planar_renderer import PlanarRenderer, RenderSettings
from tableclean.sim.table_texture import TableTexture

__all__ = [
    "CalibrationWorld",
    "KinematicErrors",
    "MarkerMeasurement",
    "PlanarRenderer",
    "RenderSettings",
    "TableTexture",
    "TrueKinematics",
]
