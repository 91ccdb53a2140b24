"""Calibrate the iCub's virtual bird's-eye camera with ArUco markers (paper 1 eqs. 1-4).

You will see, for each table height, the marker error in the virtual image
with H alone (the kinematic and camera errors of the simulated robot shift the
markers by several pixels) and after the G correction (under a pixel), first
at the calibration posture and then over other torso postures with the same G.
With ``--plot FILE.png`` it saves the before/after figure of the first height.

    python examples/calibrate_table.py --quick --plot calibration.png
"""

from __future__ import annotations

import argparse

import numpy as np

from tableclean.robots import ICubArmModel
from tableclean.sim import CalibrationWorld, KinematicErrors
from tableclean.vision import (
    MarkerView,
    VirtualCamera,
    calibrate_table,
    calibration_figure,
    marker_errors,
    save_png,
)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="one height, three check postures")
    parser.add_argument("--arm", choices=("right", "left"), default="left", help="iCub arm (default left)")
    parser.add_argument("--plot", help="save the before/after figure of the first height to this PNG")
    args = parser.parse_args()
    heights, checks = ((-0.10,), 3) if args.quick else ((-0.05, -0.10, -0.15), 10)

    robot = ICubArmModel(args.arm)
    errors = KinematicErrors.default_for(args.arm)
    offsets = ", ".join(f"{k} {np.rad2deg(v):+.1f} deg" for k, v in errors.joint_offsets.items())
    print(
        f"{robot.name}; simulated errors: {offsets}, fx {errors.fx_error:+.0%}, cy {errors.cy_error:+.0f} px"
    )
    for k, height in enumerate(heights):
        world = CalibrationWorld(robot, height, errors=errors, seed=k)
        measured = world.measure_markers()  # the hand touches each marker; the model's FK reports it
        positions = dict(zip(measured.ids, measured.positions, strict=True))
        q = robot.neutral()
        view = MarkerView(q, world.capture(q))  # rendered with the true pose and lens
        virtual = VirtualCamera(robot, world.model_camera, height)  # H from the model
        calibration = calibrate_table(virtual, [view], positions)
        print(
            f"h_t = {height:+.2f} m: marker error: {calibration.mean_error_before:.1f} px -> "
            f"{calibration.mean_error_after:.1f} px at the calibration posture"
        )
        others = [MarkerView(p, world.capture(p)) for p in world.postures(checks, seed=k + 1)]
        before, after = marker_errors(calibration.virtual_camera(robot), others, positions)
        print(
            f"           {checks} other postures, same G, fresh H: {before.mean():.1f} px -> "
            f"{after.mean():.1f} px (worst marker {after.max():.1f} px)"
        )
        if args.plot and k == 0:
            save_png(args.plot, calibration_figure(calibration, virtual, view.image))
            print(f"saved {args.plot}")


if __name__ == "__main__":
    main()
