"""Draw wipe data-set elements with their trajectories over the virtual image, as paper 1 Fig. 4.

You will see one line per demo (task, path length, duration of the recording) and,
with ``--plot FILE.png``, a grid of virtual images (paper 1 eq. 3, the data set's G
applied) with the 200-point hand trajectory drawn over each, coloured from start
(dark) to end (bright). ``--quick`` makes a 6-demo set in a temporary folder;
``--data`` reads a set made by ``tableclean generate``.

    python examples/plot_dataset.py --quick --plot fig4.png
    python examples/plot_dataset.py --data out/wipe_demos.h5 --count 12 --plot fig4.png
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from tableclean.learning.demo_dataset import DemoDataset, WipeDemo
from tableclean.robots.icub import ICUB_TABLE_X, ICUB_TABLE_Y
from tableclean.sim.wipe_demos import WipeDemoSettings, generate_wipe_dataset
from tableclean.vision.virtual_camera import VIRTUAL_FRAME

#: Virtual pixels around the table that the figure keeps [px]: the 0.5 m table is 120 px wide.
CROP_MARGIN = 12


def plot(demos: list[WipeDemo], path: str) -> None:
    """Save a grid of the demos' virtual images, cropped to the table, with their trajectories."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    columns = min(len(demos), 3)
    rows = -(-len(demos) // columns)
    fig, axes = plt.subplots(rows, columns, figsize=(3.2 * columns, 3.2 * rows), squeeze=False)
    (c0, r0), (c1, r1) = VIRTUAL_FRAME.table_to_pixels(
        np.array([[ICUB_TABLE_X[0], ICUB_TABLE_Y[0]], [ICUB_TABLE_X[1], ICUB_TABLE_Y[1]]])
    )
    for i, (ax, demo) in enumerate(zip(axes.flat, demos, strict=False)):
        ax.imshow(demo.virtual_image)
        px = VIRTUAL_FRAME.table_to_pixels(demo.trajectory)
        ax.plot(px[:, 0], px[:, 1], color="w", lw=1.0, alpha=0.7)
        ax.scatter(px[:, 0], px[:, 1], c=np.arange(len(px)), cmap="plasma", s=2, zorder=3)
        ax.set_xlim(c0 - CROP_MARGIN, c1 + CROP_MARGIN)
        ax.set_ylim(r1 + CROP_MARGIN, r0 - CROP_MARGIN)
        ax.set_title(f"demo {i}: {demo.task}", fontsize=9)
    for ax in axes.flat:
        ax.set_xticks([])
        ax.set_yticks([])
    fig.suptitle("virtual images with the demonstrated hand trajectories (cf. paper 1, Fig. 4)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", help="a wipe data set (.h5) made by tableclean generate")
    parser.add_argument("--quick", action="store_true", help="make a 6-demo set in a temporary folder")
    parser.add_argument("--count", type=int, default=6, help="demos to show (default 6)")
    parser.add_argument("--plot", help="save the figure to this PNG")
    args = parser.parse_args()
    if not args.data and not args.quick:
        parser.error("give --data FILE.h5 or --quick")

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(args.data) if args.data else Path(tmp) / "quick.h5"
        if not args.data:
            generate_wipe_dataset(
                path, args.count, seed=0, settings=WipeDemoSettings(), workers=1, progress=False
            )
        with DemoDataset(path, WipeDemo) as dataset:
            demos = [dataset[i] for i in range(min(args.count, len(dataset)))]
    for i, demo in enumerate(demos):
        length = float(np.sum(np.linalg.norm(np.diff(demo.trajectory, axis=0), axis=1)))
        print(
            f"demo {i}: {demo.task:12s} path {100 * length:5.1f} cm, {len(demo.joints)} encoder samples, "
            f"start ({demo.trajectory[0, 0]:+.3f}, {demo.trajectory[0, 1]:+.3f}) m"
        )
    if args.plot:
        plot(demos, args.plot)
        print(f"saved {args.plot}")


if __name__ == "__main__":
    main()
