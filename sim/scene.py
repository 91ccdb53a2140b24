"""The scene description: what lies on the table, as versioned JSON and the same dataclasses.

Two kinds of scene share one file format:

- :class:`TableScene` (``"kind": "icub_table"``): the iCub's table with dirt
  (marker strokes and lentil sets), distractors, lighting, the robot's
  kinematic errors and a seed (paper 1).
- :class:`SweepScene` (``"kind": "kuka_sweep"``): the KUKA's table with the
  trash object, the dustpan, an optional fiducial marker on the object, the
  external camera and lighting (paper 2).

Units are SI: metres in the robot's root frame on the table plane, radians,
RGB colours as integers 0-255. Every value is checked where it enters, in the
dataclass constructors and in :func:`scene_from_dict` (which also refuses
unknown and missing fields). A failure raises :class:`~tableclean.errors.SceneError`
whose ``field`` is the path of the bad value, for example ``dirt[2].points[5]``.

The JSON layout is the dataclasses' fields, nested, with ``schema_version``
and ``kind`` at the top and ``kind`` in each dirt item (``"marker"`` or
``"lentils"``). :func:`save_scene` writes it atomically; :func:`load_scene`
refuses a file of another ``schema_version``.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager, nullcontext
from dataclasses import MISSING, dataclass, field, fields
from pathlib import Path
from typing import Any, Literal, TypeVar

import numpy as np
from numpy.typing import NDArray

from tableclean.errors import SceneError, SceneVersionError
from tableclean.robots.icub import ICUB_TABLE_X, ICUB_TABLE_Y
from tableclean.vision.atomic_files import write_text_atomic

FloatArray = NDArray[np.float64]
Point2 = tuple[float, float]
Point3 = tuple[float, float, float]
RGB = tuple[int, int, int]

#: Version of the JSON layout; files of any other version are refused.
SCHEMA_VERSION = 1
#: Largest distance of any point from the root frame origin [m]; both tables lie within 1 m.
MAX_COORDINATE = 2.0
#: Largest encoder offset a scene may hold [rad]: 10 deg, beyond a calibration error.
MAX_JOINT_OFFSET = math.radians(10.0)
#: Allowed focal-length scale factors: +-20 %, beyond a calibration error.
FOCAL_SCALE_RANGE = (0.8, 1.2)
#: Largest principal-point shift [px] at 320 x 240.
MAX_PRINCIPAL_SHIFT = 30.0
#: Dirt points may lie this far outside the table rectangle [m] (a stroke drawn to the edge).
TABLE_EDGE_TOLERANCE = 1e-3

_JOINT_NAME = re.compile(r"^[a-z][a-z0-9_]*$")
_T = TypeVar("_T")


# --------------------------------------------------------------------------- checks


@contextmanager
def _within(prefix: str) -> Iterator[None]:
    """Prefix the field path of any :class:`SceneError` raised inside with ``prefix``."""
    try:
        yield
    except SceneError as err:
        if isinstance(err, SceneVersionError):
            raise
        inner = err.field
        joined = (
            prefix if not inner else (f"{prefix}{inner}" if inner.startswith("[") else f"{prefix}.{inner}")
        )
        raise SceneError(joined, err.problem) from None


def _is_number(value: object) -> bool:
    return isinstance(value, int | float | np.integer | np.floating) and not isinstance(
        value, bool | np.bool_
    )


def _float(value: object, name: str, lo: float = -math.inf, hi: float = math.inf, unit: str = "") -> float:
    """A finite float in [lo, hi], or a SceneError naming ``name``."""
    if not _is_number(value):
        raise SceneError(
            name, f"expected a number{unit and ' in ' + unit}, got {type(value).__name__} {value!r}"
        )
    number = float(value)  # type: ignore[arg-type]
    if not math.isfinite(number) or not lo <= number <= hi:
        raise SceneError(name, f"expected a finite value in [{lo:g}, {hi:g}] {unit}, got {number!r}".rstrip())
    return number


def _int(value: object, name: str, lo: int, hi: int) -> int:
    if not isinstance(value, int | np.integer) or isinstance(value, bool | np.bool_):
        raise SceneError(name, f"expected an integer, got {type(value).__name__} {value!r}")
    if not lo <= int(value) <= hi:
        raise SceneError(name, f"expected an integer in [{lo}, {hi}], got {int(value)}")
    return int(value)


def _sequence(value: object, name: str) -> Sequence[Any]:
    if isinstance(value, np.ndarray):
        return list(value)
    if not isinstance(value, list | tuple):
        raise SceneError(name, f"expected a list, got {type(value).__name__} {value!r}")
    return value


def _vector(value: object, name: str, n: int, lo: float, hi: float, unit: str) -> tuple[float, ...]:
    items = _sequence(value, name)
    if len(items) != n:
        raise SceneError(name, f"expected {n} numbers {unit}, got {len(items)}")
    return tuple(_float(v, f"{name}[{i}]", lo, hi, unit) for i, v in enumerate(items))


def _point2(value: object, name: str) -> Point2:
    """An (x, y) point within MAX_COORDINATE of the origin [m]."""
    x, y = _vector(value, name, 2, -math.inf, math.inf, "[m]")
    if math.hypot(x, y) > MAX_COORDINATE:
        raise SceneError(
            name,
            f"point ({x:g}, {y:g}) m is {math.hypot(x, y):.2f} m from the root frame; expected within "
            f"{MAX_COORDINATE:g} m (the units are metres)",
        )
    return (x, y)


def _point3(value: object, name: str) -> Point3:
    x, y, z = _vector(value, name, 3, -MAX_COORDINATE, MAX_COORDINATE, "[m]")
    return (x, y, z)


def _points(value: object, name: str, min_count: int) -> tuple[Point2, ...]:
    items = _sequence(value, name)
    if len(items) < min_count:
        raise SceneError(name, f"expected at least {min_count} points, got {len(items)}")
    return tuple(_point2(p, f"{name}[{i}]") for i, p in enumerate(items))


def _rgb(value: object, name: str) -> RGB:
    items = _sequence(value, name)
    if len(items) != 3:
        raise SceneError(name, f"expected an RGB triple of integers 0-255, got {len(items)} values")
    r, g, b = (_int(v, f"{name}[{i}]", 0, 255) for i, v in enumerate(items))
    return (r, g, b)


def _choice(value: object, name: str, allowed: Sequence[str]) -> str:
    if not isinstance(value, str) or value not in allowed:
        raise SceneError(name, f"expected one of {', '.join(map(repr, allowed))}, got {value!r}")
    return value


def _set(obj: object, name: str, value: object) -> None:
    object.__setattr__(obj, name, value)


def _on_table(points: Sequence[Point2], table: Table, name: str, indexed: bool = True) -> None:
    (x0, x1), (y0, y1) = table.x_range, table.y_range
    tol = TABLE_EDGE_TOLERANCE
    for i, (x, y) in enumerate(points):
        if not (x0 - tol <= x <= x1 + tol and y0 - tol <= y <= y1 + tol):
            raise SceneError(
                f"{name}[{i}]" if indexed else name,
                f"point ({x:g}, {y:g}) m lies off the table x in [{x0:g}, {x1:g}], y in [{y0:g}, {y1:g}] m",
            )


# --------------------------------------------------------------------------- parts


@dataclass(frozen=True)
class Lighting:
    """Scene illumination, applied to the rendered colours as ``gain * tint * rgb``.

    Attributes:
        gain: overall intensity factor, in [0.2, 3].
        tint: (3,) per-channel RGB factors, each in [0, 2]; (1, 1, 1) is white light.
    """

    gain: float = 1.0
    tint: Point3 = (1.0, 1.0, 1.0)

    def __post_init__(self) -> None:
        _set(self, "gain", _float(self.gain, "gain", 0.2, 3.0))
        _set(self, "tint", _vector(self.tint, "tint", 3, 0.0, 2.0, ""))


@dataclass(frozen=True)
class Table:
    """A horizontal rectangular table top, axis-aligned in the root frame.

    Attributes:
        height: table plane z = h_t in the root frame [m], in [-0.5, 0.5].
        center: (x, y) of the rectangle's centre [m].
        size: (extent along x, extent along y) [m], each in [0.1, 2].
        color: RGB of the table top, 0-255.
    """

    height: float
    center: Point2
    size: Point2
    color: RGB = (235, 235, 228)

    def __post_init__(self) -> None:
        _set(self, "height", _float(self.height, "height", -0.5, 0.5, "[m]"))
        _set(self, "center", _point2(self.center, "center"))
        _set(self, "size", _vector(self.size, "size", 2, 0.1, 2.0, "[m]"))
        _set(self, "color", _rgb(self.color, "color"))

    @property
    def x_range(self) -> Point2:
        """(x_min, x_max) of the table rectangle [m]."""
        return (self.center[0] - self.size[0] / 2, self.center[0] + self.size[0] / 2)

    @property
    def y_range(self) -> Point2:
        """(y_min, y_max) of the table rectangle [m]."""
        return (self.center[1] - self.size[1] / 2, self.center[1] + self.size[1] / 2)

    def contains(self, xy: FloatArray) -> NDArray[np.bool_]:
        """Which points (N, 2) [m] lie on the table rectangle, shape (N,)."""
        (x0, x1), (y0, y1) = self.x_range, self.y_range
        x, y = xy[..., 0], xy[..., 1]
        return (x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)


@dataclass(frozen=True)
class MarkerStroke:
    """A marker scribble: a polyline of ink on the table.

    Attributes:
        points: (N, 2) polyline vertices (x, y) [m], N >= 2.
        width: stroke width [m], in [0.5 mm, 3 cm].
        color: ink RGB, 0-255.
    """

    points: tuple[Point2, ...]
    width: float
    color: RGB
    kind: Literal["marker"] = "marker"

    def __post_init__(self) -> None:
        _set(self, "points", _points(self.points, "points", 2))
        _set(self, "width", _float(self.width, "width", 5e-4, 0.03, "[m]"))
        _set(self, "color", _rgb(self.color, "color"))
        _choice(self.kind, "kind", ("marker",))

    def points_array(self) -> FloatArray:
        """The polyline as an (N, 2) array [m]."""
        return np.asarray(self.points, dtype=float)


@dataclass(frozen=True)
class LentilSet:
    """A cluster of lentils: equal discs lying on the table.

    Attributes:
        centers: (N, 2) particle centres (x, y) [m], N >= 1.
        radius: particle radius [m], in [1 mm, 1 cm] (lentils: 3-4 mm).
        color: RGB of the lentils, 0-255.
    """

    centers: tuple[Point2, ...]
    radius: float
    color: RGB
    kind: Literal["lentils"] = "lentils"

    def __post_init__(self) -> None:
        _set(self, "centers", _points(self.centers, "centers", 1))
        _set(self, "radius", _float(self.radius, "radius", 1e-3, 0.01, "[m]"))
        _set(self, "color", _rgb(self.color, "color"))
        _choice(self.kind, "kind", ("lentils",))

    def centers_array(self) -> FloatArray:
        """The particle centres as an (N, 2) array [m]."""
        return np.asarray(self.centers, dtype=float)


Dirt = MarkerStroke | LentilSet

DISTRACTOR_SHAPES = ("rectangle", "ellipse")


@dataclass(frozen=True)
class Distractor:
    """A flat coloured patch on the table plane that is not dirt.

    On the table it is, say, an eraser; beyond the table's edge (but in the
    camera's view) it is, say, a person's red shirt.

    Attributes:
        shape: ``"rectangle"`` or ``"ellipse"``.
        center: (x, y) of its centre [m].
        size: (length along its own x axis, width) [m], each in [5 mm, 1.5 m].
        yaw: angle of its x axis from the root x axis [rad].
        color: RGB, 0-255.
    """

    shape: str
    center: Point2
    size: Point2
    color: RGB
    yaw: float = 0.0

    def __post_init__(self) -> None:
        _choice(self.shape, "shape", DISTRACTOR_SHAPES)
        _set(self, "center", _point2(self.center, "center"))
        _set(self, "size", _vector(self.size, "size", 2, 5e-3, 1.5, "[m]"))
        _set(self, "color", _rgb(self.color, "color"))
        _set(self, "yaw", _float(self.yaw, "yaw", -2 * math.pi, 2 * math.pi, "[rad]"))


@dataclass(frozen=True)
class RobotErrors:
    """The robot's constant kinematic errors, which the simulator renders with.

    Attributes:
        joint_offsets: joint name -> encoder offset [rad], q_true = q_encoder + offset,
            each within +-10 deg.
        fx_scale: true fx = model fx * fx_scale, in [0.8, 1.2].
        fy_scale: true fy = model fy * fy_scale, in [0.8, 1.2].
        cx_shift: true cx = model cx + cx_shift [px], within +-30 px.
        cy_shift: true cy = model cy + cy_shift [px], within +-30 px.
    """

    joint_offsets: Mapping[str, float] = field(default_factory=dict)
    fx_scale: float = 1.0
    fy_scale: float = 1.0
    cx_shift: float = 0.0
    cy_shift: float = 0.0

    def __post_init__(self) -> None:
        if not isinstance(self.joint_offsets, Mapping):
            raise SceneError(
                "joint_offsets", f"expected a joint name -> rad mapping, got {self.joint_offsets!r}"
            )
        offsets: dict[str, float] = {}
        for name, value in self.joint_offsets.items():
            if not isinstance(name, str) or not _JOINT_NAME.match(name):
                raise SceneError("joint_offsets", f"expected joint names like 'torso_pitch', got {name!r}")
            offsets[name] = _float(
                value, f"joint_offsets.{name}", -MAX_JOINT_OFFSET, MAX_JOINT_OFFSET, "[rad]"
            )
        _set(self, "joint_offsets", offsets)
        for name in ("fx_scale", "fy_scale"):
            _set(self, name, _float(getattr(self, name), name, *FOCAL_SCALE_RANGE))
        for name in ("cx_shift", "cy_shift"):
            _set(
                self,
                name,
                _float(getattr(self, name), name, -MAX_PRINCIPAL_SHIFT, MAX_PRINCIPAL_SHIFT, "[px]"),
            )


ICUB_ARMS = ("right", "left")


def default_icub_table(height: float = -0.01) -> Table:
    """The iCub table of ``tableclean.robots`` (:data:`~tableclean.robots.icub.ICUB_TABLE_X`,
    ``ICUB_TABLE_Y``): x in [-0.70, -0.20], y in [-0.25, 0.25] [m], at ``height``."""
    (x0, x1), (y0, y1) = ICUB_TABLE_X, ICUB_TABLE_Y
    centre = (round((x0 + x1) / 2, 9), round((y0 + y1) / 2, 9))  # edges at the constants, no round-off
    return Table(height=height, center=centre, size=(round(x1 - x0, 9), round(y1 - y0, 9)))


def default_kuka_table() -> Table:
    """The KUKA sweeping table: x in [0.25, 0.80], y in [-0.40, 0.40] [m] at z = 0."""
    return Table(height=0.0, center=(0.525, 0.0), size=(0.55, 0.8))


@dataclass(frozen=True)
class TableScene:
    """The iCub table-cleaning scene (paper 1).

    Attributes:
        table: the table top; dirt must lie on it.
        dirt: marker strokes and lentil sets.
        distractors: non-dirt patches on or beyond the table.
        lighting: illumination.
        kinematic_errors: the robot's true-versus-model errors.
        arm: ``"right"`` or ``"left"``, the arm holding the sponge.
        seed: seed of everything random that the scene drives (sensor noise, physics slip), >= 0.
        robot: always ``"icub"``.
    """

    table: Table = field(default_factory=default_icub_table)
    dirt: tuple[Dirt, ...] = ()
    distractors: tuple[Distractor, ...] = ()
    lighting: Lighting = field(default_factory=Lighting)
    kinematic_errors: RobotErrors = field(default_factory=RobotErrors)
    arm: str = "right"
    seed: int = 0
    robot: Literal["icub"] = "icub"

    def __post_init__(self) -> None:
        _choice(self.robot, "robot", ("icub",))
        _choice(self.arm, "arm", ICUB_ARMS)
        _set(self, "seed", _int(self.seed, "seed", 0, 2**63 - 1))
        _typed(self.table, "table", Table)
        _typed(self.lighting, "lighting", Lighting)
        _typed(self.kinematic_errors, "kinematic_errors", RobotErrors)
        dirt = tuple(_sequence(self.dirt, "dirt"))
        for i, item in enumerate(dirt):
            _typed(item, f"dirt[{i}]", MarkerStroke, LentilSet)
            if isinstance(item, MarkerStroke):
                _on_table(item.points, self.table, f"dirt[{i}].points")
            else:
                _on_table(item.centers, self.table, f"dirt[{i}].centers")
        _set(self, "dirt", dirt)
        distractors = tuple(_sequence(self.distractors, "distractors"))
        for i, item in enumerate(distractors):
            _typed(item, f"distractors[{i}]", Distractor)
        _set(self, "distractors", distractors)

    @property
    def corner_o(self) -> Point2:
        """The lentils' target o (paper 1 eq. 9) [m]: the table corner nearest the robot (largest x)
        on the arm's side, largest y for the right arm (the virtual image's bottom right) and
        smallest y for the left arm (its mirror image, as the left arm's scenes are)."""
        y = self.table.y_range[1] if self.arm == "right" else self.table.y_range[0]
        return (self.table.x_range[1], y)

    @property
    def strokes(self) -> tuple[MarkerStroke, ...]:
        """The marker strokes of ``dirt``."""
        return tuple(d for d in self.dirt if isinstance(d, MarkerStroke))

    @property
    def lentil_sets(self) -> tuple[LentilSet, ...]:
        """The lentil sets of ``dirt``."""
        return tuple(d for d in self.dirt if isinstance(d, LentilSet))


#: Trash shapes: the training sets use the first three; "star" is the unseen object of
#: ``tableclean experiment paper2`` (paper 2, Fig. 10).
TRASH_SHAPES = ("disc", "box", "triangle", "star")


@dataclass(frozen=True)
class TrashObject:
    """The object the KUKA sweeps (paper 2).

    Attributes:
        shape: ``"disc"`` (an ellipse of diameters ``size``; equal for a round disc), ``"box"``
            (a rectangle), ``"triangle"`` (isosceles, apex on its +x axis, base along y) or
            ``"star"`` (five tips on the ellipse of diameters ``size``, one on its +x axis).
        size: (extent along its own x axis, extent along y) [m], each in [1 cm, 20 cm].
        position: (x, y) of its centre on the table [m].
        color: RGB, 0-255.
        yaw: angle of its x axis from the root x axis [rad].
    """

    shape: str
    size: Point2
    position: Point2
    color: RGB
    yaw: float = 0.0

    def __post_init__(self) -> None:
        _choice(self.shape, "shape", TRASH_SHAPES)
        _set(self, "size", _vector(self.size, "size", 2, 0.01, 0.2, "[m]"))
        _set(self, "position", _point2(self.position, "position"))
        _set(self, "color", _rgb(self.color, "color"))
        _set(self, "yaw", _float(self.yaw, "yaw", -2 * math.pi, 2 * math.pi, "[rad]"))


@dataclass(frozen=True)
class Dustpan:
    """The dustpan lying on the table: a rectangle whose open side faces the robot's sweep.

    The pan is the rectangle ``depth`` long along its x axis (from the open lip at
    local x = -depth / 2 to the back wall at +depth / 2) and ``width`` wide.

    Attributes:
        position: (x, y) of the pan's centre [m].
        yaw: angle of its x axis (lip to back wall) from the root x axis [rad].
        depth: pan length, lip to back wall [m], in [5 cm, 50 cm].
        width: pan width along the lip [m], in [5 cm, 50 cm].
        color: RGB, 0-255.
    """

    position: Point2
    yaw: float = 0.0
    depth: float = 0.12
    width: float = 0.20
    color: RGB = (40, 40, 40)

    def __post_init__(self) -> None:
        _set(self, "position", _point2(self.position, "position"))
        _set(self, "yaw", _float(self.yaw, "yaw", -2 * math.pi, 2 * math.pi, "[rad]"))
        _set(self, "depth", _float(self.depth, "depth", 0.05, 0.5, "[m]"))
        _set(self, "width", _float(self.width, "width", 0.05, 0.5, "[m]"))
        _set(self, "color", _rgb(self.color, "color"))

    def contains(self, xy: FloatArray) -> NDArray[np.bool_]:
        """Which points (N, 2) [m] lie inside the pan's rectangle, shape (N,)."""
        local = _to_local(np.asarray(xy, dtype=float), self.position, self.yaw)
        return (np.abs(local[..., 0]) <= self.depth / 2) & (np.abs(local[..., 1]) <= self.width / 2)


@dataclass(frozen=True)
class FiducialMarker:
    """A square fiducial marker stuck on the trash object (the TP-DMP teacher's task parameter).

    Attributes:
        marker_id: dictionary id of the marker, >= 0.
        size: side length [m], in [5 mm, 10 cm].
        offset: (x, y) of its centre in the object's frame [m]; (0, 0) is the object's centre.
    """

    marker_id: int = 0
    size: float = 0.03
    offset: Point2 = (0.0, 0.0)

    def __post_init__(self) -> None:
        _set(self, "marker_id", _int(self.marker_id, "marker_id", 0, 10_000))
        _set(self, "size", _float(self.size, "size", 5e-3, 0.1, "[m]"))
        _set(self, "offset", _point2(self.offset, "offset"))


#: The sweep camera's least height above the table top [m]: it looks down at the table.
CAMERA_CLEARANCE = 0.1


@dataclass(frozen=True)
class CameraPose:
    """The fixed external camera of the sweep scene.

    Attributes:
        position: (x, y, z) of the optical centre in the root frame [m].
        look_at: (x, y, z) the optical axis passes through [m].
        up: (x, y, z) direction that points up in the image (towards row 0); not
            parallel to the optical axis.
        width: image width [px]. height: image height [px].
        fx: focal length along columns [px]. fy: along rows [px].
    """

    position: Point3 = (1.30, 0.0, 0.90)
    look_at: Point3 = (0.55, 0.0, 0.0)
    up: Point3 = (-1.0, 0.0, 0.0)
    width: int = 640
    height: int = 480
    fx: float = 600.0
    fy: float = 600.0

    def __post_init__(self) -> None:
        _set(self, "position", _point3(self.position, "position"))
        _set(self, "look_at", _point3(self.look_at, "look_at"))
        _set(self, "up", _vector(self.up, "up", 3, -1.0, 1.0, ""))
        _set(self, "width", _int(self.width, "width", 16, 4096))
        _set(self, "height", _int(self.height, "height", 16, 4096))
        _set(self, "fx", _float(self.fx, "fx", 10.0, 10_000.0, "[px]"))
        _set(self, "fy", _float(self.fy, "fy", 10.0, 10_000.0, "[px]"))
        axis = np.subtract(self.look_at, self.position)
        if np.linalg.norm(axis) < 1e-3:
            raise SceneError("look_at", "expected a point at least 1 mm from the camera position")
        if np.linalg.norm(np.cross(axis / np.linalg.norm(axis), self.up)) < 1e-3:
            raise SceneError("up", f"expected a direction not parallel to the optical axis, got {self.up}")

    def T_world_camera(self) -> FloatArray:
        """(4, 4) pose of the camera (x right, y down, z along the optical axis) in the root frame."""
        z = np.subtract(self.look_at, self.position)
        z /= np.linalg.norm(z)
        y = -np.asarray(self.up, dtype=float)
        y -= z * (y @ z)
        y /= np.linalg.norm(y)
        x = np.cross(y, z)
        T = np.eye(4)
        T[:3, :3] = np.column_stack([x, y, z])
        T[:3, 3] = self.position
        return T


@dataclass(frozen=True)
class SweepScene:
    """The KUKA sweep scene (paper 2): push the trash into the dustpan.

    Attributes:
        trash: the object to sweep; its centre must lie on the table.
        dustpan: where it must end; its centre must lie on the table.
        marker: optional fiducial marker on the object.
        camera: the fixed external camera.
        lighting: illumination.
        table: the table top.
        seed: seed of everything random that the scene drives, >= 0.
        robot: always ``"kuka_lwr"``.
    """

    trash: TrashObject
    dustpan: Dustpan
    marker: FiducialMarker | None = None
    camera: CameraPose = field(default_factory=CameraPose)
    lighting: Lighting = field(default_factory=Lighting)
    table: Table = field(default_factory=default_kuka_table)
    seed: int = 0
    robot: Literal["kuka_lwr"] = "kuka_lwr"

    def __post_init__(self) -> None:
        _choice(self.robot, "robot", ("kuka_lwr",))
        _set(self, "seed", _int(self.seed, "seed", 0, 2**63 - 1))
        _typed(self.trash, "trash", TrashObject)
        _typed(self.dustpan, "dustpan", Dustpan)
        if self.marker is not None:
            _typed(self.marker, "marker", FiducialMarker)
        _typed(self.camera, "camera", CameraPose)
        _typed(self.lighting, "lighting", Lighting)
        _typed(self.table, "table", Table)
        _on_table([self.trash.position], self.table, "trash.position", indexed=False)
        _on_table([self.dustpan.position], self.table, "dustpan.position", indexed=False)
        above = self.camera.position[2] - self.table.height
        if above < CAMERA_CLEARANCE or self.camera.look_at[2] >= self.camera.position[2]:
            raise SceneError(
                "camera",
                f"expected a camera at least {CAMERA_CLEARANCE} m above the table top (z = "
                f"{self.table.height} m) looking down at it; got position {list(self.camera.position)}, "
                f"look_at {list(self.camera.look_at)}",
            )


Scene = TableScene | SweepScene


def _typed(value: object, name: str, *types: type) -> None:
    if not isinstance(value, types):
        expected = " or ".join(t.__name__ for t in types)
        raise SceneError(name, f"expected a {expected}, got {type(value).__name__}")


def _to_local(xy: FloatArray, origin: Point2, yaw: float) -> FloatArray:
    """Points (..., 2) [m] in the frame at ``origin`` rotated by ``yaw`` [rad]."""
    c, s = math.cos(yaw), math.sin(yaw)
    d = xy - np.asarray(origin)
    return np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]], axis=-1)


