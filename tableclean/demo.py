"""``tableclean demo``, the README's main job: both papers' tasks with the shipped planners.

1. Load both robots and place each tool on its table (a palm-down placo solve per arm).
2. Paper 1 on the iCub's LEFT arm with the right-arm GMM planner (models/gmm_hypotheses.pt):
   a marker scene and a lentil scene, 5 repetitions each, G calibrated first.
3. Paper 2 on the KUKA: one sweep with the Deep-DMP planner (models/ddmp.pt).

It prints a short results table and writes into ``--out`` (default ``out/demo``):
``report.md`` (the table and the figures), per task the virtual image of every
repetition with the planned (blue) and executed (green) paths and the metric's curve,
the sweep's figures, the scenes as JSON (``tableclean clean --scene`` replays them) and
``replay.html``, a self-contained Meshcat replay that opens in a browser with no server.
The default scenes are fixed seeds, so every run shows the same.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path
from typing import Any, NamedTuple

from tableclean.cleaning_pipeline import (
    CleanConfig,
    CleaningPipeline,
    CleaningRun,
    load_gmm_planner,
    random_table_scene,
    write_outputs,
)
from tableclean.sim.scene import save_scene
from tableclean.sweep_pipeline import (
    SweepOutcome,
    SweepPipeline,
    load_ddmp_planner,
    random_sweep_start,
    write_sweep_outputs,
)
from tableclean.vision.atomic_files import write_text_atomic

#: The demo's scenes: (task, seed) of the iCub table scenes and the sweep's seed.
DEMO_TABLE_SCENES = (("marker", 1), ("lentils", 1))
DEMO_SWEEP_SEED = 1
#: The arm of the demo's cleaning (paper 1 tested the left arm) and its table height [m].
DEMO_ARM = "left"
DEMO_TABLE_HEIGHT = -0.10


class DemoResults(NamedTuple):
    """What the demo ran.

    Attributes:
        cleaning: the closed-loop runs, marker then lentils.
        sweep: the sweep's outcome.
        seconds: wall time of the cleaning and the sweep [s].
    """

    cleaning: tuple[CleaningRun, ...]
    sweep: SweepOutcome
    seconds: float


def run_demo_tasks(
    reps: int = 5, seed_offset: int = 0, progress: bool = True, table_height: float = DEMO_TABLE_HEIGHT
) -> DemoResults:
    """Run the demo's two cleaning scenes and its sweep with the shipped planners.

    Args:
        reps: repetitions per cleaning scene.
        seed_offset: added to the default scenes' seeds (another set of scenes).
        progress: print a line per repetition.
        table_height: the iCub's table height h_t [m].
    """
    start = time.perf_counter()
    planner = load_gmm_planner(None)
    runs = []
    for task, seed in DEMO_TABLE_SCENES:
        scene = random_table_scene(seed + seed_offset, task, DEMO_ARM, table_height)
        pipeline = CleaningPipeline(scene, planner, config=CleanConfig(repetitions=reps))
        if progress:
            print(
                f"paper 1, {task}: {DEMO_ARM} arm, h_t = {table_height:g} m, {reps} repetitions",
                flush=True,
            )
        runs.append(pipeline.run(on_repetition=_printer(task) if progress else None))
    sweep_scene = random_sweep_start(DEMO_SWEEP_SEED + seed_offset)
    outcome = SweepPipeline(sweep_scene, load_ddmp_planner(None)).run()
    return DemoResults(tuple(runs), outcome, time.perf_counter() - start)


def _printer(task: str) -> Any:
    def show(rep: Any) -> None:
        value = f"m1 {rep.m1_true:5.1f} %" if task == "marker" else f"m2 {rep.m2_true:.3f} m"
        print(f"  rep {rep.number}: {value} (true), {rep.seconds:.2f} s", flush=True)

    return show


def _score(run: CleaningRun) -> tuple[str, str, str]:
    """(metric, before, after) of a cleaning run: the ground truth, the segmentation's in brackets."""
    last = run.repetitions[-1]
    if run.task == "marker":
        return (
            "m1 marker area left, truth ink-weighted (segmented)",
            "100 % (100 %)",
            f"{last.m1_true:.1f} % ({last.m1_segmented:.1f} %)",
        )
    return (
        "m2 lentils to corner o, truth (segmented)",
        f"{run.initial_m2_true:.3f} m ({run.initial_m2_segmented:.3f} m)",
        f"{last.m2_true:.3f} m ({last.m2_segmented:.3f} m)",
    )


