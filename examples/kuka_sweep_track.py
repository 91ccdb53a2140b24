"""Track a sweeping stroke with the KUKA LWR4+ brush, then run it in the contact simulation.

You will see the kinematic tracker follow a sweep with a turning brush (x, y
and yaw, as the Deep-DMP planner outputs it): path and yaw errors and time per
tick. Then the torque-level force QP pushes the brush along the same path on
the compliant table at 1 kHz: the measured force range, the share of ticks in
the 2-10 N band, the tracking error and the limit violations.

    python examples/kuka_sweep_track.py --quick
"""

from __future__ import annotations

import argparse

import numpy as np

from tableclean.control import TrajectoryTracker, resample_tool_path, simulate_wipe
from tableclean.robots import KukaLwrModel


def sweep_stroke(n: int, span: float) -> np.ndarray:
    """An arc from the far right of the table toward a dustpan at the near left, (n, 3) [m, m, rad].

    The brush x axis turns with the stroke's direction (yaw = heading).
    """
    s = np.linspace(0.0, span, n)
    x = 0.65 - 0.20 * s
    y = -0.20 + 0.35 * s - 0.10 * np.sin(np.pi * s)
    heading = np.arctan2(np.gradient(y), np.gradient(x))
    return np.column_stack([x, y, heading])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="the first third of the stroke, 2 s")
    args = parser.parse_args()
    duration, span = (2.0, 0.33) if args.quick else (6.0, 1.0)

    robot = KukaLwrModel()
    path = sweep_stroke(200, span)
    tracked = TrajectoryTracker(robot).track(path, 0.0, duration=duration)
    w = tracked.wipe
    print(f"kinematic tracker, KUKA brush, {len(path)} samples in {duration} s:")
    print(
        f"  path error median {np.median(tracked.position_errors[w]) * 1e3:.3f} mm, "
        f"max {tracked.position_errors[w].max() * 1e3:.3f} mm; "
        f"yaw error max {tracked.yaw_errors[w].max():.4f} rad"
    )
    print(
        f"  spring-model force {tracked.normal_forces[w].min():.2f}-{tracked.normal_forces[w].max():.2f} N; "
        f"median {np.median(tracked.tick_seconds[w]) * 1e6:.0f} us per tick"
    )

    reference = resample_tool_path(tracked.target_positions[w] * [1.0, 1.0, 0.0], tracked.dt)
    report = simulate_wipe(robot, reference)
    print("torque QP in the contact simulation at 1 kHz:")
    print("  " + report.summary().replace("\n", "\n  "))


if __name__ == "__main__":
    main()
