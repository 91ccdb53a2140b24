"""Random scene generators in the papers' kinds: marker scribbles, lentil clusters, sweeps.

Each generator takes a ``numpy.random.Generator`` or an integer seed and returns a
validated scene (:mod:`tableclean.sim.scene`); the same seed gives the same scene.

- :func:`random_marker_scene`: smooth scribbles (Lissajous curves of random
  frequencies, phases and orientation) clustered in a spot, in several colours.
- :func:`random_lentil_scene`: 40-150 lentils of radius 3-4 mm in an elliptical
  Gaussian blob.
- :func:`random_sweep_scene`: one trash object (disc, box or triangle, several
  colours; ``SweepSettings(shapes=("star",))`` gives the unseen object) with its start
  drawn from the training region or, for extrapolation tests, from the band around it;
  the dustpan at the right end of the reach band.

The iCub dirt lies in the arm's reach band (the right arm by default). For the
left arm, the scene is the mirror image (y -> -y) of the right arm's scene of the
same seed. The kinematic errors are the robot's, constant over a data set (paper 1
calibrates G once), so they are an argument and not drawn.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from tableclean.errors import SimulationError
from tableclean.robots.icub import ICUB_REACH_X, ICUB_REACH_Y
from tableclean.robots.kuka_lwr import KUKA_WORKSPACE
from tableclean.sim.scene import (
    ICUB_ARMS,
    RGB,
    Distractor,
    Dustpan,
    FiducialMarker,
    LentilSet,
    Lighting,
    MarkerStroke,
    RobotErrors,
    SweepScene,
    TableScene,
    TrashObject,
    default_icub_table,
)

FloatArray = NDArray[np.float64]
Range = tuple[float, float]

#: Marker colours: black, blue, red, green whiteboard markers.
MARKER_COLORS: tuple[RGB, ...] = ((25, 25, 30), (25, 45, 170), (185, 25, 35), (25, 125, 50))
#: Lentil colours: green-brown, red and brown lentils.
LENTIL_COLORS: tuple[RGB, ...] = ((125, 105, 45), (200, 95, 45), (135, 85, 45))
#: Trash colours: red, green, blue, yellow, orange.
TRASH_COLORS: tuple[RGB, ...] = ((200, 30, 30), (30, 160, 60), (30, 70, 200), (230, 200, 30), (240, 130, 20))
#: Distractor colours: a white-blue eraser, a red shirt, a grey sleeve.
DISTRACTOR_COLORS: tuple[RGB, ...] = ((220, 225, 240), (190, 20, 30), (110, 110, 115))

#: Sweep: start positions of the trash in the training set, x and y ranges [m]
#: (inside the brush reach x [0.40, 0.70], y [-0.30, 0.30], with room around it).
SWEEP_TRAINING_REGION: tuple[Range, Range] = ((0.48, 0.62), (-0.12, 0.02))
#: Sweep: the band for extrapolation starts, around the training region [m]. It stops
#: 8 cm inside the reach at y = -0.30 so that the brush can get behind the object.
SWEEP_START_BAND: tuple[Range, Range] = ((0.42, 0.68), (-0.22, 0.10))
#: The dustpan: at the +y end of the reach band, its lip facing -y, where the brush sweeps.
DEFAULT_DUSTPAN = Dustpan(position=(0.55, 0.30), yaw=math.pi / 2, depth=0.12, width=0.20)


def as_generator(rng: np.random.Generator | int) -> np.random.Generator:
    """A generator from a seed, or the generator itself."""
    if isinstance(rng, np.random.Generator):
        return rng
    if isinstance(rng, int | np.integer) and not isinstance(rng, bool) and int(rng) >= 0:
        return np.random.default_rng(int(rng))
    raise SimulationError(f"expected a numpy Generator or a seed >= 0, got {rng!r}")


def _check_range(name: str, value: Range, lo: float, hi: float) -> None:
    a, b = value
    if not (math.isfinite(a) and math.isfinite(b) and lo <= a <= b <= hi):
        raise SimulationError(f"{name} must be a range within [{lo:g}, {hi:g}], low first; got {value!r}")


@dataclass(frozen=True)
class LookSettings:
    """What every iCub scene draws besides its dirt.

    Attributes:
        gain: lighting gain range.
        tint: per-channel tint range.
        distractor_probability: chance of each distractor (an eraser on the table, a
            shirt beyond its far edge).
    """

    gain: Range = (0.7, 1.3)
    tint: Range = (0.9, 1.1)
    distractor_probability: float = 0.3

    def __post_init__(self) -> None:
        _check_range("gain", self.gain, 0.2, 3.0)
        _check_range("tint", self.tint, 0.0, 2.0)
        if not 0.0 <= self.distractor_probability <= 1.0:
            raise SimulationError(
                f"distractor_probability must be in [0, 1], got {self.distractor_probability}"
            )


@dataclass(frozen=True)
class MarkerSettings:
    """Marker scribble parameters.

    Attributes:
        n_strokes: (min, max) strokes per scene.
        spot_radius: radius range of the spot the strokes fill [m].
        width: stroke width range [m]; whiteboard markers draw 3-6 mm.
        samples: polyline vertices per stroke.
        colors: the palette; each stroke picks one.
        look: lighting and distractors.
    """

    n_strokes: tuple[int, int] = (2, 5)
    spot_radius: Range = (0.03, 0.05)
    width: Range = (0.003, 0.006)
    samples: int = 60
    colors: tuple[RGB, ...] = MARKER_COLORS
    look: LookSettings = LookSettings()

    def __post_init__(self) -> None:
        if not 1 <= self.n_strokes[0] <= self.n_strokes[1] <= 50:
            raise SimulationError(f"n_strokes must be 1 <= min <= max <= 50, got {self.n_strokes}")
        _check_range("spot_radius", self.spot_radius, 0.005, 0.06)
        _check_range("width", self.width, 5e-4, 0.03)
        if self.samples < 2 or not self.colors:
            raise SimulationError("samples must be >= 2 and colors non-empty")


@dataclass(frozen=True)
class LentilSettings:
    """Lentil cluster parameters.

    Attributes:
        count: (min, max) particles; paper-like clusters hold 40-150.
        radius: particle radius range [m]; lentils are 3-4 mm.
        blob_sigma: standard deviation range of the blob along each principal axis [m].
        colors: the palette; a scene picks one.
        look: lighting and distractors.
    """

    count: tuple[int, int] = (40, 150)
    radius: Range = (0.003, 0.004)
    blob_sigma: Range = (0.012, 0.025)
    colors: tuple[RGB, ...] = LENTIL_COLORS
    look: LookSettings = LookSettings()

    def __post_init__(self) -> None:
        if not 1 <= self.count[0] <= self.count[1] <= 5000:
            raise SimulationError(f"count must be 1 <= min <= max <= 5000, got {self.count}")
        _check_range("radius", self.radius, 1e-3, 0.01)
        _check_range("blob_sigma", self.blob_sigma, 1e-3, 0.04)
        if not self.colors:
            raise SimulationError("colors must not be empty")


def _spot_center(rng: np.random.Generator, margin: float) -> FloatArray:
    """A spot centre in the right arm's reach band, ``margin`` [m] inside its edges."""
    (x0, x1), (y0, y1) = ICUB_REACH_X, ICUB_REACH_Y["right"]
    return np.array([rng.uniform(x0 + margin, x1 - margin), rng.uniform(y0 + margin, y1 - margin)])


