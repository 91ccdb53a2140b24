"""Control speed on the iCub right arm (torso free), tracking one 200-point wipe; prints JSON.

- ``ik_tick_us``: median wall time of one sample of the placo tracker (all its
  QP steps, up to 8, until the tool is within 0.1 mm and 2 mrad of the target),
  its table clearance rows included (finding that no idle-arm frame needs one, as on
  this wipe, took 22 us of a 103 us sample on 2026-12-22; pink has no such rows).
- ``pink_tick_us``: the same sample with pink 4.4 and DAQP on the same task
  (tool position, palm-down orientation re-aimed every step, weak posture),
  iterated to the same tolerance with the same bound on steps, with pink's
  configuration and velocity limits. ``ik_speedup_vs_pink`` is their ratio.
- ``force_qp_tick_us``: median time of one tick of the torque-level QP with
  contact-force variables (OSQP, one workspace), in closed loop on the contact
  simulation.
- ``track_200_ms``: the whole ``TrajectoryTracker.track`` call for the wipe,
  approach included, ending at the wipe's last sample (``stop=False``, the control
  issue's target); ``track_200_stop_home_ms``: the same with the lift off the table, the
  braking to rest and the motion home (``q_end``), as the closed loops track;
  ``ipopt_200_ms``: the offline casadi/IPOPT solve of the same 200 samples, for
  reference.

    python benchmarks/bench_control.py
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np
import pink
import pinocchio as pin
from pink.limits import ConfigurationLimit, VelocityLimit
from pink.tasks import FrameTask, PostureTask

from tableclean.control import TOOL_DOWN, TrajectoryTracker, circle_wipe, simulate_wipe, tilt_target
from tableclean.control.offline_ik import solve_offline_ik
from tableclean.robots import ICubArmModel

sys.path.insert(0, str(Path(__file__).parents[1] / "tests"))
from wipe_paths import zigzag  # the seeded wipe of the control tests

HEIGHT = -0.10
DURATION = 10.0


def pink_ticks(robot: ICubArmModel, q_start: np.ndarray, targets: np.ndarray, dt: float) -> np.ndarray:
    """Per-sample wall time [s] of pink + DAQP tracking the same targets."""
    configuration = pink.Configuration(robot.model, robot.data, q_start.copy())
    tool = FrameTask(robot.tool_frame, position_cost=1.0, orientation_cost=1.0)
    posture = PostureTask(cost=1e-3)
    posture.set_target(q_start)
    limits = [ConfigurationLimit(robot.model), VelocityLimit(robot.model)]
    ticks = np.empty(len(targets))
    for k, target in enumerate(targets):
        start = time.perf_counter()
        for _ in range(8):
            T = configuration.get_transform_frame_to_world(robot.tool_frame)
            tool.set_target(pin.SE3(tilt_target(T.rotation, TOOL_DOWN), target))
            velocity = pink.solve_ik(configuration, [tool, posture], dt, solver="daqp", limits=limits)
            configuration.integrate_inplace(velocity, dt)
            T = configuration.get_transform_frame_to_world(robot.tool_frame)
            if np.linalg.norm(T.translation - target) < 1e-4 and -T.rotation[2, 2] > np.cos(2e-3):
                break
        ticks[k] = time.perf_counter() - start
    return ticks


def force_qp_tick_us(robot: ICubArmModel) -> float:
    """Median wall time [us] of one force-QP tick (matrices included) in a 2 s closed-loop wipe."""
    wipe = circle_wipe(center=(-0.38, 0.15), radius=0.04, height=HEIGHT, duration=2.0, turns=1.0)
    report = simulate_wipe(robot, wipe)
    return float(np.median(report.qp_time[report.first_contact_tick or 0 :])) * 1e6


def main() -> None:
    robot = ICubArmModel("right")
    tracker = TrajectoryTracker(robot)
    path = zigzag(robot)
    tracker.track(path, HEIGHT, duration=DURATION)  # warm up
    runs, runs_stop = [], []
    for _ in range(5):
        t0 = time.perf_counter()
        result = tracker.track(path, HEIGHT, duration=DURATION, stop=False)  # approach, descent, wipe
        runs.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        tracker.track(path, HEIGHT, duration=DURATION, q_end=robot.neutral())  # + lift, rest, home
        runs_stop.append(time.perf_counter() - t0)
    wipe = result.wipe
    ik_tick = float(np.median(result.tick_seconds[wipe]))
    pink_tick = float(
        np.median(pink_ticks(robot, result.q[wipe][0], result.target_positions[wipe], result.dt))
    )
    offline = solve_offline_ik(
        robot, result.target_positions[wipe], result.q[wipe][0], result.dt, table_height=HEIGHT
    )
    force_tick = force_qp_tick_us(robot)
    print(
        json.dumps(
            {
                "ik_tick_us": round(ik_tick * 1e6, 1),
                "pink_tick_us": round(pink_tick * 1e6, 1),
                "ik_speedup_vs_pink": round(pink_tick / ik_tick, 2),
                "force_qp_tick_us": round(force_tick, 1),
                "track_200_ms": round(float(np.median(runs)) * 1e3, 2),
                "track_200_stop_home_ms": round(float(np.median(runs_stop)) * 1e3, 2),
                "ipopt_200_ms": round(offline.solve_seconds * 1e3, 1),
                "ipopt_status": offline.status,
                "ipopt_passes_safety_check": offline.safety is not None,
                "tracking_error_median_mm": round(float(np.median(result.position_errors[wipe])) * 1e3, 4),
                "tracking_error_max_mm": round(float(result.position_errors[wipe].max()) * 1e3, 4),
                "ipopt_vs_qp_path_gap_max_mm": round(
                    float(np.linalg.norm(offline.tool_positions - result.tool_positions[wipe], axis=1).max())
                    * 1e3,
                    4,
                ),
            }
        )
    )


if __name__ == "__main__":
    main()
