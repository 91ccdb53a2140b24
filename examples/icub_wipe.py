"""Track a zig-zag wipe with the iCub sponge, then run it in the 1 kHz contact simulation.

You will see the kinematic tracker's statistics (tool path error, sponge tilt,
spring-model force, time per tick), then the torque-level force QP in closed
loop on the compliant table: the measured normal force range and the share of
ticks in the 2-10 N band, the tracking error and the limit violations. With
``--plot FILE.png`` it saves the force and error over time.

    python examples/icub_wipe.py --quick --arm left
"""

from __future__ import annotations

import argparse

import numpy as np

from tableclean.control import TrajectoryTracker, resample_tool_path, simulate_wipe
from tableclean.robots import ICubArmModel


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--arm", choices=["right", "left"], default="right")
    parser.add_argument("--height", type=float, default=-0.10, help="table height h_t [m]")
    parser.add_argument("--quick", action="store_true", help="one 3 s stroke instead of the 10 s zig-zag")
    parser.add_argument("--plot", help="save force and error over time to this PNG")
    args = parser.parse_args()
    # the same speed in both modes: quick wipes the first 30 % of the zig-zag
    duration, span = (3.0, 0.3) if args.quick else (10.0, 1.0)

    robot = ICubArmModel(args.arm)
    side = 1.0 if args.arm == "right" else -1.0
    s = np.linspace(0.0, span, 200)
    path = np.column_stack([-0.40 + 0.12 * s, side * (0.14 + 0.05 * np.sin(6 * np.pi * s))])
    tracked = TrajectoryTracker(robot).track(path, args.height, duration=duration)
    w = tracked.wipe
    print(
        f"kinematic tracker, iCub {args.arm} arm, h_t = {args.height} m, {len(path)} samples in {duration} s:"
    )
    print(
        f"  tool path error median {np.median(tracked.position_errors[w]) * 1e3:.3f} mm, "
        f"max {tracked.position_errors[w].max() * 1e3:.3f} mm; "
        f"sponge tilt max {tracked.axis_errors[w].max():.4f} rad"
    )
    print(
        f"  spring-model force {tracked.normal_forces[w].min():.2f}-{tracked.normal_forces[w].max():.2f} N; "
        f"median {np.median(tracked.tick_seconds[w]) * 1e6:.0f} us per tick; "
        f"peak joint speed {tracked.safety.peak_velocity_ratio:.2f} x limit"
    )

    reference = resample_tool_path(
        tracked.target_positions[w] * [1.0, 1.0, 0.0] + [0.0, 0.0, args.height], tracked.dt
    )
    report = simulate_wipe(robot, reference)
    print("torque QP in the contact simulation at 1 kHz:")
    print("  " + report.summary().replace("\n", "\n  "))

    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        t = np.arange(len(report.normal_force)) * reference.dt
        fig, (ax_f, ax_e) = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
        ax_f.plot(t, report.normal_force, lw=0.8)
        ax_f.axhspan(2.0, 10.0, color="g", alpha=0.1, label="2-10 N band")
        ax_f.set_ylabel("normal force [N]")
        ax_f.legend()
        ax_e.plot(t, report.tracking_error * 1e3, lw=0.8)
        ax_e.set_ylabel("tracking error [mm]")
        ax_e.set_xlabel("time [s]")
        fig.suptitle(f"iCub {args.arm} arm wipe in the contact simulation")
        fig.savefig(args.plot, dpi=120, bbox_inches="tight")
        print(f"saved {args.plot}")


if __name__ == "__main__":
    main()
