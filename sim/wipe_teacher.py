"""Scripted demonstrators with human-like variability for the iCub table (paper 1, III-B).

Paper 1 learned from 659 kinesthetic demonstrations: a person moved the iCub's
arm to wipe marker scribbles off the table, or to drag lentils to the table's
bottom-right corner o. Two people never wipe a stain the same way, and the
paper blames most of its 7 cm test error on that spread. These teachers make
the same kind of demonstrations from a scene:

- :func:`marker_wipe`: back-and-forth strokes that cover the stain. The strokes
  run along a direction near the stain's long axis; their number, the overlap of
  neighbouring strokes, how far each overshoots the stain, which end and side the
  hand starts from, the speed profile and the hand's jitter are random.
- :func:`lentil_drag`: a drag from behind the cluster toward corner o, in one
  stroke or, for a wide cluster (and at random), two side by side joined by a
  return loop that passes beside the cluster. Lentils already in the corner are
  left there: a later drag goes for the others.

**Timing.** Each path is time-parameterised as a hand moves: the speed follows
the two-thirds power law of human drawing, v = v0 (kappa_0 / kappa)^(1/3) for
curvature kappa above kappa_0 = 1 / (5 cm) (so the hand slows in the turns),
times a slow random modulation, with a ramp up from rest at the start and down
at the end. The result is sampled at 200 instants uniform in time, as paper 1
resizes its recordings, so the sample spacing carries the speed profile.

**Variability.** One number, :attr:`TeacherConfig.variability`, scales every
random choice: 0 gives the nominal, deterministic demonstration of a scene
(strokes along its long axis, the fewest strokes that cover it, mid-range
overlap and speed, no jitter); 1 (the default) gives human-like spread, under
which a second teacher sample on the same scene differs from the first by a few
centimetres in mean point distance: 4.7 cm on average over 20 marker scenes, 2.3 to
6.5 cm per scene (``tests/test_wipe_teacher.py`` measures it).

Every path lies in the arm's reach band (``tableclean.robots.icub``), 3 mm inside
its edges, in metres in frame O on the table plane.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import gaussian_filter1d

from tableclean.errors import SimulationError
from tableclean.robots.icub import ICUB_REACH_X, ICUB_REACH_Y
from tableclean.sim.cleaning_physics import SpongeConfig
from tableclean.sim.scene import TableScene

FloatArray = NDArray[np.float64]
Range = tuple[float, float]

#: Samples per demonstration: paper 1 resizes every recorded hand path to 200 points.
TEACHER_POINTS = 200
#: Distance kept from the reach band's edges [m]: the tracker clips beyond the band.
REACH_MARGIN = 0.003
#: A lentil drag stops with the lentils it pushes this far inside the table's edge [m]: about
#: the hand's execution error (1.5-1.7 cm measured with the scenes' kinematic errors, which G
#: does not remove from the hand).
LENTIL_EDGE_MARGIN = 0.015
#: Lentils this near corner o [m] are in the corner already: a drag gathers the others.
GATHERED_RADIUS = 0.05
#: Fewest lentils outside :data:`GATHERED_RADIUS` that a drag goes for; with fewer it drags all.
MIN_TO_GATHER = 3
#: Arc-length spacing of the dense path before time sampling [m]: 2 mm, far under a stroke's turn.
DENSE_SPACING = 0.002
#: Below this radius of curvature [m] the two-thirds power law slows the hand; 5 cm, a wipe's turn.
FULL_SPEED_RADIUS = 0.05
#: Slowest speed in a turn, as a fraction of the stroke speed; a hand never quite stops in a wipe.
MIN_SPEED_FRACTION = 0.3
#: Arc length over which the hand speeds up from rest and slows down at the end [m].
RAMP_LENGTH = 0.03


@dataclass(frozen=True)
class TeacherConfig:
    """The teacher's style and its variability.

    Attributes:
        variability: scale of every random choice, in [0, 3]; 0 is the nominal demonstration,
            1 (default) human-like: a second sample on a scene differs by a few cm.
        sponge_width: swath of the sponge across the motion [m]; the physics' sponge length (6 cm).
        sponge_depth: sponge size along the motion [m]; the physics' sponge depth (4 cm).
        speed: range of the mean stroke speed [m/s]; 10-18 cm/s is a calm human wipe.
        speed_modulation: amplitude of the slow speed modulation at variability 1 (fraction).
        corner_radius: radius the hand rounds the stroke ends with [m].
        jitter: standard deviation of the hand's smooth jitter at variability 1 [m].
        jitter_smoothing: time scale of the jitter, in samples of the 200 (Gaussian sigma).
        direction_spread: standard deviation of the stroke direction from the stain's long
            axis at variability 1 [rad]; 30 deg.
        overlap: range of the overlap of neighbouring marker strokes, as a fraction of the
            swath; the nominal is its middle.
        overshoot: marker strokes pass this far beyond the stain at each end [m], plus up to
            ``overshoot_spread`` more at random.
        overshoot_spread: the random extra overshoot at variability 1 [m].
        extra_strokes: up to this many marker strokes beyond the fewest that cover the stain,
            at variability 1.
        reverse_probability: chance, at variability 1, of starting from the other end and of
            stepping toward the other side (each drawn on its own).
        behind: the lentil drag starts with the sponge's leading edge this far behind the
            cluster [m], plus up to ``behind_spread`` more.
        behind_spread: the random extra at variability 1 [m].
        lentil_shortfall: the lentil drag stops up to this much short of its end at random,
            at variability 1 [m]. It only ever shortens the drag, so its mean (half of it)
            is a bias that a planner regressing to the demos' mean learns; 0 is a teacher
            who always drags to the end and still varies in everything else.
        two_stroke_probability: chance, at variability 1, that a narrow lentil cluster is
            dragged in two strokes (a cluster wider than the swath always is).
        lentil_strokes: most strokes in one lentil drag: 2, or 1 for a teacher with a habit
            who always drags in one stroke, the swath of the cluster that holds the most (a
            planner that regresses to the demos' mean can follow it; one of one-stroke and
            two-stroke drags at random averages into neither).
        fixed_axis_sign: point the stain's long axis to +x of frame O before the random
            spread, so every wipe starts at the stain's end of lesser x (the reverse draw
            aside). False (default) keeps the sign the SVD gives, which the stain's shape does
            not decide: across scenes it starts at either end, as if at random, and a planner
            that regresses to the demos' mean averages the two into a short stroke at the
            stain's centre.
        gathered_to_corner: a drag whose lentils' centroid already lies nearer corner o than
            its aim (the hand's stop, :func:`lentil_drag`) heads for o (default). False is
            the teacher of the shipped data sets: it headed for the aim, which then lies
            behind the lentils, and dragged a pile in the corner out across the table (a pile
            whose centroid lay 3.6 cm from o ended 21 cm from it).
    """

    variability: float = 1.0
    sponge_width: float = SpongeConfig().length
    sponge_depth: float = SpongeConfig().depth
    speed: Range = (0.10, 0.18)
    speed_modulation: float = 0.15
    corner_radius: float = 0.012
    jitter: float = 0.002
    jitter_smoothing: float = 4.0
    direction_spread: float = math.radians(30.0)
    overlap: Range = (0.2, 0.5)
    overshoot: float = 0.015
    overshoot_spread: float = 0.02
    extra_strokes: int = 2
    reverse_probability: float = 0.5
    behind: float = 0.015
    behind_spread: float = 0.02
    lentil_shortfall: float = 0.02
    two_stroke_probability: float = 0.3
    lentil_strokes: int = 2
    fixed_axis_sign: bool = False
    gathered_to_corner: bool = True

    def __post_init__(self) -> None:
        positive = ("sponge_width", "sponge_depth", "corner_radius", "jitter_smoothing")
        non_negative = (
            "speed_modulation",
            "jitter",
            "direction_spread",
            "overshoot",
            "overshoot_spread",
            "behind",
            "behind_spread",
            "lentil_shortfall",
        )
        for name in positive + non_negative:
            value = float(getattr(self, name))
            if not math.isfinite(value) or value < 0 or (name in positive and value == 0):
                bound = "> 0" if name in positive else ">= 0"
                raise SimulationError(f"TeacherConfig.{name} must be finite and {bound}, got {value!r}")
        if not (math.isfinite(self.variability) and 0.0 <= self.variability <= 3.0):
            raise SimulationError(f"TeacherConfig.variability must be in [0, 3], got {self.variability!r}")
        if not 0.02 <= self.speed[0] <= self.speed[1] <= 0.5:
            raise SimulationError(
                f"TeacherConfig.speed must be 0.02 <= low <= high <= 0.5 m/s, got {self.speed}"
            )
        if not 0.0 <= self.overlap[0] <= self.overlap[1] < 0.9:
            raise SimulationError(f"TeacherConfig.overlap must be 0 <= low <= high < 0.9, got {self.overlap}")
        if self.speed_modulation >= 0.5 or self.sponge_width > 0.2 or self.sponge_depth > 0.2:
            raise SimulationError(
                "TeacherConfig: speed_modulation must be < 0.5 and the sponge at most 20 cm; got "
                f"{self.speed_modulation}, {self.sponge_width} m, {self.sponge_depth} m"
            )
        if not 0 <= self.extra_strokes <= 10:
            raise SimulationError(f"TeacherConfig.extra_strokes must be in [0, 10], got {self.extra_strokes}")
        if self.lentil_shortfall > 0.1:
            raise SimulationError(
                f"TeacherConfig.lentil_shortfall must be at most 0.1 m, got {self.lentil_shortfall!r}"
            )
        if self.lentil_strokes not in (1, 2):
            raise SimulationError(f"TeacherConfig.lentil_strokes must be 1 or 2, got {self.lentil_strokes!r}")
        for name in ("reverse_probability", "two_stroke_probability"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise SimulationError(f"TeacherConfig.{name} must be in [0, 1], got {getattr(self, name)}")


class TeacherPath(NamedTuple):
    """One scripted demonstration, before the robot executes it.

    Attributes:
        points: (200, 2) hand path (x, y) on the table in frame O [m], at instants uniform in time.
        duration: time from the first to the last point [s].
        strokes: number of strokes (marker: back-and-forth strokes; lentils: drags).
        direction: angle of the strokes from the root x axis [rad] (marker: the stroke axis;
            lentils: the drag direction).
    """

    points: FloatArray
    duration: float
    strokes: int
    direction: float


def reach_band(arm: str) -> tuple[Range, Range]:
    """(x range, y range) [m] the ``arm``'s sponge reaches on the table, :data:`REACH_MARGIN` inside."""
    if arm not in ICUB_REACH_Y:
        raise SimulationError(f"arm must be one of {', '.join(ICUB_REACH_Y)}, got {arm!r}")
    (x0, x1), (y0, y1) = ICUB_REACH_X, ICUB_REACH_Y[arm]
    m = REACH_MARGIN
    return (x0 + m, x1 - m), (y0 + m, y1 - m)


def _axes(angle: float) -> tuple[FloatArray, FloatArray]:
    """Unit vectors along ``angle`` [rad] and 90 deg to its left, (2,) each."""
    e_u = np.array([math.cos(angle), math.sin(angle)])
    return e_u, np.array([-e_u[1], e_u[0]])


def _time_parameterise(
    waypoints: FloatArray, rng: np.random.Generator, config: TeacherConfig, band: tuple[Range, Range]
) -> tuple[FloatArray, float]:
    """The waypoints' polyline, rounded, timed as a hand moves it, sampled at 200 instants.

    Returns:
        (200, 2) points [m] and the duration [s].
    """
    var = config.variability
    (x0, x1), (y0, y1) = band
    lo, hi = np.array([x0, y0]), np.array([x1, y1])
    pts = np.clip(waypoints, lo, hi)
    seg = np.hypot(*np.diff(pts, axis=0).T)
    keep = np.concatenate([[True], seg > 1e-9])
    pts, seg = pts[keep], seg[keep[1:]]
    if len(pts) < 2:
        raise SimulationError("the teacher's path has no extent; the dirt lies outside the reach band")
    s_way = np.concatenate([[0.0], np.cumsum(seg)])
    s = np.linspace(0.0, s_way[-1], max(8, math.ceil(s_way[-1] / DENSE_SPACING) + 1))
    dense = np.column_stack([np.interp(s, s_way, pts[:, 0]), np.interp(s, s_way, pts[:, 1])])
    # Round the corners: a Gaussian of sigma = corner radius along the arc (ends held in place).
    dense = gaussian_filter1d(dense, config.corner_radius / (s[1] - s[0]), axis=0, mode="nearest")
    d1 = np.gradient(dense, s, axis=0)
    d2 = np.gradient(d1, s, axis=0)
    speed_sq = np.maximum((d1**2).sum(axis=1), 1e-12)
    curvature = np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) / speed_sq**1.5
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(dense, axis=0).T))])
    length = float(arc[-1])
    # two-thirds power law: v ~ kappa^(-1/3) in the turns, full speed on radii above 5 cm
    shape = np.clip((1.0 / (FULL_SPEED_RADIUS * np.maximum(curvature, 1e-9))) ** (1.0 / 3.0), 0.0, 1.0)
    shape = np.maximum(shape, MIN_SPEED_FRACTION)
    wave = rng.uniform(0.5, 2.0), rng.uniform(0.0, 2.0 * math.pi)
    shape = shape * (
        1.0 + config.speed_modulation * var * np.sin(2 * math.pi * wave[0] * arc / length + wave[1])
    )
    ramp = np.clip(np.minimum(arc, length - arc) / RAMP_LENGTH, 0.0, 1.0)
    shape = shape * np.maximum(np.sin(0.5 * math.pi * ramp), 0.15)
    mid = 0.5 * (config.speed[0] + config.speed[1])
    half = 0.5 * (config.speed[1] - config.speed[0]) * min(var, 1.0)
    v0 = rng.uniform(mid - half, mid + half) if half > 0 else mid
    velocity = v0 * shape / float(np.mean(shape))
    dt = np.diff(arc) / (0.5 * (velocity[1:] + velocity[:-1]))
    t = np.concatenate([[0.0], np.cumsum(dt)])
    duration = float(t[-1])
    tk = np.linspace(0.0, duration, TEACHER_POINTS)
    out = np.column_stack([np.interp(tk, t, dense[:, 0]), np.interp(tk, t, dense[:, 1])])
    if config.jitter > 0 and var > 0:
        noise = gaussian_filter1d(rng.normal(size=(TEACHER_POINTS, 2)), config.jitter_smoothing, axis=0)
        noise *= config.jitter * var / max(float(noise.std()), 1e-12)
        out = out + noise
    return np.clip(out, lo, hi), duration


