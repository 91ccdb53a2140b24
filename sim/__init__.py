"""The simulated world: scenes, the planar renderer into a camera (true
kinematics and lens), scene rendering for the iCub and the KUKA's external
camera, the robot's simulated kinematic errors, the marked-table world of
``tableclean calibrate``, the scripted teachers, the cleaning physics and the
metrics of paper 1 (eqs. 8-9), from the ground truth and from segmentation.

The data-set makers behind ``tableclean generate`` are in
``tableclean.sim.wipe_demos`` and ``tableclean.sim.sweep_demos``.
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
from tableclean.sim.scene_rendering import SceneRenderer, SceneRenderSettings
from tableclean.sim.segmentation_metrics import MetricsComparison, SegmentedMetrics, report_metrics
from tableclean.sim.sweep_rendering import (
    SweepFrame,
    SweepRenderConfig,
    render_sweep_frame,
    render_sweep_image,
)
from tableclean.sim.sweep_teacher import SweepTeacher, SweepTeacherConfig, default_teacher
from tableclean.sim.table_texture import TableTexture
from tableclean.sim.wipe_teacher import TeacherConfig, demonstrate, lentil_drag, marker_wipe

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
    "MetricsComparison",
    "PlanarRenderer",
    "RenderSettings",
    "RobotErrors",
    "SceneRenderSettings",
    "SceneRenderer",
    "SegmentedMetrics",
    "SpongeConfig",
    "SpongePath",
    "SweepFrame",
    "SweepMetrics",
    "SweepRenderConfig",
    "SweepResult",
    "SweepScene",
    "SweepTeacher",
    "SweepTeacherConfig",
    "TableScene",
    "TableTexture",
    "TableWorld",
    "TeacherConfig",
    "TrueKinematics",
    "WipeReport",
    "default_teacher",
    "demonstrate",
    "lentil_drag",
    "load_scene",
    "m1_percent",
    "m2_distance",
    "marker_wipe",
    "random_lentil_scene",
    "random_marker_scene",
    "random_sweep_scene",
    "render_sweep_frame",
    "render_sweep_image",
    "report_metrics",
    "save_scene",
    "scene_from_json",
    "scene_to_json",
    "sweep",
    "sweep_metrics",
    "world_metrics",
]
