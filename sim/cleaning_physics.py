"""Cleaning physics: what a sponge path in contact does to ink and lentils, and what a brush does to trash.

Three planar models, run on an executed tool path with its contact force (for
example a :class:`~tableclean.control.trajectory_tracker.TrackedTrajectory`):

**Sponge footprint.** The sponge is a rectangle ``length`` wide across its
motion (6 cm, its leading edge) and ``depth`` long along it (4 cm). The iCub
tracker leaves the sponge yaw free, so the model holds it broadside: the
footprint turns with the direction of motion of each path segment. The sponge
touches the table where the normal force f_n > 0.

**Ink** (marker scribbles), an Archard-type wear law. An ink grid (1 mm per
cell over the table) holds the ink left in each cell, 1 for fresh ink. Sliding
the footprint over a cell at normal force f for a distance ds multiplies its
ink by exp(-f ds / (f0 depth)). One broadside pass slides a cell under the
sponge for exactly ``depth``, so a pass at constant force removes the fraction

    1 - exp(-f / f0)   per pass,   f0 = 4 N,

that is 78 % at the tracker's 6 N target, 39 % at its 2 N floor, 92 % at its
10 N ceiling, and nothing at 0 N or without sliding. Each straight path
segment is integrated exactly (the time a cell spends under the footprint), so
the result does not depend on the sampling rate.

**Lentils**, a bulldozer model. Each particle is a disc of radius r. A particle
that the moving footprint (grown by r) reaches is pushed out through the nearest
side of the footprint, normally the leading edge, so it travels with the
sponge; while pushed it spreads sideways (a random walk of ``lateral_spread``
per square-root metre) and it slips under the sponge, to be left behind, with
probability 1 - exp(-ds / slip_length) per step ds. Particles the sponge lands
on, or that slipped, lie under it and are not pushed until it has left them.
Particles do not push each other. A particle whose centre leaves the table
falls off and is counted. Steps are at most ``max_step`` long.

**Sweep** (KUKA), quasi-static pushing by a line. The brush's bristles are a
segment ``blade_length`` long along the brush y axis, centred on the brush
point. The trash is a rigid convex outline that keeps its orientation. When the
blade's motion along its normal carries it into the object, the object is
translated along that normal until it touches the blade again: a frictionless
blade (motion along the blade slides past the object) and no rotation; turning
the blade on the spot pushes nothing. A blade that comes down inside the object
does not push it. The dustpan is flat: its lip does not stop the object.
Success is the object's centre inside the pan; an object whose centre leaves
the table falls off.

Everything random draws from a ``numpy.random.Generator`` seeded by the scene:
the same scene, path and seed give the same result.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import NamedTuple, Protocol

import numpy as np
from numpy.typing import NDArray

from tableclean.errors import SimulationError
from tableclean.sim.scene import (
    LentilSet,
    MarkerStroke,
    SweepScene,
    Table,
    TableScene,
    TrashObject,
)

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: Longest straight piece the ink integration takes [m]; 1 cm keeps each piece's window small.
PIECE_LENGTH = 0.01


# --------------------------------------------------------------------------- inputs


@dataclass(frozen=True)
class SpongeConfig:
    """The sponge and the constants of the ink and lentil laws.

    Attributes:
        length: footprint size across the motion, the leading edge [m]; 6 cm, a kitchen sponge.
        depth: footprint size along the motion [m]; 4 cm.
        f0: force scale of the ink law [N]: a pass at f removes 1 - exp(-f / f0) of the ink;
            4 N makes the 6 N target remove most of it (78 %) and leaves room for repeat passes.
        max_step: longest lentil-pushing step [m]; 2 mm, under a lentil's radius, so none
            tunnels through the edge.
        slip_length: a pushed lentil slips under the sponge with probability 1 - exp(-ds /
            slip_length) per step ds [m]; 0.5 m keeps two thirds of a cluster over a 20 cm drag.
        lateral_spread: sideways random walk of a pushed lentil [m / sqrt(m)]; 1 cm gives
            4.5 mm of spread over a 20 cm drag.
    """

    length: float = 0.06
    depth: float = 0.04
    f0: float = 4.0
    max_step: float = 0.002
    slip_length: float = 0.5
    lateral_spread: float = 0.01

    def __post_init__(self) -> None:
        for name in ("length", "depth", "f0", "max_step", "slip_length"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise SimulationError(f"SpongeConfig.{name} must be finite and > 0, got {value!r}")
        if not (math.isfinite(self.lateral_spread) and self.lateral_spread >= 0):
            raise SimulationError(f"SpongeConfig.lateral_spread must be >= 0, got {self.lateral_spread!r}")


class _TrackedLike(Protocol):
    """What :meth:`SpongePath.from_tracked` reads of a ``TrackedTrajectory``."""

    @property
    def tool_positions(self) -> FloatArray: ...

    @property
    def normal_forces(self) -> FloatArray: ...

    @property
    def on_table(self) -> slice: ...


@dataclass(frozen=True)
class SpongePath:
    """An executed sponge path on the table with its contact force.

    Attributes:
        positions: (M, 2) sponge contact point (x, y) on the table [m], M >= 1; an (M, 3)
            input has its z column dropped (the force says whether it touches).
        normal_forces: (M,) normal contact force f_n [N], >= 0; 0 is out of contact.
    """

    positions: FloatArray
    normal_forces: FloatArray

    def __post_init__(self) -> None:
        pos = np.array(self.positions, dtype=float)
        force = np.array(self.normal_forces, dtype=float)
        if pos.ndim != 2 or pos.shape[1] not in (2, 3) or len(pos) < 1:
            raise SimulationError(f"SpongePath.positions must be (M, 2) or (M, 3) [m], got shape {pos.shape}")
        if force.shape != (len(pos),):
            raise SimulationError(
                f"SpongePath.normal_forces must be ({len(pos)},) like the positions, got shape {force.shape}"
            )
        if not (np.isfinite(pos).all() and np.isfinite(force).all()):
            raise SimulationError("SpongePath positions and forces must be finite")
        if (force < 0).any():
            raise SimulationError(f"SpongePath.normal_forces must be >= 0 N, got min {force.min():g}")
        pos = pos[:, :2].copy()
        pos.setflags(write=False)
        force.setflags(write=False)
        object.__setattr__(self, "positions", pos)
        object.__setattr__(self, "normal_forces", force)

    @classmethod
    def from_tracked(cls, tracked: _TrackedLike, on_table_only: bool = True) -> SpongePath:
        """The path of a ``TrackedTrajectory``: its tool positions and spring-model forces.

        Args:
            tracked: the tracker's result.
            on_table_only: keep only the wipe and the lift off it (drop the approach, the
                descent and the motion home).
        """
        part = tracked.on_table if on_table_only else slice(None)
        return cls(np.asarray(tracked.tool_positions)[part], np.asarray(tracked.normal_forces)[part])


class _Segments(NamedTuple):
    """Straight pieces of a sponge path, in contact only.

    start: (S, 2) [m]; heading: (S, 2) unit direction; length: (S,) [m]; force: (S,) [N].
    """

    start: FloatArray
    heading: FloatArray
    length: FloatArray
    force: FloatArray


def _segments(path: SpongePath, max_length: float, tolerance: float = 2e-4) -> _Segments:
    """Straight pieces of the path in contact, no longer than ``max_length`` [m].

    Consecutive samples are merged into one chord while the chord stays within
    ``tolerance`` [m] of the samples it skips (0.2 mm, a fifth of an ink cell) and
    shorter than ``max_length``; a longer single segment is cut into equal pieces.
    A piece's force conserves the work: f = (sum of f_seg ds_seg) / chord length, with
    f_seg the mean of a segment's end forces (a segment with a 0 N end keeps half).
    """
    p, f = path.positions, path.normal_forces
    delta = np.diff(p, axis=0)
    seg_len = np.hypot(delta[:, 0], delta[:, 1])
    seg_force = 0.5 * (f[:-1] + f[1:])
    contact = ((seg_force > 0) & (seg_len > 1e-9)).tolist()
    px, py = p[:, 0].tolist(), p[:, 1].tolist()
    lengths, forces = seg_len.tolist(), seg_force.tolist()
    chords: list[tuple[int, int, float]] = []  # (first vertex, last vertex, work [N m])
    i, n = 0, len(lengths)
    while i < n:
        if not contact[i]:
            i += 1
            continue
        j, arc, work = i + 1, lengths[i], forces[i] * lengths[i]
        while j < n and contact[j] and arc + lengths[j] <= max_length:
            dx, dy = px[j + 1] - px[i], py[j + 1] - py[i]
            norm = math.hypot(dx, dy)
            if norm < 0.9 * (arc + lengths[j]):
                break  # the path turns: the chord would cut the corner
            if any(
                abs((px[k] - px[i]) * dy - (py[k] - py[i]) * dx) > tolerance * norm
                for k in range(i + 1, j + 1)
            ):
                break
            arc += lengths[j]
            work += forces[j] * lengths[j]
            j += 1
        chords.append((i, j, work))
        i = j
    if not chords:
        empty = np.zeros((0, 2))
        return _Segments(empty, empty, np.zeros(0), np.zeros(0))
    first, last, work_arr = (np.array(c) for c in zip(*chords, strict=True))
    start, chord = p[first], p[last] - p[first]
    chord_len = np.hypot(chord[:, 0], chord[:, 1])
    heading = chord / chord_len[:, None]
    pieces = np.maximum(1, np.ceil(chord_len / max_length - 1e-9).astype(int))
    idx = np.repeat(np.arange(len(chord_len)), pieces)
    k = np.arange(len(idx)) - np.repeat(np.cumsum(pieces) - pieces, pieces)  # piece number in its chord
    piece_len = (chord_len / pieces)[idx]
    return _Segments(
        start=start[idx] + heading[idx] * (k * piece_len)[:, None],
        heading=heading[idx],
        length=piece_len,
        force=(work_arr / chord_len)[idx],
    )


# --------------------------------------------------------------------------- ink


@dataclass(frozen=True)
class InkGrid:
    """The ink left on the table, one cell per ``resolution`` metres.

    Cell (i, j) covers x in [x0 + i res, x0 + (i + 1) res], y in [y0 + j res, y0 + (j + 1) res]:
    rows run along x, columns along y.

    Attributes:
        ink: (H, W) ink left in each cell, in [0, 1]; 1 is fresh ink over the whole cell.
        color_index: (H, W) int index into ``colors`` of the stroke drawn last over the cell, -1 for none.
        colors: the RGB colour (0-255) of each stroke.
        origin: (x0, y0) of the grid's corner [m].
        resolution: cell size [m].
    """

    ink: FloatArray
    color_index: NDArray[np.int16]
    colors: tuple[tuple[int, int, int], ...]
    origin: tuple[float, float]
    resolution: float

    @classmethod
    def from_scene(cls, scene: TableScene, resolution: float = 0.001) -> InkGrid:
        """Rasterise the scene's marker strokes over its table (antialiased edges, true widths).

        Args:
            scene: the table scene; its lentil sets are ignored here.
            resolution: cell size [m]; 1 mm by default, as the top-view renderer.
        """
        if not (math.isfinite(resolution) and 1e-4 <= resolution <= 0.01):
            raise SimulationError(f"ink grid resolution must be in [0.1 mm, 1 cm], got {resolution!r} m")
        return cls.from_strokes(scene.strokes, scene.table, resolution)

    @classmethod
    def from_strokes(cls, strokes: tuple[MarkerStroke, ...], table: Table, resolution: float) -> InkGrid:
        """Rasterise ``strokes`` over ``table``; see :meth:`from_scene`."""
        (x0, x1), (y0, y1) = table.x_range, table.y_range
        shape = (round((x1 - x0) / resolution), round((y1 - y0) / resolution))
        ink = np.zeros(shape)
        color_index = np.full(shape, -1, dtype=np.int16)
        for k, stroke in enumerate(strokes):
            cover = _stroke_coverage(stroke, (x0, y0), shape, resolution)
            ink = np.maximum(ink, cover)
            color_index[cover >= 0.5] = k
        ink.setflags(write=False)
        color_index.setflags(write=False)
        return cls(ink, color_index, tuple(s.color for s in strokes), (x0, y0), resolution)

    @property
    def cell_area(self) -> float:
        """Area of one cell [m^2]."""
        return self.resolution**2

    def cell_centers(self) -> tuple[FloatArray, FloatArray]:
        """(H,) x and (W,) y of the cell centres [m]."""
        h, w = self.ink.shape
        res = self.resolution
        xs = self.origin[0] + (np.arange(h, dtype=np.float64) + 0.5) * res
        ys = self.origin[1] + (np.arange(w, dtype=np.float64) + 0.5) * res
        return xs, ys

    def with_ink(self, ink: FloatArray) -> InkGrid:
        """The same grid with new ink values (H, W)."""
        arr = np.array(ink, dtype=float)
        arr.setflags(write=False)
        return replace(self, ink=arr)


def _stroke_coverage(
    stroke: MarkerStroke, origin: tuple[float, float], shape: tuple[int, int], res: float
) -> FloatArray:
    """Ink coverage (H, W) of one stroke: cells whose centre lies within width / 2 of the polyline.

    The edge is antialiased over one cell: coverage = clip((width / 2 - d) / res + 1/2, 0, 1)
    with d the distance of the cell centre from the polyline, so the covered area is
    the stroke's (length x width plus round caps) to a fraction of a cell.
    """
    pts = stroke.points_array()
    half = stroke.width / 2
    h, w = shape
    a, ab = pts[:-1], np.diff(pts, axis=0)
    ab2 = np.maximum((ab * ab).sum(axis=1), 1e-18)
    seg_len = np.sqrt(ab2)
    # A window of cells around each segment's midpoint, large enough for the longest segment.
    radius = math.ceil((seg_len.max() / 2 + half) / res) + 1
    offsets = np.arange(-radius, radius + 1)
    mid = a + 0.5 * ab
    ci = np.floor((mid[:, 0] - origin[0]) / res).astype(int)
    cj = np.floor((mid[:, 1] - origin[1]) / res).astype(int)
    ii = np.broadcast_to(ci[:, None, None] + offsets[None, :, None], (len(a), len(offsets), len(offsets)))
    jj = np.broadcast_to(cj[:, None, None] + offsets[None, None, :], ii.shape)
    # distance of every window cell to its segment: project, clamp to the segment, measure
    px = origin[0] + (ii + 0.5) * res - a[:, 0, None, None]
    py = origin[1] + (jj + 0.5) * res - a[:, 1, None, None]
    ex, ey = ab[:, 0, None, None], ab[:, 1, None, None]
    t = np.clip((px * ex + py * ey) / ab2[:, None, None], 0.0, 1.0)
    dist = np.hypot(px - t * ex, py - t * ey)
    cover = np.clip((half - dist) / res + 0.5, 0.0, 1.0)
    keep = (cover > 0) & (ii >= 0) & (ii < h) & (jj >= 0) & (jj < w)
    out = np.zeros(h * w)
    np.maximum.at(out, (ii * w + jj)[keep], cover[keep])
    return out.reshape(h, w)


def wipe_dose(grid: InkGrid, path: SpongePath, config: SpongeConfig = SpongeConfig()) -> FloatArray:
    """The wear dose D of each grid cell under a sponge path, (H, W), dimensionless.

    D = sum over straight pieces of f * s / (f0 * depth), with s [m] the distance the
    piece slides the footprint while the cell is under it, computed exactly: with u
    the cell's coordinate along the piece from its start and v across it, s is the
    length of [0, L] ∩ [u - depth/2, u + depth/2] when |v| <= length/2. The ink left
    is ink * exp(-D). Only cells that hold ink are evaluated (the rest stays 0).
    """
    h, w = grid.ink.shape
    res = grid.resolution
    seg = _segments(path, max_length=PIECE_LENGTH)
    if len(seg.length) == 0 or not (grid.ink > 0).any():
        return np.zeros((h, w))
    half_diag = 0.5 * math.hypot(config.length, config.depth)
    rows, cols = np.nonzero(grid.ink > 0)
    mid = seg.start + 0.5 * seg.heading * seg.length[:, None]
    reach = half_diag + PIECE_LENGTH / 2  # farthest footprint point from a piece's midpoint [m]
    origin = np.array(grid.origin)
    lo = origin + (np.array([rows.min(), cols.min()]) + 0.5) * res - reach
    hi = origin + (np.array([rows.max(), cols.max()]) + 0.5) * res + reach
    near = ((mid >= lo) & (mid <= hi)).all(axis=1)
    start, heading, length, force, mid = (
        seg.start[near],
        seg.heading[near],
        seg.length[near],
        seg.force[near],
        mid[near],
    )
    # A kept midpoint lies within `reach` of the grid, its window within `radius` cells of the
    # midpoint: accumulate on a grid padded by 2 radius, with no bounds check per cell.
    radius = math.ceil(reach / res) + 1
    pad = 2 * radius
    hp, wp = h + 2 * pad, w + 2 * pad
    dose = np.zeros(hp * wp)
    offsets = np.arange(-radius, radius + 1)
    scale = 1.0 / (config.f0 * config.depth)
    half_d, half_l = config.depth / 2, config.length / 2
    chunk = max(1, 1_000_000 // len(offsets) ** 2)
    for s in range(0, len(length), chunk):
        sl = slice(s, s + chunk)
        ci = np.floor((mid[sl, 0] - origin[0]) / res).astype(int)
        cj = np.floor((mid[sl, 1] - origin[1]) / res).astype(int)
        ii = ci[:, None] + offsets[None, :]  # (P, R) window rows
        jj = cj[:, None] + offsets[None, :]  # (P, R) window columns
        x = origin[0] + (ii + 0.5) * res - start[sl, 0, None]
        y = origin[1] + (jj + 0.5) * res - start[sl, 1, None]
        ex, ey = heading[sl, 0, None], heading[sl, 1, None]
        # u along the piece from its start, v across it: (P, R, R) from separable parts.
        u = (x * ex)[:, :, None] + (y * ey)[:, None, :]
        v = (-x * ey)[:, :, None] + (y * ex)[:, None, :]
        L = length[sl, None, None]
        slide = np.clip(u + half_d, 0.0, L) - np.clip(u - half_d, 0.0, L)
        weight = slide * (np.abs(v) <= half_l) * (force[sl, None, None] * scale)
        flat = (ii + pad)[:, :, None] * wp + (jj + pad)[:, None, :]
        dose += np.bincount(flat.ravel(), weights=weight.ravel(), minlength=hp * wp)
    dose = dose.reshape(hp, wp)[pad : pad + h, pad : pad + w]
    # Cells without ink need no dose; zero them so the result reads as the ink law's exponent.
    return np.where(grid.ink > 0, dose, 0.0)


def wipe_ink(grid: InkGrid, path: SpongePath, config: SpongeConfig = SpongeConfig()) -> InkGrid:
    """The ink left after the sponge path: ink * exp(-D) with D from :func:`wipe_dose`."""
    return grid.with_ink(grid.ink * np.exp(-wipe_dose(grid, path, config)))


# --------------------------------------------------------------------------- lentils


@dataclass(frozen=True)
class LentilParticles:
    """The state of one lentil set.

    Attributes:
        positions: (N, 2) particle centres [m]; a fallen particle keeps the point where it
            left the table.
        on_table: (N,) False for particles that fell off the table.
        radius: particle radius [m].
        color: RGB, 0-255.
    """

    positions: FloatArray
    on_table: BoolArray
    radius: float
    color: tuple[int, int, int]

    @classmethod
    def from_set(cls, lentils: LentilSet) -> LentilParticles:
        """All particles of a scene's lentil set, on the table."""
        pos = lentils.centers_array()
        return cls(pos, np.ones(len(pos), dtype=bool), lentils.radius, lentils.color)

    @property
    def n_fallen(self) -> int:
        """Number of particles that fell off the table."""
        return int((~self.on_table).sum())

    def to_set(self) -> LentilSet | None:
        """The particles still on the table as a scene lentil set, or None if none is left."""
        if not self.on_table.any():
            return None
        return LentilSet(tuple(map(tuple, self.positions[self.on_table])), self.radius, self.color)