def _look(rng: np.random.Generator, settings: LookSettings) -> tuple[Lighting, list[Distractor]]:
    r, g, b = (float(t) for t in rng.uniform(*settings.tint, 3))
    lighting = Lighting(gain=float(rng.uniform(*settings.gain)), tint=(r, g, b))
    distractors: list[Distractor] = []
    if rng.random() < settings.distractor_probability:
        # An eraser on the table, in the other arm's half: at least 7 cm from the dirt (y >= 0).
        center = (float(rng.uniform(-0.45, -0.25)), float(rng.uniform(-0.22, -0.10)))
        size = (float(rng.uniform(0.04, 0.06)), float(rng.uniform(0.015, 0.025)))
        yaw = float(rng.uniform(-math.pi, math.pi))
        distractors.append(Distractor("rectangle", center, size, DISTRACTOR_COLORS[0], yaw))
    if rng.random() < settings.distractor_probability:
        # A person's shirt beyond the table's far edge (x < -0.70); the camera sees it at the lower tables.
        center = (float(rng.uniform(-1.0, -0.90)), float(rng.uniform(-0.2, 0.2)))
        size = (float(rng.uniform(0.25, 0.35)), float(rng.uniform(0.35, 0.5)))
        color = DISTRACTOR_COLORS[int(rng.integers(1, len(DISTRACTOR_COLORS)))]
        distractors.append(Distractor("ellipse", center, size, color, float(rng.uniform(-0.3, 0.3))))
    return lighting, distractors


def _mirror(scene: TableScene) -> TableScene:
    """The scene mirrored across the x axis (y -> -y) for the left arm."""

    def flip(points: tuple[tuple[float, float], ...]) -> tuple[tuple[float, float], ...]:
        return tuple((x, -y) for x, y in points)

    dirt = tuple(
        replace(d, points=flip(d.points))
        if isinstance(d, MarkerStroke)
        else replace(d, centers=flip(d.centers))
        for d in scene.dirt
    )
    distractors = tuple(replace(d, center=(d.center[0], -d.center[1]), yaw=-d.yaw) for d in scene.distractors)
    center = scene.table.center
    table = replace(scene.table, center=(center[0], -center[1]))
    return replace(scene, table=table, dirt=dirt, distractors=distractors, arm="left")