def _check_scene(scene: TableScene) -> None:
    if not isinstance(scene, TableScene):
        raise SimulationError(f"the iCub teachers need a TableScene, got {type(scene).__name__}")


def marker_wipe(
    scene: TableScene, rng: np.random.Generator, config: TeacherConfig = TeacherConfig()
) -> TeacherPath:
    """Back-and-forth strokes that cover the scene's marker stain.

    The stain's long axis (the principal axis of all stroke vertices, pointed to +x
    with ``config.fixed_axis_sign``) plus a random angle (``direction_spread``) gives
    the stroke axis u; across it (v) the strokes are spaced by swath x (1 - overlap),
    the outer ones a quarter swath inside the stain's edges, so the swath covers the edge.
    Each stroke spans the stain along u plus the overshoot at both ends; the hand turns at
    the ends (rounded corners).

    Args:
        scene: a table scene with at least one marker stroke.
        rng: the random source; seed it for a reproducible demonstration.
        config: the teacher's style and variability.

    Returns:
        The timed 200-point path in the arm's reach band.

    Raises:
        SimulationError: the scene has no marker stroke.
    """
    _check_scene(scene)
    if not scene.strokes:
        raise SimulationError("marker_wipe needs a scene with marker strokes; this one has none")
    var = config.variability
    pts = np.vstack([s.points_array() for s in scene.strokes])
    pad = max(s.width for s in scene.strokes) / 2
    centre = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
    _, _, vt = np.linalg.svd(pts - pts.mean(axis=0), full_matrices=False)
    axis = -vt[0] if config.fixed_axis_sign and vt[0, 0] < 0 else vt[0]
    angle = math.atan2(axis[1], axis[0]) + rng.normal(0.0, config.direction_spread * var)
    if rng.random() < config.reverse_probability * min(var, 1.0):
        angle += math.pi  # start from the other end
    e_u, e_v = _axes(angle)
    if rng.random() < config.reverse_probability * min(var, 1.0):
        e_v = -e_v  # step toward the other side
    u, v = (pts - centre) @ e_u, (pts - centre) @ e_v
    u_lo, u_hi = float(u.min()) - pad, float(u.max()) + pad
    v_lo, v_hi = float(v.min()) - pad, float(v.max()) + pad

    width = config.sponge_width
    mid_overlap = 0.5 * (config.overlap[0] + config.overlap[1])
    half_overlap = 0.5 * (config.overlap[1] - config.overlap[0]) * min(var, 1.0)
    overlap = (
        rng.uniform(mid_overlap - half_overlap, mid_overlap + half_overlap) if half_overlap else mid_overlap
    )
    first, last = v_lo + width / 4, v_hi - width / 4
    span = max(last - first, 0.0)
    needed = max(2, math.ceil(span / (width * (1.0 - overlap)) - 1e-9) + 1)
    extra = int(rng.integers(0, round(config.extra_strokes * var) + 1))
    count = needed + extra
    if last < first:  # a stain narrower than half the swath: strokes around its middle line
        first = last = 0.5 * (v_lo + v_hi)
    lines = np.linspace(first, last, count)
    waypoints = []
    for k, line in enumerate(lines):
        a = u_lo - config.overshoot - rng.uniform(0.0, config.overshoot_spread * var)
        b = u_hi + config.overshoot + rng.uniform(0.0, config.overshoot_spread * var)
        ends = (a, b) if k % 2 == 0 else (b, a)
        waypoints += [centre + ends[0] * e_u + line * e_v, centre + ends[1] * e_u + line * e_v]
    points, duration = _time_parameterise(np.array(waypoints), rng, config, reach_band(scene.arm))
    return TeacherPath(points, duration, count, float(math.atan2(e_u[1], e_u[0])))


