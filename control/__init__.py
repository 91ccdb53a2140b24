"""Control: placo task-space IK at table height, force-bounded, with safety checks."""

from tableclean.control.command_safety import SafetyReport, check_joint_trajectory, check_table_clearance
from tableclean.control.contact_simulation import (
    ClosedLoopReport,
    ContactSimulation,
    SimulationState,
    TableContact,
    ToolTrajectory,
    circle_wipe,
    resample_tool_path,
    run_closed_loop,
    simulate_wipe,
    zigzag_wipe,
)
from tableclean.control.offline_ik import OfflineIkConfig, OfflineIkResult, solve_offline_ik
from tableclean.control.path_timing import PathSpeedLimits, TimedPath, resample_path, time_path
from tableclean.control.tool_placement import (
    TOOL_DOWN,
    PlacementConfig,
    PlacementResult,
    ToolPlacer,
    place_tool,
    tilt_target,
    yaw_rotation,
)
from tableclean.control.torque_qp_controller import (
    ToolTarget,
    TorqueCommand,
    TorqueQPConfig,
    TorqueQPController,
)
from tableclean.control.trajectory_tracker import (
    ClipReport,
    SpongeContact,
    TrackedTrajectory,
    TrackerConfig,
    TrajectoryTracker,
)

__all__ = [
    "TOOL_DOWN",
    "ClipReport",
    "ClosedLoopReport",
    "ContactSimulation",
    "OfflineIkConfig",
    "OfflineIkResult",
    "PathSpeedLimits",
    "PlacementConfig",
    "PlacementResult",
    "SafetyReport",
    "SimulationState",
    "SpongeContact",
    "TableContact",
    "TimedPath",
    "ToolPlacer",
    "ToolTarget",
    "ToolTrajectory",
    "TorqueCommand",
    "TorqueQPConfig",
    "TorqueQPController",
    "TrackedTrajectory",
    "TrackerConfig",
    "TrajectoryTracker",
    "check_joint_trajectory",
    "check_table_clearance",
    "circle_wipe",
    "place_tool",
    "resample_path",
    "resample_tool_path",
    "run_closed_loop",
    "simulate_wipe",
    "solve_offline_ik",
    "tilt_target",
    "time_path",
    "yaw_rotation",
    "zigzag_wipe",
]