def _finish(
    rng: np.random.Generator,
    dirt: list[MarkerStroke] | list[LentilSet],
    look: tuple[Lighting, list[Distractor]],
    arm: str,
    table_height: float,
    kinematic_errors: RobotErrors,
) -> TableScene:
    if arm not in ICUB_ARMS:
        raise SimulationError(f"arm must be one of {ICUB_ARMS}, got {arm!r}")
    scene = TableScene(
        table=default_icub_table(table_height),
        dirt=tuple(dirt),
        distractors=tuple(look[1]),
        lighting=look[0],
        kinematic_errors=kinematic_errors,
        arm="right",
        seed=int(rng.integers(0, 2**31 - 1)),
    )
    return _mirror(scene) if arm == "left" else scene


def random_marker_scene(
    rng: np.random.Generator | int,
    arm: str = "right",
    table_height: float = -0.01,
    kinematic_errors: RobotErrors | None = None,
    settings: MarkerSettings = MarkerSettings(),
) -> TableScene:
    """A table with marker scribbles clustered in one spot in the arm's reach band.

    Each stroke is a Lissajous curve c + R_spot * rot(phi) (a sin(w1 t + p1), b sin(w2 t + p2)),
    t in [0, 2 pi], with frequencies w in [0.5, 1.5] and amplitudes a, b in [0.4, 1] R_spot / sqrt(2):
    smooth, and inside the spot (a^2 + b^2 <= R_spot^2) by construction.

    Args:
        rng: generator or seed.
        arm: ``"right"`` or ``"left"`` (the mirror image).
        table_height: table plane height h_t [m].
        kinematic_errors: the robot's errors; none by default.
        settings: stroke counts, sizes, colours, look.

    Returns:
        The scene, with a seed drawn from ``rng``.
    """
    gen = as_generator(rng)
    radius = float(gen.uniform(*settings.spot_radius))
    spot = _spot_center(gen, radius)
    t = np.linspace(0.0, 2.0 * np.pi, settings.samples)
    strokes = []
    for _ in range(int(gen.integers(settings.n_strokes[0], settings.n_strokes[1] + 1))):
        w1, w2 = gen.uniform(0.5, 1.5, 2)
        p1, p2 = gen.uniform(0.0, 2.0 * np.pi, 2)
        a, b = gen.uniform(0.4, 1.0, 2) * (radius / math.sqrt(2.0))  # a^2 + b^2 <= R^2: inside the spot
        phi = gen.uniform(0.0, np.pi)
        local = np.column_stack([a * np.sin(w1 * t + p1), b * np.sin(w2 * t + p2)])
        rot = np.array([[np.cos(phi), -np.sin(phi)], [np.sin(phi), np.cos(phi)]])
        points = spot + local @ rot.T
        color = settings.colors[int(gen.integers(len(settings.colors)))]
        width = float(gen.uniform(*settings.width))
        strokes.append(MarkerStroke(tuple(map(tuple, points.tolist())), width, color))
    look = _look(gen, settings.look)
    return _finish(gen, strokes, look, arm, table_height, kinematic_errors or RobotErrors())


def random_lentil_scene(
    rng: np.random.Generator | int,
    arm: str = "right",
    table_height: float = -0.01,
    kinematic_errors: RobotErrors | None = None,
    settings: LentilSettings = LentilSettings(),
) -> TableScene:
    """A table with one lentil cluster: an elliptical Gaussian blob in the arm's reach band.

    The blob's centre lies 2.5 sigma inside the band; its principal axes have random
    orientation and standard deviations from ``settings.blob_sigma``.

    Args:
        rng: generator or seed.
        arm: ``"right"`` or ``"left"`` (the mirror image).
        table_height: table plane height h_t [m].
        kinematic_errors: the robot's errors; none by default.
        settings: count, radius, blob size, colours, look.
    """
    gen = as_generator(rng)
    sigma = gen.uniform(*settings.blob_sigma, 2)
    center = _spot_center(gen, 2.5 * float(sigma.max()))
    count = int(gen.integers(settings.count[0], settings.count[1] + 1))
    phi = gen.uniform(0.0, np.pi)
    rot = np.array([[np.cos(phi), -np.sin(phi)], [np.sin(phi), np.cos(phi)]])
    centers = center + (gen.normal(size=(count, 2)) * sigma) @ rot.T
    (x0, x1), (y0, y1) = ICUB_REACH_X, ICUB_REACH_Y["right"]
    for _ in range(100):  # redraw the rare far outliers, so every lentil starts in reach
        out = (centers[:, 0] < x0) | (centers[:, 0] > x1) | (centers[:, 1] < y0) | (centers[:, 1] > y1)
        if not out.any():
            break
        centers[out] = center + (gen.normal(size=(int(out.sum()), 2)) * sigma) @ rot.T
    centers = np.clip(centers, [x0, y0], [x1, y1])
    lentils = LentilSet(
        tuple(map(tuple, centers.tolist())),
        float(gen.uniform(*settings.radius)),
        settings.colors[int(gen.integers(len(settings.colors)))],
    )
    look = _look(gen, settings.look)
    return _finish(gen, [lentils], look, arm, table_height, kinematic_errors or RobotErrors())


