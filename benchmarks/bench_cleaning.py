"""Wall time of the closed loops the user runs, as ``tableclean demo`` runs them; prints one JSON object.

The end-to-end issue's target: one repetition of ``tableclean clean``, without the viewer,
under 1 s on this machine (render, warp with H(q) and G, plan, GMR, track, physics, measure).

- ``clean_marker_rep_median_s``, ``clean_lentils_rep_median_s``: the median over the demo's 5
  repetitions of its marker and lentil scene (left arm, h_t = -0.10 m, ``models/gmm_small.pt``).
- ``clean_rep_max_s``: the slowest of those 10 repetitions.
- ``sweep_s``: the demo's KUKA sweep (render, plan with ``models/ddmp.pt``, track, physics).
- ``cleaning_threads``: torch's threads (one OpenBLAS thread, as ``make bench`` runs it).

    python benchmarks/bench_cleaning.py
"""

from __future__ import annotations

import json

import numpy as np
import torch

from tableclean.demo import run_demo_tasks


def main() -> None:
    run_demo_tasks(reps=1, progress=False)  # warm-up: the models, the placers, the textures
    results = run_demo_tasks(reps=5, progress=False)
    marker, lentils = ([r.seconds for r in run.repetitions] for run in results.cleaning)
    print(
        json.dumps(
            {
                "clean_marker_rep_median_s": round(float(np.median(marker)), 3),
                "clean_lentils_rep_median_s": round(float(np.median(lentils)), 3),
                "clean_rep_max_s": round(max(marker + lentils), 3),
                "sweep_s": round(results.sweep.seconds, 3),
                "cleaning_threads": torch.get_num_threads(),
            }
        )
    )


if __name__ == "__main__":
    main()