# --------------------------------------------------------------------------- JSON

_INNER_LIST = re.compile(r"\[([^\[\]{}]*)\]")
_KIND_OF = {TableScene: "icub_table", SweepScene: "kuka_sweep"}


def _to_plain(value: object) -> object:
    if isinstance(value, tuple | list):
        return [_to_plain(v) for v in value]
    if isinstance(value, Mapping):
        return {str(k): _to_plain(v) for k, v in value.items()}
    if hasattr(value, "__dataclass_fields__"):
        return {f.name: _to_plain(getattr(value, f.name)) for f in fields(value)}  # type: ignore[arg-type]
    return value


def scene_to_dict(scene: Scene) -> dict[str, Any]:
    """The scene as plain JSON values, with ``schema_version`` and ``kind`` first."""
    body = _to_plain(scene)
    if not isinstance(body, dict):
        raise SceneError("", f"expected a TableScene or SweepScene, got {type(scene).__name__}")
    return {"schema_version": SCHEMA_VERSION, "kind": _KIND_OF[type(scene)], **body}


def _mapping(value: object, name: str) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise SceneError(name, f"expected an object {{...}}, got {type(value).__name__} {value!r}")
    return value


def _build(cls: Callable[..., _T], data: object, name: str) -> _T:
    """Construct dataclass ``cls`` from a JSON object, refusing unknown and missing fields."""
    mapping = _mapping(data, name)
    allowed = fields(cls)  # type: ignore[arg-type]
    names = {f.name for f in allowed}
    for key in mapping:
        if key not in names:
            where = f"{name}.{key}" if name else str(key)
            raise SceneError(where, f"unknown field; expected one of {', '.join(sorted(names))}")
    required = [f.name for f in allowed if f.default is MISSING and f.default_factory is MISSING]
    for key in required:
        if key not in mapping:
            raise SceneError(f"{name}.{key}" if name else key, "missing required field")
    with _within(name) if name else nullcontext():
        return cls(**dict(mapping))


