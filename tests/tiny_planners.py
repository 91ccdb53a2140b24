"""Tiny seeded planners for the pipeline tests, trained once per test process.

Most tests of ``tableclean clean`` and ``tableclean sweep`` check the pipelines, not the
shipped models (``models/``, tested in ``test_shipped_models.py`` and the end-to-end tests),
so they train their own: a GMM planner on 40 iCub marker wipes (paper 1) and a Deep-DMP
planner on 20 KUKA sweeps (paper 2), a few seconds each on one CPU thread. A change to the
shipped models then leaves these tests as they were. Both are seeded, so every run trains
the same weights. The checkpoints live in a temporary
folder removed when the process exits.

They are trained too briefly to plan well: the GMM ends at a test MAE of 0.048 m, the mean
path's (it plans about the mean path, which still wipes some ink), the Deep-DMP at a forcing
NMSE of 1.0 and a marker 40 px off (its DMPs still run from the start to the dustpan, which
pushes a training-region trash in). The tests using them check the pipelines' mechanics
(render, warp, plan, track, execute, measure, write); whether a planner learns is shown by
``test_train.py`` against baselines, and how the shipped ones plan by
``test_shipped_models.py`` and the end-to-end tests.
"""

from __future__ import annotations

import functools
import tempfile
from pathlib import Path

from tableclean.learning.train import TrainConfig, train
from tableclean.sim.sweep_demos import generate_sweep_dataset
from tableclean.sim.wipe_demos import WipeDemoSettings, generate_wipe_dataset

_FOLDER = tempfile.TemporaryDirectory(prefix="tableclean-tiny-planners-")


@functools.cache
def tiny_gmm_checkpoint() -> Path:
    """A small GMM planner trained 100 epochs on 40 right-arm marker wipes recorded at h_t = -0.01 m."""
    root = Path(_FOLDER.name)
    data = root / "wipe40.h5"
    generate_wipe_dataset(data, 40, 0, WipeDemoSettings(task="wipe-marker"), workers=1, progress=False)
    config = TrainConfig(planner="gmm", epochs=100, batch_size=28, learning_rate=3e-3, seed=0, threads=1)
    return train(config, data, root / "gmm", progress=False).checkpoint


@functools.cache
def tiny_ddmp_checkpoint() -> Path:
    """A Deep-DMP planner trained on 20 sweeps of the TP-DMP teacher (stages of 2, 15 and 1 epochs)."""
    root = Path(_FOLDER.name)
    data = root / "sweep20.h5"
    generate_sweep_dataset(data, 20, 0, progress=False)
    # batches of the 14 training motions: 14 images in stage 1, their 14 x 480 clock samples after
    config = TrainConfig(
        planner="ddmp", stage_epochs=(2, 15, 1), stage_batches=(14, 6720, 6720), seed=0, threads=1
    )
    return train(config, data, root / "ddmp", progress=False).checkpoint
