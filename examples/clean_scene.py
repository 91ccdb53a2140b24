"""Clean an iCub table scene with the shipped GMM planner, repetition after repetition (paper 1).

You will see the scene saved as JSON (in ``--out``, default ``out/clean_scene``), the G
calibration of the left arm (marker error before and after), then one line per repetition:
the marker area left (m1) by segmentation and by the simulator's ground truth, the
contact-force range and the time. The right-arm planner cleans with the LEFT arm through the
sagittal mirror, as paper 1 tested it. With ``--plot FILE.png`` it saves the last
repetition's figure: the virtual view, the planned path (blue) and the executed one (green),
and the scores before and after it.

    python examples/clean_scene.py --task lentils --reps 5
    python examples/clean_scene.py --quick --plot out/clean_scene/last.png
"""

from __future__ import annotations

import argparse
from pathlib import Path

from tableclean.cleaning_pipeline import (
    CleanConfig,
    CleaningPipeline,
    load_gmm_planner,
    load_table_scene,
    plot_repetition,
    random_table_scene,
)
from tableclean.sim import save_scene


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="2 repetitions")
    parser.add_argument("--task", choices=("marker", "lentils"), default="marker")
    parser.add_argument("--arm", choices=("right", "left"), default="left")
    parser.add_argument("--height", type=float, default=-0.10, help="table height h_t [m]")
    parser.add_argument("--reps", type=int, default=5, help="repetitions (paper 1: 5)")
    parser.add_argument("--seed", type=int, default=4, help="scene seed")
    parser.add_argument("--plot", help="save the last repetition's figure (PNG)")
    parser.add_argument("--out", default="out/clean_scene", help="folder of the scene JSON")
    args = parser.parse_args()

    scene_file = Path(args.out) / f"{args.task}_{args.arm}_scene.json"
    scene_file.parent.mkdir(parents=True, exist_ok=True)
    save_scene(random_table_scene(args.seed, args.task, args.arm, args.height), scene_file)
    scene = load_table_scene(scene_file)  # what `tableclean clean --scene` reads
    print(f"scene written to {scene_file}: {args.task}, {args.arm} arm, h_t = {args.height:g} m")

    reps = 2 if args.quick else args.reps
    pipeline = CleaningPipeline(scene, load_gmm_planner(None), config=CleanConfig(repetitions=reps))
    cal = pipeline.calibration
    print(
        f"G for the {scene.arm} arm: marker error {cal.mean_error_before:.1f} px -> "
        f"{cal.mean_error_after:.1f} px"
    )
    run = pipeline.run()
    for rep in run.repetitions:
        if run.task == "marker":
            score = f"m1 {rep.m1_segmented:5.1f} % segmented, {rep.m1_true:5.1f} % true"
        else:
            score = f"m2 {rep.m2_segmented:.3f} m segmented, {rep.m2_true:.3f} m true"
        print(
            f"repetition {rep.number}: {score}, force {rep.force_min:.1f}-{rep.force_max:.1f} N, "
            f"{rep.seconds:.2f} s"
        )
    if args.plot:
        print(f"wrote {plot_repetition(run, len(run.repetitions) - 1, Path(args.plot))}")


if __name__ == "__main__":
    main()