def push_lentils(
    particles: LentilParticles,
    path: SpongePath,
    table: Table,
    rng: np.random.Generator,
    config: SpongeConfig = SpongeConfig(),
) -> LentilParticles:
    """Push lentils with the sponge's leading edge (the bulldozer model of the module docstring).

    Args:
        particles: the lentils before the path.
        path: the sponge path with its forces.
        table: the table; particles whose centre leaves it fall off.
        rng: the random source of slip and spread; seed it for a deterministic result.
        config: sponge size and the slip constants.

    Returns:
        The lentils after the path.
    """
    pos = particles.positions.copy()
    on = particles.on_table.copy()
    r = particles.radius
    half_d, half_l = config.depth / 2 + r, config.length / 2 + r
    (x0, x1), (y0, y1) = table.x_range, table.y_range
    p, f = path.positions, path.normal_forces
    under = np.zeros(len(pos), dtype=bool)
    was_touching = False
    for k in range(len(p) - 1):
        delta = p[k + 1] - p[k]
        seg_len = math.hypot(delta[0], delta[1])
        if f[k] <= 0 or f[k + 1] <= 0 or seg_len < 1e-9:
            if f[k + 1] <= 0:
                was_touching = False
            continue
        heading = delta / seg_len
        n_steps = max(1, math.ceil(seg_len / config.max_step))
        step = seg_len / n_steps
        p_slip = -math.expm1(-step / config.slip_length)
        spread = config.lateral_spread * math.sqrt(step)
        for s in range(1, n_steps + 1):
            centre = p[k] + delta * (s / n_steps)
            d = pos - centre
            u = d @ heading
            v = d[:, 0] * -heading[1] + d[:, 1] * heading[0]
            inside = on & (np.abs(u) < half_d) & (np.abs(v) < half_l)
            if not was_touching:
                # The sponge lands: whatever it lands on lies under it.
                under = inside.copy()
                was_touching = True
                continue
            under &= inside
            hit = inside & ~under
            if not hit.any():
                continue
            idx = np.flatnonzero(hit)
            slipped = rng.random(len(idx)) < p_slip
            under[idx[slipped]] = True
            idx = idx[~slipped]
            if len(idx) == 0:
                continue
            ui, vi = u[idx], v[idx]
            # Penetration through the front, rear and sides; leave by the shallowest.
            depth = np.stack([half_d - ui, ui + half_d, half_l - np.abs(vi)], axis=1)
            exit_side = np.argmin(depth, axis=1)
            ui = np.where(exit_side == 0, half_d, np.where(exit_side == 1, -half_d, ui))
            vi = np.where(exit_side == 2, np.sign(vi) * half_l, vi)
            front = exit_side == 0
            vi = vi + front * rng.normal(0.0, spread, len(idx))
            pos[idx] = centre + ui[:, None] * heading + vi[:, None] * np.array([-heading[1], heading[0]])
            fell = (pos[idx, 0] < x0) | (pos[idx, 0] > x1) | (pos[idx, 1] < y0) | (pos[idx, 1] > y1)
            on[idx[fell]] = False
    pos.setflags(write=False)
    on.setflags(write=False)
    return LentilParticles(pos, on, r, particles.color)


