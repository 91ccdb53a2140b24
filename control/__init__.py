"""Control: placo task-space IK at table height (more in the control issue)."""

from tableclean.control.tool_placement import (
    TOOL_DOWN,
    PlacementConfig,
    PlacementResult,
    ToolPlacer,
    place_tool,
    tilt_target,
)

__all__ = [
    "TOOL_DOWN",
    "PlacementConfig",
    "PlacementResult",
    "ToolPlacer",
    "place_tool",
    "tilt_target",
]
