"""Place the iCub sponge palm-down on a grid over the paper's table, with each arm.

You will see, per arm and table height, the worst position and orientation error
of a converged placo IK solve over the grid, and the QP steps it took. With
``--plot FILE.png`` it also saves a top view of the reached points.

    python examples/place_sponge.py --quick
"""

from __future__ import annotations

import argparse

import numpy as np

from tableclean.control import ToolPlacer
from tableclean.robots import ICubArmModel


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a 3 x 3 grid at one height")
    parser.add_argument("--plot", help="save a top view of the reached points to this PNG")
    args = parser.parse_args()
    n, heights = (3, (-0.10,)) if args.quick else (5, (-0.05, -0.10, -0.15))

    reached: dict[str, np.ndarray] = {}
    for arm in ("right", "left"):
        robot = ICubArmModel(arm)
        placer = ToolPlacer(robot)
        points = []
        for z in heights:
            results = [placer.place([x, y, z]) for x, y in robot.workspace.reach_grid(n)]
            points += [r.tool_pose[:3, 3] for r in results]
            worst_mm = max(r.position_error for r in results) * 1e3
            worst_rad = max(r.orientation_error for r in results)
            steps = max(r.iterations for r in results)
            print(
                f"{arm:>5} arm, h_t = {z:+.2f} m: {len(results)} points, worst error "
                f"{worst_mm:.2f} mm / {worst_rad:.4f} rad, at most {steps} QP steps"
            )
        reached[arm] = np.array(points)

    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(5, 5))
        for arm, pts in reached.items():
            ax.scatter(pts[:, 1], pts[:, 0], label=f"{arm} sponge", s=18)
        ax.set_xlabel("y [m] (robot's right)")
        ax.set_ylabel("x [m] (backward)")
        ax.set_title("Sponge positions reached palm-down")
        ax.invert_yaxis()
        ax.legend()
        ax.set_aspect("equal")
        fig.savefig(args.plot, dpi=120, bbox_inches="tight")
        print(f"saved {args.plot}")


if __name__ == "__main__":
    main()