def results_table(results: DemoResults) -> str:
    """The demo's short markdown table."""
    lines = ["| task | robot | metric | before | after | notes |", "|---|---|---|---|---|---|"]
    for run in results.cleaning:
        metric, before, after = _score(run)
        reps = run.repetitions
        low = min((r.force_min for r in reps if math.isfinite(r.force_min)), default=math.nan)
        high = max((r.force_max for r in reps if math.isfinite(r.force_max)), default=math.nan)
        mean_s = sum(r.seconds for r in reps) / len(reps)
        lines.append(
            f"| {run.task} | iCub {run.scene.arm} arm | {metric} | {before} | {after} | "
            f"{len(reps)} reps, force {low:.1f}-{high:.1f} N, {mean_s:.2f} s per rep |"
        )
    s = results.sweep
    verdict = "in the dustpan" if s.success else "missed"
    lines.append(
        f"| sweep | KUKA LWR4+ | trash to dustpan centre | "
        f"{math.dist(s.scene.trash.position, s.dustpan):.3f} m | {s.final_distance:.3f} m | {verdict}, "
        f"tau x{s.tau:g}, {s.seconds:.2f} s |"
    )
    return "\n".join(lines)


def write_demo_outputs(
    results: DemoResults, out: str | Path, placements: list[dict[str, object]]
) -> list[Path]:
    """Write report.md, the figures, the scenes and replay.html into ``out``; returns the files."""
    from tableclean.viewer import write_demo_replay

    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    figures: dict[str, list[Path]] = {}
    for run in results.cleaning:
        sub = folder / run.task
        figures[run.task] = write_outputs(run, sub)
        save_scene(run.scene, sub / "scene.json")
        written += [*figures[run.task], sub / "scene.json"]
    figures["sweep"] = write_sweep_outputs(results.sweep, folder / "sweep")
    save_scene(results.sweep.scene, folder / "sweep" / "scene.json")
    written += [*figures["sweep"], folder / "sweep" / "scene.json"]
    replay = write_demo_replay(results.cleaning, results.sweep, folder / "replay.html")
    written.append(replay)
    lines = [
        "# tableclean demo",
        "",
        "Shipped planners (`models/`), simulated world, fixed seeds. Paper 1 on the iCub's left arm "
        "with the planner trained on right-arm demonstrations (G calibrated for the left arm); "
        "paper 2's sweep on the KUKA.",
        "",
        results_table(results),
        "",
        f"Cleaning and sweep took {results.seconds:.1f} s. Open `replay.html` in a browser for the "
        "3D replay (robot, table with its dirt, planned path blue, executed path green).",
        "",
        "## Tool placement",
        "",
    ]
    for p in placements:
        lines.append(
            f"- {p['robot']}: {p['tool_frame']} at {p['tool_position_m']} m, "
            f"error {p['position_error_mm']} mm after {p['qp_steps']} placo QP steps"
        )
    for name, paths in figures.items():
        lines += ["", f"## {name}", ""]
        lines += [f"![{p.stem}]({p.relative_to(folder).as_posix()})" for p in paths]
    write_text_atomic(folder / "report.md", "\n".join(lines) + "\n")
    summary = {
        "cleaning": [
            {"task": r.task, "arm": r.scene.arm, "repetitions": [x.summary() for x in r.repetitions]}
            for r in results.cleaning
        ],
        "sweep": results.sweep.summary(),
        "seconds": round(results.seconds, 2),
    }
    write_text_atomic(folder / "results.json", json.dumps(summary, indent=2) + "\n")
    return [*written, folder / "report.md", folder / "results.json"]


def add_demo_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``tableclean demo``."""
    parser.add_argument("--out", default="out/demo", help="output folder (default out/demo)")
    parser.add_argument("--reps", type=int, default=5, help="cleaning repetitions per scene (default 5)")
    parser.add_argument("--seed", type=int, default=0, help="offset to the default scenes' seeds (default 0)")
    parser.add_argument(
        "--height", type=float, default=DEMO_TABLE_HEIGHT, help="iCub table height h_t [m] (default -0.10)"
    )
    parser.add_argument("--placement-only", action="store_true", help="only place the tools (no planners)")
    parser.add_argument("--json", action="store_true", help="print the placements (and results) as JSON")
