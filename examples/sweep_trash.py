"""Sweep the trash into the dustpan with the KUKA and the shipped Deep-DMP planner (paper 2).

You will see one sweep as planned from the 200 x 200 camera image (where the soft-argmax
found the object, success and the final distance to the pan), then the same scene with
the dustpan moved (the DMP goal follows) and with the motion slowed down and sped up
(temporal scaling tau), each with its outcome. With ``--plot FILE.png`` it saves the
camera image with the planned (blue) and executed (green) brush paths of the first sweep.

    python examples/sweep_trash.py
    python examples/sweep_trash.py --quick --plot sweep.png
"""

from __future__ import annotations

import argparse

import numpy as np

from tableclean.sweep_pipeline import (
    SweepConfig,
    SweepOutcome,
    SweepPipeline,
    load_ddmp_planner,
    random_sweep_start,
    sweep_overlay,
)
from tableclean.vision import save_png


def report(label: str, outcome: SweepOutcome) -> None:
    verdict = "in the dustpan" if outcome.success else "missed"
    print(
        f"{label:>22}: object seen at {np.round(outcome.object_px, 1).tolist()} px, {verdict}, "
        f"{100 * outcome.final_distance:.1f} cm from the pan centre, {outcome.duration:.1f} s motion"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="the plain sweep and one moved goal")
    parser.add_argument("--seed", type=int, default=2, help="scene seed (training region)")
    parser.add_argument("--plot", help="save the first sweep's paths over the camera image")
    args = parser.parse_args()

    planner = load_ddmp_planner(None)
    scene = random_sweep_start(args.seed)
    print(
        f"{scene.trash.shape} at {np.round(scene.trash.position, 3).tolist()} m, "
        f"dustpan at {scene.dustpan.position}"
    )
    first = SweepPipeline(scene, planner).run()
    report("as trained", first)
    pan = np.asarray(scene.dustpan.position)
    variants: list[tuple[str, SweepConfig]] = [
        ("dustpan moved 6 cm", SweepConfig(goal=(pan[0] + 0.06, pan[1])))
    ]
    if not args.quick:
        variants += [("tau x2 (slower)", SweepConfig(tau=2.0)), ("tau x0.5 (faster)", SweepConfig(tau=0.5))]
    for label, config in variants:
        report(label, SweepPipeline(scene, planner, config).run())
    if args.plot:
        print(f"wrote {save_png(args.plot, sweep_overlay(first))}")


if __name__ == "__main__":
    main()