def lentil_drag(
    scene: TableScene, rng: np.random.Generator, config: TeacherConfig = TeacherConfig()
) -> TeacherPath:
    """A drag of the scene's lentils toward corner o, in one or two strokes.

    The drag goes for the lentils farther than :data:`GATHERED_RADIUS` from corner o
    (:attr:`TableScene.corner_o`); those nearer are in the corner already and are left
    there (all are dragged if fewer than :data:`MIN_TO_GATHER` lie farther). Of those, it
    takes the ones across 1.5 swaths (what two strokes sweep) that lie farthest from o in
    sum; any others wait for the next repetition. The drag runs from behind them (the
    sponge's leading edge ``behind`` beyond their rear) through their centroid c toward
    where the hand stops when it has brought the lentils into the corner (the aim): o moved
    inside the table by the lentils' lead on the sponge plus :data:`LENTIL_EDGE_MARGIN`; if
    their centroid is nearer o than the aim already, toward o
    (:attr:`TeacherConfig.gathered_to_corner`). Each
    stroke ends where it leaves the reach band, or earlier, where the lentils ahead of the
    middle half of the sponge come within :data:`LENTIL_EDGE_MARGIN` of the table's edge
    (lentils at the sponge's outer quarters may still fall off a corner). A cluster wider
    than 80 % of the swath, and at random a narrower one, is dragged in two side-by-side
    strokes a half swath apart; between them the hand loops back beside the cluster,
    outside its extent, on the side where the loop keeps the lentils on the table. If
    neither side has room, one stroke sweeps the swath-wide band that holds the most.

    Args:
        scene: a table scene with at least one lentil set.
        rng: the random source; seed it for a reproducible demonstration.
        config: the teacher's style and variability.

    Returns:
        The timed 200-point path in the arm's reach band.

    Raises:
        SimulationError: the scene has no lentils.
    """
    _check_scene(scene)
    if not scene.lentil_sets:
        raise SimulationError("lentil_drag needs a scene with lentils; this one has none")
    var = config.variability
    centers = np.vstack([s.centers_array() for s in scene.lentil_sets])
    radius = max(s.radius for s in scene.lentil_sets)
    # The pushed lentils ride a half sponge depth (plus their radius) ahead of the hand: stop
    # with them LENTIL_EDGE_MARGIN inside the table, or they fall off its edge. The hand aims
    # at where it stops when it brings them into corner o: o moved that far inside.
    lead = config.sponge_depth / 2 + radius
    (x0, x1), (y0, y1) = scene.table.x_range, scene.table.y_range
    m = LENTIL_EDGE_MARGIN
    table_in = ((x0 + m, x1 - m), (y0 + m, y1 - m))
    o = np.asarray(scene.corner_o, dtype=float)
    inward = np.array([-1.0 if o[0] >= (x0 + x1) / 2 else 1.0, -1.0 if o[1] >= (y0 + y1) / 2 else 1.0])
    aim = o + inward * (m + lead)
    # Lentils in the corner already are left there; the drag goes for the others, and of
    # those for the ones its two strokes can sweep (1.5 swaths across), weighted by how far
    # each lies from o. The rest are left for the next repetition.
    far_from_o = np.linalg.norm(centers - o, axis=1)
    far = far_from_o > GATHERED_RADIUS
    if np.count_nonzero(far) >= MIN_TO_GATHER:
        centers, far_from_o = centers[far], far_from_o[far]
    turn = rng.normal(0.0, 0.25 * config.direction_spread * var)
    aim_from_o = float(np.linalg.norm(aim - o))

    def heading(c: FloatArray) -> float:
        # lentils nearer o than the aim: toward the aim would be away from the corner
        gathered = config.gathered_to_corner and float(np.linalg.norm(c - o)) < aim_from_o
        target = o if gathered else aim
        return math.atan2(target[1] - c[1], target[0] - c[0]) + turn

    c = centers.mean(axis=0)
    e_u, e_v = _axes(heading(c))
    swept = _densest_window((centers - c) @ e_v, far_from_o, 1.5 * config.sponge_width)
    centers, weight = centers[swept], far_from_o[swept]
    c = centers.mean(axis=0)
    angle = heading(c)
    e_u, e_v = _axes(angle)
    u, v = (centers - c) @ e_u, (centers - c) @ e_v
    band = reach_band(scene.arm)
    start = float(u.min()) - radius - config.sponge_depth / 2 - config.behind
    start -= rng.uniform(0.0, config.behind_spread * var)
    shortfall = rng.uniform(0.0, config.lentil_shortfall * var)

    def at(a: float, b: float) -> FloatArray:
        return c + a * e_u + b * e_v

    v_lo, v_hi = float(v.min()) - radius, float(v.max()) + radius
    width = config.sponge_width

    def lane_end(b: float) -> float:
        """Where the lane b ends: at the band's edge, or with the lentils ahead of the sponge's
        middle half (as far as the cluster reaches across it) at the table's."""
        across = np.clip([v_lo, b, v_hi], b - width / 4, b + width / 4)
        ahead = min(_exit_distance(at(lead, s), e_u, table_in) for s in across)
        end = min(_exit_distance(at(0.0, b), e_u, band), ahead)
        return max(end - shortfall, start + config.sponge_depth / 2)  # at the edge already: a nudge

    # The loop back between two strokes moves the sponge sideways and back, so it keeps the
    # lentils' lead (plus the margin) from every edge of the table.
    lo = [max(b[0], t[0] + lead) for b, t in zip(band, table_in, strict=True)]
    hi = [min(b[1], t[1] - lead) for b, t in zip(band, table_in, strict=True)]

    def fits(point: FloatArray) -> bool:
        return bool(np.all(point >= lo) and np.all(point <= hi))

    two = (v_hi - v_lo) > 0.8 * width or rng.random() < config.two_stroke_probability * min(var, 1.0)
    two = two and config.lentil_strokes == 2
    nudge = rng.normal(0.0, 0.005 * var)
    v_mid = 0.5 * (v_lo + v_hi) + nudge
    # One stroke sweeps the swath-wide band of the cluster that holds the most (all of a narrow one).
    one = _densest_window(v, weight, width - 2 * radius)
    v_one = 0.5 * (float(v[one].min()) + float(v[one].max())) + nudge
    waypoints = [at(start, v_one), at(lane_end(v_one), v_one)]
    if two:
        drawn = 1.0 if rng.random() < 0.5 or var == 0 else -1.0
        for side in (drawn, -drawn):  # the loop goes round the side where it fits on the table
            first, second = v_mid - side * width / 4, v_mid + side * width / 4
            outside = (v_hi if side > 0 else v_lo) + side * (width / 2 + 0.01)
            end_first = lane_end(first)
            loop = [at(end_first - config.sponge_depth, outside), at(start, outside)]
            if all(fits(point) for point in loop):
                waypoints = [at(start, first), at(end_first, first), *loop]
                waypoints += [at(start, second), at(lane_end(second), second)]
                break
        else:
            two = False  # no room for the loop: one stroke
    points, duration = _time_parameterise(np.array(waypoints), rng, config, band)
    return TeacherPath(points, duration, 2 if two else 1, float(angle))


