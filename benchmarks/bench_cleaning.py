"""Wall time of the closed loops the user runs, as ``tableclean demo`` runs them; prints one JSON object.

The end-to-end issue's target: one repetition of ``tableclean clean``, without the viewer,
under 1 s on this machine (render, warp with H(q) and G, plan, GMR, track, physics, measure).

- ``clean_marker_rep_median_s``, ``clean_lentils_rep_median_s``: the median over the demo's 5
  repetitions of its marker and lentil scene (left arm, h_t = -0.10 m, ``models/gmm_hypotheses.pt``).
- ``clean_rep_max_s``: the slowest of those 10 repetitions.
- ``sweep_s``: the demo's KUKA sweep (render, plan with ``models/ddmp.pt``, track, physics).
- ``wipe_ink_480_ms``, ``wipe_lentils_480_ms``: the cleaning physics of one 480-sample sponge
  path over a marker scene, and over it with 150 lentils too (``TableWorld.wipe``); the
  simulated world's issue asked for under 100 ms each.
- ``cleaning_threads``: torch's threads (one OpenBLAS thread, as ``make bench`` runs it).

    python benchmarks/bench_cleaning.py
"""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import torch

from tableclean.demo import run_demo_tasks
from tableclean.sim.cleaning_physics import InkGrid, SpongePath, TableWorld, wipe_ink
from tableclean.sim.scene_generators import LentilSettings, random_lentil_scene, random_marker_scene

from timing import median_ms


def physics_ms() -> tuple[float, float]:
    """Median times [ms] of one 480-sample wipe: the ink alone, and ink and 150 lentils."""
    scene = random_marker_scene(2)
    s = np.linspace(0.0, 1.0, 480)
    path = np.column_stack([-0.40 + 0.2 * s, 0.12 + 0.08 * np.sin(2 * np.pi * 4 * s)])
    sponge = SpongePath(path, np.full(480, 6.0))
    grid = InkGrid.from_scene(scene)
    ink = median_ms(lambda: wipe_ink(grid, sponge), 10, warmup=1)
    lentils = random_lentil_scene(2, settings=LentilSettings(count=(150, 150)))
    dirty = replace(scene, dirt=scene.dirt + lentils.dirt)
    # each call on a fresh world: a wipe moves the lentils it pushes
    worlds = iter([TableWorld.from_scene(dirty) for _ in range(6)])
    both = median_ms(lambda: next(worlds).wipe(sponge), 5, warmup=1)
    return ink, both


def main() -> None:
    run_demo_tasks(reps=1, progress=False)  # warm-up: the models, the placers, the textures
    results = run_demo_tasks(reps=5, progress=False)
    marker, lentils = ([r.seconds for r in run.repetitions] for run in results.cleaning)
    ink_ms, lentils_ms = physics_ms()
    print(
        json.dumps(
            {
                "clean_marker_rep_median_s": round(float(np.median(marker)), 3),
                "clean_lentils_rep_median_s": round(float(np.median(lentils)), 3),
                "clean_rep_max_s": round(max(marker + lentils), 3),
                "sweep_s": round(results.sweep.seconds, 3),
                "wipe_ink_480_ms": round(ink_ms, 2),
                "wipe_lentils_480_ms": round(lentils_ms, 2),
                "cleaning_threads": torch.get_num_threads(),
            }
        )
    )


if __name__ == "__main__":
    main()
