"""Replay the iCub's closed-loop cleaning (paper 1) and the KUKA's sweep (paper 2) in Meshcat.

You will see one line per cleaning repetition and the sweep's outcome, then the names of two
self-contained HTML replays (open them in any browser, no server needed): the light grey iCub
with its cleaning arm in orange and a yellow sponge wipes the lentils or marker ink on the
table repetition after repetition, the table's texture showing the dirt left after each one;
the orange KUKA sweeps the red trash into the dustpan. Each step's planned path is blue and its
executed path green, as in the papers' figures. With ``--live`` the scenes are also served on
http://127.0.0.1:7000/static/ (or the next free port) while they are built, and the script
waits for Enter on a terminal. ``--quick`` runs one repetition and writes the HTML only.

    python examples/view_replay.py --quick
    python examples/view_replay.py --task marker --reps 3 --live
"""

from __future__ import annotations

import argparse
from pathlib import Path

from tableclean.cleaning_pipeline import (
    CleanConfig,
    CleaningPipeline,
    Repetition,
    load_gmm_planner,
    random_table_scene,
)
from tableclean.sweep_pipeline import SweepPipeline, load_ddmp_planner, random_sweep_start
from tableclean.viewer import Replay, replay_cleaning, replay_sweep


def report(replay: Replay) -> None:
    if replay.html is not None:
        size = replay.html.stat().st_size / 1e6
        print(f"  wrote {replay.html} ({size:.1f} MB, {replay.viewer.duration:.1f} s of animation)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", choices=["lentils", "marker"], default="lentils", help="the iCub's dirt")
    parser.add_argument("--reps", type=int, default=3, help="cleaning repetitions (default 3)")
    parser.add_argument("--seed", type=int, default=0, help="seed of both scenes")
    parser.add_argument("--out", default=".", help="folder for clean_replay.html and sweep_replay.html")
    parser.add_argument("--live", action="store_true", help="also serve the live viewer on 127.0.0.1")
    parser.add_argument("--quick", action="store_true", help="one repetition, HTML only")
    args = parser.parse_args()
    reps, live = (1, False) if args.quick else (args.reps, args.live)
    out = Path(args.out)

    scene = random_table_scene(args.seed, args.task)
    cleaning = CleaningPipeline(scene, load_gmm_planner(None), None, CleanConfig(repetitions=reps))
    print(f"iCub, {args.task} scene (seed {args.seed}), {reps} repetition(s):")

    def show(rep: Repetition) -> None:
        metric = f"{rep.m1_true:.1f} % ink left" if args.task == "marker" else f"m2 {rep.m2_true:.3f} m"
        print(f"  repetition {rep.number}: {metric}, {len(rep.executed)} sponge samples", flush=True)

    _, clean = replay_cleaning(cleaning, html=out / "clean_replay.html", live=live, on_repetition=show)
    report(clean)

    outcome = SweepPipeline(random_sweep_start(args.seed), load_ddmp_planner(None)).run()
    swept = replay_sweep(outcome, html=out / "sweep_replay.html", live=live, port=7100)
    verdict = "in the dustpan" if outcome.success else "missed the dustpan"
    print(f"KUKA sweep (seed {args.seed}): the trash is {verdict}, {100 * outcome.final_distance:.1f} cm off")
    report(swept)
    try:
        for replay in (clean, swept):
            if replay.url is not None:
                print(f"live viewer at {replay.url}", flush=True)
        clean.viewer.hold()  # until Enter on a terminal; at once when headless
    finally:
        clean.viewer.close()
        swept.viewer.close()


if __name__ == "__main__":
    main()