@dataclass(frozen=True)
class SweepSettings:
    """Sweep scene parameters.

    Attributes:
        shapes: object shapes to draw from.
        size: object extent range along each axis [m].
        colors: object palette.
        training_region: (x range, y range) of training starts [m].
        start_band: (x range, y range) that holds the training region and the
            extrapolation starts around it [m].
        dustpan: the dustpan, fixed over a data set as in paper 2.
        marker_size: side of the fiducial marker on the object [m].
        gain: lighting gain range.
    """

    shapes: tuple[str, ...] = ("disc", "box", "triangle")
    size: Range = (0.04, 0.07)
    colors: tuple[RGB, ...] = TRASH_COLORS
    training_region: tuple[Range, Range] = SWEEP_TRAINING_REGION
    start_band: tuple[Range, Range] = SWEEP_START_BAND
    dustpan: Dustpan = DEFAULT_DUSTPAN
    marker_size: float = 0.025
    gain: Range = (0.8, 1.2)

    def __post_init__(self) -> None:
        ws = KUKA_WORKSPACE
        _check_range("start_band x", self.start_band[0], *ws.reach_x)
        _check_range("start_band y", self.start_band[1], *ws.reach_y)
        _check_range("training_region x", self.training_region[0], *self.start_band[0])
        _check_range("training_region y", self.training_region[1], *self.start_band[1])
        _check_range("size", self.size, 0.01, 0.2)
        if not self.shapes or not self.colors:
            raise SimulationError("shapes and colors must not be empty")


def in_training_region(xy: FloatArray, settings: SweepSettings = SweepSettings()) -> NDArray[np.bool_]:
    """Which points (N, 2) [m] lie in the sweep training region, shape (N,)."""
    (x0, x1), (y0, y1) = settings.training_region
    x, y = np.asarray(xy)[..., 0], np.asarray(xy)[..., 1]
    return (x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)


def random_sweep_scene(
    rng: np.random.Generator | int,
    region: Literal["train", "test"] = "train",
    with_marker: bool = True,
    settings: SweepSettings = SweepSettings(),
) -> SweepScene:
    """A KUKA sweep scene with one trash object.

    Args:
        rng: generator or seed.
        region: ``"train"`` draws the start uniformly in the training region; ``"test"``
            draws it in the start band outside the training region (extrapolation).
        with_marker: put a fiducial marker on the object's centre (the TP-DMP teacher's
            task parameter).
        settings: shapes, sizes, colours, regions, dustpan.
    """
    gen = as_generator(rng)
    if region not in ("train", "test"):
        raise SimulationError(f"region must be 'train' or 'test', got {region!r}")
    box = settings.training_region if region == "train" else settings.start_band
    for _ in range(10_000):
        start = np.array([gen.uniform(*box[0]), gen.uniform(*box[1])])
        if region == "train" or not in_training_region(start[None], settings)[0]:
            break
    else:
        raise SimulationError("could not draw a start outside the training region; widen start_band")
    shape = settings.shapes[int(gen.integers(len(settings.shapes)))]
    size = gen.uniform(*settings.size, 2)
    if shape in ("disc", "star"):  # round: one diameter
        size[1] = size[0]
    trash = TrashObject(
        shape=shape,
        size=(float(size[0]), float(size[1])),
        position=(float(start[0]), float(start[1])),
        color=settings.colors[int(gen.integers(len(settings.colors)))],
        yaw=float(gen.uniform(-np.pi, np.pi)),
    )
    marker = (
        FiducialMarker(marker_id=0, size=min(settings.marker_size, 0.8 * float(size.min())))
        if with_marker
        else None
    )
    return SweepScene(
        trash=trash,
        dustpan=settings.dustpan,
        marker=marker,
        lighting=Lighting(gain=float(gen.uniform(*settings.gain))),
        seed=int(gen.integers(0, 2**31 - 1)),
    )
