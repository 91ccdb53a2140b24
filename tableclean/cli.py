"""The ``tableclean`` command line.

Commands:
    demo: load both robots and place each tool on its table (the main job until
        the end-to-end pipeline lands).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence

import numpy as np

from tableclean.control import ToolPlacer
from tableclean.errors import TableCleanError
from tableclean.robots import ARMS, RobotModel, load_robot


def _place_on_table(robot: RobotModel, height: float | None) -> dict[str, object]:
    ws = robot.workspace
    z = ws.heights[0] if height is None else height
    target = np.array([np.mean(ws.reach_x), np.mean(ws.reach_y), z])
    result = ToolPlacer(robot).place(target, require_convergence=True)
    return {
        "robot": robot.name,
        "free_joints": list(robot.joint_names),
        "tool_frame": robot.tool_frame,
        "target_m": target.round(4).tolist(),
        "tool_position_m": result.tool_pose[:3, 3].round(4).tolist(),
        "tool_z_axis": result.tool_pose[:3, 2].round(4).tolist(),
        "position_error_mm": round(result.position_error * 1e3, 3),
        "orientation_error_rad": round(result.orientation_error, 5),
        "qp_steps": result.iterations,
        "q_deg": np.rad2deg(result.q).round(2).tolist(),
    }


def _demo(args: argparse.Namespace) -> int:
    reports = [_place_on_table(load_robot("icub", arm), args.height) for arm in args.arms]
    reports.append(_place_on_table(load_robot("kuka"), None))
    if args.json:
        print(json.dumps(reports, indent=2))
        return 0
    for r in reports:
        print(f"{r['robot']}: {len(r['free_joints'])} free joints ({', '.join(r['free_joints'])})")  # type: ignore[arg-type]
        print(
            f"  {r['tool_frame']} placed on the table at {r['tool_position_m']} m "
            f"(target {r['target_m']}), tool z {r['tool_z_axis']}"
        )
        print(
            f"  error {r['position_error_mm']} mm, {r['orientation_error_rad']} rad "
            f"after {r['qp_steps']} placo QP steps; q = {r['q_deg']} deg"
        )
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``tableclean``."""
    parser = argparse.ArgumentParser(prog="tableclean", description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest="command", required=True)
    demo = commands.add_parser("demo", help="load both robots and place each tool on its table")
    demo.add_argument("--arms", nargs="+", choices=ARMS, default=list(ARMS), help="iCub arms to place")
    demo.add_argument("--height", type=float, default=-0.10, help="iCub table height h_t [m] (default -0.10)")
    demo.add_argument("--json", action="store_true", help="print machine-readable JSON")
    demo.set_defaults(run=_demo)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status."""
    args = build_parser().parse_args(argv)
    try:
        return int(args.run(args))
    except TableCleanError as exc:
        print(f"tableclean {args.command}: error: {exc}", file=sys.stderr)
        return 2
