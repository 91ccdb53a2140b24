"""Control: placo task-space IK at table height, force-bounded, with safety checks."""

from tableclean.control.command_safety import SafetyReport, check_joint_trajectory
from tableclean.control.tool_placement import (
    TOOL_DOWN,
    PlacementConfig,
    PlacementResult,
    ToolPlacer,
    place_tool,
    tilt_target,
)
from tableclean.control.trajectory_tracker import (
    ClipReport,
    SpongeContact,
    TrackedTrajectory,
    TrackerConfig,
    TrajectoryTracker,
    yaw_rotation,
)

__all__ = [
    "TOOL_DOWN",
    "ClipReport",
    "PlacementConfig",
    "PlacementResult",
    "SafetyReport",
    "SpongeContact",
    "ToolPlacer",
    "TrackedTrajectory",
    "TrackerConfig",
    "TrajectoryTracker",
    "check_joint_trajectory",
    "place_tool",
    "tilt_target",
    "yaw_rotation",
]