def _dirt_item(data: object, name: str) -> Dirt:
    mapping = _mapping(data, name)
    kind = _choice(mapping.get("kind"), f"{name}.kind", ("marker", "lentils"))
    if kind == "marker":
        return _build(MarkerStroke, mapping, name)
    return _build(LentilSet, mapping, name)


def _table_scene(data: Mapping[str, Any]) -> TableScene:
    parts: dict[str, Any] = dict(data)
    nested: dict[str, Callable[..., Any]] = {
        "table": Table,
        "lighting": Lighting,
        "kinematic_errors": RobotErrors,
    }
    for key, cls in nested.items():
        if key in parts:
            parts[key] = _build(cls, parts[key], key)
    if "dirt" in parts:
        parts["dirt"] = tuple(
            _dirt_item(d, f"dirt[{i}]") for i, d in enumerate(_sequence(parts["dirt"], "dirt"))
        )
    if "distractors" in parts:
        items = _sequence(parts["distractors"], "distractors")
        parts["distractors"] = tuple(_build(Distractor, d, f"distractors[{i}]") for i, d in enumerate(items))
    return _build(TableScene, parts, "")


def _sweep_scene(data: Mapping[str, Any]) -> SweepScene:
    parts: dict[str, Any] = dict(data)
    nested: dict[str, Callable[..., Any]] = {
        "trash": TrashObject,
        "dustpan": Dustpan,
        "camera": CameraPose,
        "lighting": Lighting,
        "table": Table,
    }
    for key, cls in nested.items():
        if key in parts:
            parts[key] = _build(cls, parts[key], key)
    if parts.get("marker") is not None:
        parts["marker"] = _build(FiducialMarker, parts["marker"], "marker")
    return _build(SweepScene, parts, "")