# --------------------------------------------------------------------------- table world


class WipeReport(NamedTuple):
    """What one sponge path did.

    Attributes:
        ink_removed: ink area removed [m^2] (ink-weighted cell area).
        n_pushed_off: lentils that fell off the table during this path.
    """

    ink_removed: float
    n_pushed_off: int


@dataclass
class TableWorld:
    """The cleaning state of an iCub table scene: its ink grid and its lentils.

    Build it with :meth:`from_scene`, call :meth:`wipe` once per executed sponge path
    (one cleaning repetition), and read :attr:`ink`, :attr:`lentils` or :meth:`scene`.
    The random source is seeded from ``scene.seed``, so a scene and a sequence of
    paths always give the same state.

    Attributes:
        initial_scene: the scene the world started from.
        ink: the ink grid now.
        initial_ink: the ink grid before any wipe (for m1, paper 1 eq. 8).
        lentils: one state per lentil set of the scene, in order.
        config: sponge size and law constants.
        rng: the random source of the lentil slip.
    """

    initial_scene: TableScene
    ink: InkGrid
    initial_ink: InkGrid
    lentils: list[LentilParticles]
    config: SpongeConfig = field(default_factory=SpongeConfig)
    rng: np.random.Generator = field(default_factory=lambda: np.random.default_rng(0))

    @classmethod
    def from_scene(
        cls, scene: TableScene, config: SpongeConfig = SpongeConfig(), resolution: float = 0.001
    ) -> TableWorld:
        """The world of a table scene before cleaning.

        Args:
            scene: the table scene.
            config: sponge size and law constants.
            resolution: ink grid cell size [m].
        """
        if not isinstance(scene, TableScene):
            raise SimulationError(f"TableWorld needs a TableScene, got {type(scene).__name__}")
        ink = InkGrid.from_scene(scene, resolution)
        lentils = [LentilParticles.from_set(s) for s in scene.lentil_sets]
        return cls(scene, ink, ink, lentils, config, np.random.default_rng(scene.seed))

    def wipe(self, path: SpongePath) -> WipeReport:
        """Apply one executed sponge path to the ink and the lentils."""
        if not isinstance(path, SpongePath):
            raise SimulationError(f"wipe needs a SpongePath, got {type(path).__name__}")
        before = float(self.ink.ink.sum())
        self.ink = wipe_ink(self.ink, path, self.config)
        fallen_before = sum(s.n_fallen for s in self.lentils)
        table = self.initial_scene.table
        self.lentils = [push_lentils(s, path, table, self.rng, self.config) for s in self.lentils]
        return WipeReport(
            ink_removed=(before - float(self.ink.ink.sum())) * self.ink.cell_area,
            n_pushed_off=sum(s.n_fallen for s in self.lentils) - fallen_before,
        )

    def scene(self) -> TableScene:
        """The scene with its lentil sets moved to the particles still on the table.

        Marker strokes stay as drawn: the ink left is :attr:`ink`, which the renderer reads.
        """
        strokes: list[MarkerStroke | LentilSet] = list(self.initial_scene.strokes)
        strokes += [s for s in (p.to_set() for p in self.lentils) if s is not None]
        return replace(self.initial_scene, dirt=tuple(strokes))


