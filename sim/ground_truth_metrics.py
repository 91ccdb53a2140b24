"""Ground-truth cleaning metrics from the simulator's state (paper 1, section III-D; paper 2).

These are the metrics the papers measure by RGB segmentation of an image, computed
here from what the simulator knows exactly: the ink grid and the true lentil
positions. Reported beside the segmented ones, they show the segmentation error.

- m1 (paper 1 eq. 8): m1(r) = A(r) / A(0) * 100, the percentage of dirty area left
  after repetition r, 100 % before cleaning. Here A is the ink-weighted area
  sum(ink) * cell area [m^2] (a half-erased cell counts half), or, with a
  threshold, the area of the cells holding at least that much ink.
- m2 (paper 1 eq. 9): m2(r) = sqrt((c(r) - o)^T (c(r) - o)) [m], the distance of the
  lentil centroid c (over the particles still on the table) from the table corner o
  of largest x and largest y. Also the counts on the table and fallen off.
- Sweep (paper 2): success (the object ends inside the dustpan) and the final
  distance of the object's centre to the dustpan's centre [m].
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from tableclean.errors import SimulationError
from tableclean.sim.cleaning_physics import InkGrid, LentilParticles, SweepResult, TableWorld

FloatArray = NDArray[np.float64]


def dirty_area(grid: InkGrid, threshold: float | None = None) -> float:
    """The dirty area A of an ink grid [m^2].

    Args:
        grid: the ink state.
        threshold: None for the ink-weighted area sum(ink) * cell area; a value in (0, 1]
            for the area of the cells with ink >= threshold (what a segmentation that
            sees that much ink counts).
    """
    if threshold is None:
        return float(grid.ink.sum()) * grid.cell_area
    if not 0.0 < threshold <= 1.0:
        raise SimulationError(f"dirty-area threshold must be in (0, 1], got {threshold!r}")
    return float((grid.ink >= threshold).sum()) * grid.cell_area


def m1_percent(initial_area: float, area: float) -> float:
    """Paper 1 eq. 8: the dirty area left, m1 = A(r) / A(0) * 100 [%].

    Args:
        initial_area: A(0), the dirty area before cleaning [m^2 or px], > 0.
        area: A(r), the dirty area after repetition r, in the same unit.
    """
    if not (math.isfinite(initial_area) and initial_area > 0):
        raise SimulationError(f"m1 needs a dirty area before cleaning > 0, got {initial_area!r}")
    return 100.0 * area / initial_area


def m2_distance(centroid: FloatArray, corner: FloatArray | tuple[float, float]) -> float:
    """Paper 1 eq. 9: m2 = sqrt((c - o)^T (c - o)) [m], with c (2,) and o (2,) in frame O [m]."""
    e = np.asarray(centroid, dtype=float) - np.asarray(corner, dtype=float)
    return float(np.sqrt(e @ e))


class MarkerMetrics(NamedTuple):
    """Ground-truth marker metrics.

    Attributes:
        m1: dirty area left [%] (paper 1 eq. 8).
        area: A(r) [m^2].
        initial_area: A(0) [m^2].
    """

    m1: float
    area: float
    initial_area: float


class LentilMetrics(NamedTuple):
    """Ground-truth lentil metrics.

    Attributes:
        m2: distance of the centroid from corner o [m] (paper 1 eq. 9); NaN when no
            particle is left on the table.
        centroid: (2,) centroid of the particles on the table [m]; NaN when none is left.
        n_on_table: particles still on the table.
        n_fallen: particles pushed off the table.
    """

    m2: float
    centroid: FloatArray
    n_on_table: int
    n_fallen: int


class SweepMetrics(NamedTuple):
    """Sweep metrics (paper 2).

    Attributes:
        success: the object ends inside the dustpan.
        distance_to_dustpan: from the object's final centre to the dustpan's centre [m].
    """

    success: bool
    distance_to_dustpan: float


class GroundTruthMetrics(NamedTuple):
    """The metrics of a table world; a part is None when the scene has no dirt of that kind."""

    marker: MarkerMetrics | None
    lentils: LentilMetrics | None


def marker_metrics(initial: InkGrid, current: InkGrid, threshold: float | None = None) -> MarkerMetrics:
    """m1 (paper 1 eq. 8) between two ink states of one grid; see :func:`dirty_area` for ``threshold``."""
    if initial.ink.shape != current.ink.shape:
        raise SimulationError(
            f"ink grids differ in shape: {initial.ink.shape} before, {current.ink.shape} now; "
            "compare two states of one table"
        )
    a0 = dirty_area(initial, threshold)
    a = dirty_area(current, threshold)
    return MarkerMetrics(m1_percent(a0, a), a, a0)


def lentil_metrics(particles: Sequence[LentilParticles], corner: tuple[float, float]) -> LentilMetrics:
    """m2 (paper 1 eq. 9) and the counts, over all particles of all lentil sets.

    Args:
        particles: the lentil sets' states.
        corner: o, the target corner (x, y) [m]; :attr:`TableScene.corner_o`.
    """
    if not particles:
        raise SimulationError("lentil metrics need at least one lentil set; the scene has none")
    on = np.concatenate([p.positions[p.on_table] for p in particles])
    n_fallen = sum(p.n_fallen for p in particles)
    if len(on) == 0:
        return LentilMetrics(math.nan, np.full(2, math.nan), 0, n_fallen)
    centroid = on.mean(axis=0)
    return LentilMetrics(m2_distance(centroid, corner), centroid, len(on), n_fallen)


def world_metrics(world: TableWorld, threshold: float | None = None) -> GroundTruthMetrics:
    """m1 and m2 of a table world now, against its state before any wipe."""
    scene = world.initial_scene
    marker = marker_metrics(world.initial_ink, world.ink, threshold) if scene.strokes else None
    lentils = lentil_metrics(world.lentils, scene.corner_o) if world.lentils else None
    return GroundTruthMetrics(marker, lentils)


def sweep_metrics(result: SweepResult) -> SweepMetrics:
    """Success and final distance of a sweep."""
    return SweepMetrics(result.success, result.distance_to_dustpan)