def scene_from_dict(data: object) -> Scene:
    """Validate a JSON object and build its scene.

    Args:
        data: the parsed JSON, with ``schema_version`` and ``kind``.

    Returns:
        A :class:`TableScene` or :class:`SweepScene`.

    Raises:
        SceneVersionError: ``schema_version`` is missing or not :data:`SCHEMA_VERSION`.
        SceneError: an unknown or missing field, a wrong type or a value out of range;
            ``err.field`` is its path.
    """
    mapping = dict(_mapping(data, ""))
    version = mapping.pop("schema_version", None)
    if version != SCHEMA_VERSION or isinstance(version, bool):
        raise SceneVersionError(
            "schema_version",
            f"this tableclean reads scene schema version {SCHEMA_VERSION}, the file has {version!r}; "
            "regenerate the scene or convert it with the tableclean version that wrote it",
        )
    kind = _choice(mapping.pop("kind", None), "kind", tuple(_KIND_OF.values()))
    return _table_scene(mapping) if kind == "icub_table" else _sweep_scene(mapping)


def scene_to_json(scene: Scene) -> str:
    """The scene as indented JSON text, with each point or colour on one line."""
    text = json.dumps(scene_to_dict(scene), indent=1)
    # Collapse the innermost lists (points, colours) onto one line each.
    return _INNER_LIST.sub(lambda m: "[" + ", ".join(v.strip() for v in m.group(1).split(",")) + "]", text)


def scene_from_json(text: str) -> Scene:
    """Parse and validate scene JSON text; see :func:`scene_from_dict`."""
    try:
        data = json.loads(text)
    except json.JSONDecodeError as err:
        raise SceneError("", f"not valid JSON: {err}") from None
    return scene_from_dict(data)


def save_scene(scene: Scene, path: str | Path) -> None:
    """Write the scene's JSON to ``path`` atomically (temporary file, then ``os.replace``)."""
    write_text_atomic(Path(path), scene_to_json(scene) + "\n")


def load_scene(path: str | Path) -> Scene:
    """Read and validate a scene file written by :func:`save_scene` or by hand.

    Raises:
        SceneError: the file cannot be read, is not JSON or is not a valid scene.
        SceneVersionError: it is of another schema version.
    """
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise SceneError("", f"cannot read scene file: {err}", source=str(path)) from None
    try:
        return scene_from_json(text)
    except SceneError as err:
        kind = SceneVersionError if isinstance(err, SceneVersionError) else SceneError
        raise kind(err.field, err.problem, source=str(path)) from None
