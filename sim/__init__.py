"""The simulated world: scenes, the planar renderer into a camera (true
kinematics and lens), the robot's simulated kinematic errors, the marked-table
world of ``tableclean calibrate``, the cleaning physics and the ground-truth
metrics of paper 1 (eqs. 8-9).
"""

from tableclean.sim.calibration_world import CalibrationWorld, MarkerMeasurement
from tableclean.sim.cleaning_physics import (
    BrushConfig,
    BrushPath,
    InkGrid,
    LentilParticles,
    SpongeConfig,
    SpongePath,
    SweepResult,
    TableWorld,
    WipeReport,
    sweep,
)
from tableclean.sim.ground_truth_metrics import (
    GroundTruthMetrics,
    LentilMetrics,
    MarkerMetrics,
    SweepMetrics,
    m1_percent,
    m2_distance,
    sweep_metrics,
    world_metrics,
)
from tableclean.sim.kinematic_errors import KinematicErrors, TrueKinematics
from tableclean.sim.planar_renderer import PlanarRenderer, RenderSettings
from tableclean.sim.scene import (
    SCHEMA_VERSION,
    Distractor,
    LentilSet,
    Lighting,
    MarkerStroke,
    RobotErrors,
    SweepScene,
    TableScene,
    load_scene,
    save_scene,
    scene_from_json,
    scene_to_json,
)
from tableclean.sim.scene_generators import random_lentil_scene, random_marker_scene, random_sweep_scene
from tableclean.sim.table_texture import TableTexture

__all__ = [
    "SCHEMA_VERSION",
    "BrushConfig",
    "BrushPath",
    "CalibrationWorld",
    "Distractor",
    "GroundTruthMetrics",
    "InkGrid",
    "KinematicErrors",
    "LentilMetrics",
    "LentilParticles",
    "LentilSet",
    "Lighting",
    "MarkerMeasurement",
    "MarkerMetrics",
    "MarkerStroke",
    "PlanarRenderer",
    "RenderSettings",
    "RobotErrors",
    "SpongeConfig",
    "SpongePath",
    "SweepMetrics",
    "SweepResult",
    "SweepScene",
    "TableScene",
    "TableTexture",
    "TableWorld",
    "TrueKinematics",
    "WipeReport",
    "load_scene",
    "m1_percent",
    "m2_distance",
    "random_lentil_scene",
    "random_marker_scene",
    "random_sweep_scene",
    "save_scene",
    "scene_from_json",
    "scene_to_json",
    "sweep",
    "sweep_metrics",
    "world_metrics",
]