# --------------------------------------------------------------------------- sweep


@dataclass(frozen=True)
class BrushConfig:
    """The KUKA's brush.

    Attributes:
        blade_length: length of the bristle line along the brush y axis [m]; 10 cm, a hand brush.
        max_step: longest pushing step [m]; 2 mm.
        touch_tolerance: a blade this close behind the object before a step still
            pushes it [m]; 1 mm absorbs the round-off of the previous push.
    """

    blade_length: float = 0.10
    max_step: float = 0.002
    touch_tolerance: float = 0.001

    def __post_init__(self) -> None:
        for name in ("blade_length", "max_step", "touch_tolerance"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise SimulationError(f"BrushConfig.{name} must be finite and > 0, got {value!r}")


@dataclass(frozen=True)
class BrushPath:
    """An executed brush path of the KUKA.

    Attributes:
        poses: (M, 3) brush pose (x [m], y [m], yaw [rad]); yaw is the angle of the brush
            x axis (the blade's normal) from the root x axis, M >= 1.
        in_contact: (M,) whether the bristles touch the table; all True by default.
    """

    poses: FloatArray
    in_contact: BoolArray | None = None

    def __post_init__(self) -> None:
        poses = np.array(self.poses, dtype=float)
        if poses.ndim != 2 or poses.shape[1] != 3 or len(poses) < 1:
            raise SimulationError(f"BrushPath.poses must be (M, 3) (x, y, yaw), got shape {poses.shape}")
        if not np.isfinite(poses).all():
            raise SimulationError("BrushPath.poses must be finite")
        contact = np.ones(len(poses), dtype=bool) if self.in_contact is None else np.array(self.in_contact)
        if contact.shape != (len(poses),) or contact.dtype != np.bool_:
            raise SimulationError(
                f"BrushPath.in_contact must be a ({len(poses)},) bool array, "
                f"got {contact.dtype} of shape {contact.shape}"
            )
        poses.setflags(write=False)
        contact.setflags(write=False)
        object.__setattr__(self, "poses", poses)
        object.__setattr__(self, "in_contact", contact)


#: Inner radius of the star's notches as a fraction of its tips' radius [-]; 0.55 keeps a
#: 2.5 cm marker on the star's body for the stars of 5-7 cm across.
STAR_INNER_RATIO = 0.55


def trash_outline(trash: TrashObject, n_disc: int = 48) -> FloatArray:
    """The object's outline in its own frame, (K, 2) counter-clockwise vertices [m].

    A disc is an ellipse of diameters ``size`` (an ``n_disc``-gon); a box a rectangle;
    a triangle isosceles with its apex at (+size[0] / 2, 0) and base at x = -size[0] / 2.
    These three are convex. A star (the shape no training set holds) has five tips on the
    ellipse of diameters ``size``, the first on its +x axis, and five notches at
    :data:`STAR_INNER_RATIO` of it: not convex, which the pushing model allows (the rear
    point in the blade's strip lies at a vertex or an edge crossing of any polygon).
    The frame's origin is the centre of the bounding box (the star's centre).
    """
    a, b = trash.size[0] / 2, trash.size[1] / 2
    if trash.shape == "disc":
        t = np.linspace(0.0, 2 * np.pi, n_disc, endpoint=False)
        return np.column_stack([a * np.cos(t), b * np.sin(t)])
    if trash.shape == "box":
        return np.array([[-a, -b], [a, -b], [a, b], [-a, b]])
    if trash.shape == "star":
        t = np.arange(10) * np.pi / 5
        r = np.where(np.arange(10) % 2 == 0, 1.0, STAR_INNER_RATIO)
        return np.column_stack([a * r * np.cos(t), b * r * np.sin(t)])
    return np.array([[-a, -b], [a, 0.0], [-a, b]])


def _rear_in_strip(verts: FloatArray, half: float) -> float:
    """Smallest u of a convex polygon (K, 2) in (u, w) coordinates within the strip |w| <= half.

    The minimum of a linear function over the clipped polygon lies at one of its
    vertices: an original vertex inside the strip, or a crossing of an edge with
    w = +-half. Returns +inf when the polygon misses the strip.
    """
    u, w = verts[:, 0], verts[:, 1]
    best = u[np.abs(w) <= half]
    cands = [best] if len(best) else []
    u2, w2 = np.roll(u, -1), np.roll(w, -1)
    for line in (-half, half):
        dw = w2 - w
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (line - w) / dw
        cross = (dw != 0) & (t >= 0) & (t <= 1)
        cands.append(u[cross] + t[cross] * (u2 - u)[cross])
    values = np.concatenate(cands) if cands else np.zeros(0)
    return float(values.min()) if len(values) else math.inf


class SweepResult(NamedTuple):
    """The outcome of a sweep.

    Attributes:
        positions: (K, 2) object centre after each pushing step, first the start [m].
        final_position: (2,) where the object ends [m].
        success: the final centre lies inside the dustpan (never for an object that fell).
        distance_to_dustpan: from the final centre to the dustpan's centre [m].
        fell_off: the object was pushed off the table (its centre left it); pushing stops there.
        scene: the scene with the object at its final position; None if it fell off.
    """

    positions: FloatArray
    final_position: FloatArray
    success: bool
    distance_to_dustpan: float
    fell_off: bool
    scene: SweepScene | None


def sweep(scene: SweepScene, path: BrushPath, config: BrushConfig = BrushConfig()) -> SweepResult:
    """Push the scene's trash with the brush path (the line-pushing model of the module docstring).

    Args:
        scene: the sweep scene: the object's start, shape and the dustpan.
        path: the executed brush path.
        config: the brush.

    Returns:
        The object's path, where it ends, and whether it ends in the dustpan.
    """
    if not isinstance(scene, SweepScene) or not isinstance(path, BrushPath):
        raise SimulationError(
            f"sweep needs a SweepScene and a BrushPath, got {type(scene).__name__}, {type(path).__name__}"
        )
    trash = scene.trash
    c, s = math.cos(trash.yaw), math.sin(trash.yaw)
    outline = trash_outline(trash) @ np.array([[c, s], [-s, c]])  # object frame -> world axes
    centre = np.array(trash.position, dtype=float)
    track = [centre.copy()]
    poses = path.poses.copy()
    poses[:, 2] = np.unwrap(poses[:, 2])
    contact = path.in_contact if path.in_contact is not None else np.ones(len(poses), dtype=bool)
    half = config.blade_length / 2
    fell_off = False
    for k in range(len(poses) - 1):
        if fell_off:
            break
        if not (contact[k] and contact[k + 1]):
            continue
        a, b = poses[k], poses[k + 1]
        # Steps short enough for the blade's centre and its ends (turning with the yaw).
        travel = max(math.hypot(*(b[:2] - a[:2])), abs(b[2] - a[2]) * half)
        n_steps = max(1, math.ceil(travel / config.max_step))
        prev = a
        for i in range(1, n_steps + 1):
            cur = a + (b - a) * (i / n_steps)
            normal = np.array([math.cos(cur[2]), math.sin(cur[2])])
            advance = float((cur[:2] - prev[:2]) @ normal)
            prev = cur
            if abs(advance) < 1e-12:
                continue
            m = normal * math.copysign(1.0, advance)
            t = np.array([-m[1], m[0]])
            rel = centre + outline - cur[:2]
            rear = _rear_in_strip(np.column_stack([rel @ m, rel @ t]), half)
            # Behind the blade before this step (within tolerance), reached by it now: push.
            if -abs(advance) - config.touch_tolerance <= rear < 0.0:
                centre = centre - rear * m
                track.append(centre.copy())
                if not scene.table.contains(centre[None])[0]:
                    fell_off = True
                    break
    final = centre
    success = not fell_off and bool(scene.dustpan.contains(final[None])[0])
    distance = float(np.hypot(*(final - np.asarray(scene.dustpan.position))))
    moved = None
    if not fell_off:
        moved = replace(scene, trash=replace(trash, position=(float(final[0]), float(final[1]))))
    return SweepResult(np.array(track), final.copy(), success, distance, fell_off, moved)
