"""Speed of the robot models and the placement IK; prints one JSON object.

- ``fk_tool_us``: median time of ``RobotModel.tool_pose`` (pinocchio) on the KUKA,
  against ``fk_numpy_dh_us``, a plain numpy product of its 7 DH matrices.
- ``place_ms``: median time of a converged palm-down placement on the iCub
  right arm over the paper's 5 x 5 grid at h_t = -0.10 m, with a reused
  ``ToolPlacer``; ``place_rebuild_ms`` builds the placo model each time
  (``place_tool``), and ``placer_reuse_speedup`` is their ratio.

    python benchmarks/bench_robots.py
"""

from __future__ import annotations

import json
from collections.abc import Callable
from functools import partial

import numpy as np

from tableclean.control import ToolPlacer, place_tool
from tableclean.robots import ICubArmModel, KukaLwrModel

from timing import median_ms

D = [0.3105, 0.0, 0.4, 0.0, 0.39, 0.0, 0.078]
ALPHA = [np.pi / 2, -np.pi / 2, -np.pi / 2, np.pi / 2, np.pi / 2, -np.pi / 2, 0.0]


def numpy_dh(q: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    for theta, d, alpha in zip(q, D, ALPHA, strict=True):
        ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
        A = [[ct, -st * ca, st * sa, 0], [st, ct * ca, -ct * sa, 0], [0, sa, ca, d], [0, 0, 0, 1]]
        T = T @ np.array(A)
    return T


def seconds_of(fn: Callable[[], object], repeats: int) -> float:
    """Median wall time of ``fn()`` [s]."""
    return median_ms(fn, repeats) / 1e3


def main() -> None:
    kuka = KukaLwrModel()
    q = kuka.neutral()
    fk = seconds_of(lambda: kuka.tool_pose(q), 2000)
    fk_dh = seconds_of(lambda: numpy_dh(q), 2000)

    icub = ICubArmModel("right")
    placer = ToolPlacer(icub)
    grid = [np.array([x, y, -0.10]) for x, y in icub.workspace.reach_grid(5)]
    reuse = [seconds_of(partial(placer.place, p), 3) for p in grid]
    rebuild = [seconds_of(partial(place_tool, icub, p), 1) for p in grid[:5]]
    results = [placer.place(p) for p in grid]
    print(
        json.dumps(
            {
                "fk_tool_us": round(fk * 1e6, 2),
                "fk_numpy_dh_us": round(fk_dh * 1e6, 2),
                "fk_speedup_vs_numpy_dh": round(fk_dh / fk, 2),
                "place_ms": round(float(np.median(reuse)) * 1e3, 3),
                "place_rebuild_ms": round(float(np.median(rebuild)) * 1e3, 3),
                "placer_reuse_speedup": round(float(np.median(rebuild) / np.median(reuse)), 1),
                "place_max_error_mm": round(max(r.position_error for r in results) * 1e3, 3),
                "place_median_qp_steps": float(np.median([r.iterations for r in results])),
            }
        )
    )


if __name__ == "__main__":
    main()