def _densest_window(v: FloatArray, weight: FloatArray, width: float) -> NDArray[np.bool_]:
    """Mask of the points whose coordinates ``v`` lie in the ``width``-wide window of most ``weight``."""
    order = np.argsort(v)
    vs, cum = v[order], np.concatenate([[0.0], np.cumsum(weight[order])])
    ends = np.searchsorted(vs, vs + width, side="right")
    best = int(np.argmax(cum[ends] - cum[: len(vs)]))
    return (v >= vs[best]) & (v <= vs[best] + width)


def _exit_distance(origin: FloatArray, direction: FloatArray, band: tuple[Range, Range]) -> float:
    """Distance [m] along ``direction`` from ``origin`` to where the line leaves the band;
    negative when ``origin`` lies beyond the band's far side."""
    t = math.inf
    for axis, (lo, hi) in enumerate(band):
        d = float(direction[axis])
        if d > 1e-12:
            t = min(t, (hi - origin[axis]) / d)
        elif d < -1e-12:
            t = min(t, (lo - origin[axis]) / d)
    return t


def demonstrate(
    scene: TableScene, rng: np.random.Generator, config: TeacherConfig = TeacherConfig()
) -> TeacherPath:
    """The demonstration a scene asks for: :func:`lentil_drag` with lentils, else :func:`marker_wipe`."""
    _check_scene(scene)
    return lentil_drag(scene, rng, config) if scene.lentil_sets else marker_wipe(scene, rng, config)
