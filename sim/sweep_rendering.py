"""The KUKA sweep scene seen by paper 2's fixed external camera (paper 2, III-A 1).

Paper 2 records 640 x 480 RGB frames with a Kinect, keeps the right 480 x 480
pixels (the left part shows the robot's base) and resizes them to 200 x 200.
Here the table top is drawn as a top view (1 mm per texel, a
:class:`~tableclean.sim.table_texture.TableTexture`) holding the dustpan, the
trash object and its fiducial marker, and :class:`~tableclean.sim.planar_renderer.PlanarRenderer`
projects it through the scene's camera (``scene.camera``, a
:class:`~tableclean.sim.scene.CameraPose`):

    frame (480, 640, 3) --columns 160..639--> (480, 480, 3) --INTER_AREA--> image (200, 200, 3)

The crop keeps columns ``CROP_COLUMNS`` of the frame; the resize is an exact
factor 200 / 480, so a frame pixel centre (u, v) lands on the image pixel
(column, row) = ((u - 160 + 0.5) 200 / 480 - 0.5, (v + 0.5) 200 / 480 - 0.5)
(OpenCV's convention: pixel centres at integer coordinates).

Everything is flat on the table plane z = ``scene.table.height`` (the planar
renderer draws one plane). The camera is an ideal pinhole with its principal
point at the image centre; :class:`CameraPose` carries no distortion (a Kinect's
is small). Lighting multiplies the frame by ``gain * tint``; sensor noise
(Gaussian, seeded by ``scene.seed``) is added last.

Marker. The fiducial marker is a 4 x 4 ArUco marker (6 x 6 cells with its black
border) on a white quiet zone one cell wide, turned with the object's yaw; paper 2
tracks an Alvar tag, which looks alike. For a marker of side s, cell (row i,
column j) is centred on the point (x, y) = (s/2 - (i + 1/2) s/6, -s/2 + (j + 1/2) s/6)
of the object's frame moved to the marker centre.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import NamedTuple

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from tableclean.errors import SimulationError
from tableclean.robots.table_workspace import TableWorkspace
from tableclean.sim.cleaning_physics import trash_outline
from tableclean.sim.planar_renderer import PlanarRenderer, RenderSettings
from tableclean.sim.scene import CameraPose, Dustpan, SweepScene, Table, TrashObject
from tableclean.sim.table_texture import TEXEL_SIZE, TableTexture
from tableclean.vision.pinhole_camera import PinholeCamera
from tableclean.vision.table_markers import aruco_dictionary

FloatArray = NDArray[np.float64]
ByteImage = NDArray[np.uint8]

#: Paper 2's Kinect frame (width, height) [px].
FRAME_SIZE = (640, 480)
#: Frame columns kept, [first, last + 1): the right 480 x 480 pixels (paper 2, III-A 1).
CROP_COLUMNS = (160, 640)
#: Side of the network's input image [px] (paper 2, III-A 1).
IMAGE_SIDE = 200
#: Image pixels per frame pixel: 200 / 480.
IMAGE_SCALE = IMAGE_SIDE / (CROP_COLUMNS[1] - CROP_COLUMNS[0])
#: ArUco dictionary of the object's marker (4 x 4 bits, 50 ids).
MARKER_DICTIONARY = "DICT_4X4_50"
#: Cells across a 4 x 4 marker with its black border.
MARKER_CELLS = 6


@dataclass(frozen=True)
class SweepRenderConfig:
    """How the sweep camera image is drawn.

    Attributes:
        noise_sigma: standard deviation of the additive sensor noise of the 640 x 480
            frame [RGB levels]; 2 levels, a well-lit Kinect RGB image. 0 turns it off.
        grain: amplitude of the table top's grain [RGB levels]; 4, a faint texture on
            the white table of paper 2 (Fig. 5a).
        pan_rim: width of the dustpan's back wall and side walls seen from above [m]; 1 cm.
        pan_rim_rgb: colour of those walls: lighter than the pan's floor, so its shape shows.
        floor_rgb: the floor around the table.
        wall_rgb: where the camera rays miss the table plane.
    """

    noise_sigma: float = 2.0
    grain: float = 4.0
    pan_rim: float = 0.01
    pan_rim_rgb: tuple[int, int, int] = (95, 95, 100)
    floor_rgb: tuple[int, int, int] = (92, 88, 84)
    wall_rgb: tuple[int, int, int] = (168, 172, 178)

    def __post_init__(self) -> None:
        for name in ("noise_sigma", "grain", "pan_rim"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise SimulationError(f"SweepRenderConfig.{name} must be finite and >= 0, got {value!r}")


class SweepFrame(NamedTuple):
    """One rendered view of a sweep scene.

    Attributes:
        frame: (480, 640, 3) uint8 RGB camera frame.
        image: (200, 200, 3) uint8 RGB network input: the right 480 x 480 of ``frame``, resized.
        object_px: (2,) float64 (column, row) of the marker centre (the object's centre without
            a marker) in ``image`` [px].
        marker_size_px: side of the marker (of a 2.5 cm square without one) in ``image`` [px].
    """

    frame: ByteImage
    image: ByteImage
    object_px: FloatArray
    marker_size_px: float


#: Side assumed for :attr:`SweepFrame.marker_size_px` when the object has no marker [m].
DEFAULT_MARKER_SIDE = 0.025


def sweep_camera(pose: CameraPose) -> PinholeCamera:
    """The intrinsics of the scene camera: an ideal pinhole, principal point at the image centre."""
    return PinholeCamera(
        width=pose.width,
        height=pose.height,
        fx=pose.fx,
        fy=pose.fy,
        cx=(pose.width - 1) / 2.0,
        cy=(pose.height - 1) / 2.0,
        k1=0.0,
        k2=0.0,
    )


def _check_frame_size(pose: CameraPose) -> None:
    if (pose.width, pose.height) != FRAME_SIZE:
        raise SimulationError(
            f"the sweep camera must be {FRAME_SIZE[0]} x {FRAME_SIZE[1]} px as paper 2's Kinect, got "
            f"{pose.width} x {pose.height}; set scene.camera.width and height"
        )


def frame_to_image_px(frame_px: ArrayLike) -> FloatArray:
    """Frame pixels (..., 2) (column, row) -> pixels of the 200 x 200 image (..., 2)."""
    uv = np.asarray(frame_px, dtype=float)
    col = (uv[..., 0] - CROP_COLUMNS[0] + 0.5) * IMAGE_SCALE - 0.5
    row = (uv[..., 1] + 0.5) * IMAGE_SCALE - 0.5
    return np.stack([col, row], axis=-1)


def project_table_points(scene: SweepScene, xy: ArrayLike) -> FloatArray:
    """Table points (..., 2) (x, y) [m] -> pixels (..., 2) (column, row) of the 200 x 200 image."""
    pts = np.asarray(xy, dtype=float)
    if pts.shape[-1:] != (2,) or not np.isfinite(pts).all():
        raise SimulationError(f"table points must be finite (..., 2) [m], got shape {pts.shape}")
    flat = pts.reshape(-1, 2)
    world = np.column_stack([flat, np.full(len(flat), scene.table.height)])
    T_camera_root = np.linalg.inv(scene.camera.T_world_camera())
    in_camera = world @ T_camera_root[:3, :3].T + T_camera_root[:3, 3]
    if np.any(in_camera[:, 2] <= 1e-6):
        raise SimulationError("a table point lies behind the sweep camera; check scene.camera")
    frame_px = sweep_camera(scene.camera).project(in_camera)
    return frame_to_image_px(frame_px).reshape(pts.shape)


def marker_centre(scene: SweepScene, object_position: ArrayLike | None = None) -> FloatArray:
    """(2,) (x, y) of the marker centre on the table [m]; the object's centre without a marker.

    Args:
        scene: the sweep scene.
        object_position: (2,) where the object is now [m]; default ``scene.trash.position``.
    """
    centre = _object_position(scene, object_position)
    if scene.marker is None:
        return centre
    c, s = math.cos(scene.trash.yaw), math.sin(scene.trash.yaw)
    ox, oy = scene.marker.offset
    return centre + np.array([c * ox - s * oy, s * ox + c * oy])


def object_pixel(scene: SweepScene, object_position: ArrayLike | None = None) -> FloatArray:
    """(2,) (column, row) of the marker centre in the 200 x 200 image [px] (``SweepDemo.object_px``)."""
    return project_table_points(scene, marker_centre(scene, object_position))


def marker_size_pixels(scene: SweepScene, object_position: ArrayLike | None = None) -> float:
    """Side of the marker in the 200 x 200 image [px]: the mean length of its four projected edges."""
    side = scene.marker.size if scene.marker is not None else DEFAULT_MARKER_SIDE
    corners = _square(marker_centre(scene, object_position), side, scene.trash.yaw)
    px = project_table_points(scene, corners)
    return float(np.mean(np.linalg.norm(px - np.roll(px, 1, axis=0), axis=1)))


def _object_position(scene: SweepScene, object_position: ArrayLike | None) -> FloatArray:
    if not isinstance(scene, SweepScene):
        raise SimulationError(f"expected a SweepScene, got {type(scene).__name__}")
    if object_position is None:
        return np.asarray(scene.trash.position, dtype=float)
    pos = np.asarray(object_position, dtype=float)
    if pos.shape != (2,) or not np.isfinite(pos).all():
        raise SimulationError(f"object_position must be a finite (2,) (x, y) [m], got {object_position!r}")
    return pos


def _square(centre: FloatArray, side: float, yaw: float) -> FloatArray:
    """(4, 2) corners [m] of a square of ``side`` [m] at ``centre``, turned by ``yaw`` [rad]."""
    h = side / 2
    local = np.array([[-h, -h], [h, -h], [h, h], [-h, h]])
    return centre + local @ _rotation(yaw).T


def _rotation(yaw: float) -> FloatArray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s], [s, c]])


# --------------------------------------------------------------------------- texture


@lru_cache(maxsize=8)
def _table_background(table: Table, grain: float) -> TableTexture:
    """The bare table top in its colour with a faint grain; cached per table (seed 0: one table)."""
    workspace = TableWorkspace(
        table_x=table.x_range, table_y=table.y_range, reach_x=table.x_range, reach_y=table.y_range, heights=()
    )
    return TableTexture.plain(workspace, rgb=table.color, grain=grain, texel_size=TEXEL_SIZE)


_SUBPIXEL_BITS = 4  # cv2.fillPoly fixed point: 1/16 texel


def _fill(image: ByteImage, texture: TableTexture, polygon_xy: FloatArray, rgb: tuple[int, int, int]) -> None:
    """Fill a polygon (K, 2) of table points [m] into the texture image, antialiased."""
    texels = texture.table_to_texels(polygon_xy)
    pts = np.round(texels * (1 << _SUBPIXEL_BITS)).astype(np.int32)
    cv2.fillPoly(image, [pts], tuple(int(c) for c in rgb), lineType=cv2.LINE_AA, shift=_SUBPIXEL_BITS)


def _draw_dustpan(image: ByteImage, texture: TableTexture, pan: Dustpan, config: SweepRenderConfig) -> None:
    """The pan's floor, then its back wall and side walls as a rim; the lip side stays open."""
    rot = _rotation(pan.yaw)
    centre = np.asarray(pan.position)

    def rect(x0: float, x1: float, y0: float, y1: float) -> FloatArray:
        return centre + np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]]) @ rot.T

    d, w, r = pan.depth / 2, pan.width / 2, config.pan_rim
    _fill(image, texture, rect(-d, d, -w, w), pan.color)
    if r > 0:
        _fill(image, texture, rect(d - r, d, -w, w), config.pan_rim_rgb)  # back wall
        _fill(image, texture, rect(-d, d, -w, -w + r), config.pan_rim_rgb)  # side walls
        _fill(image, texture, rect(-d, d, w - r, w), config.pan_rim_rgb)


def _draw_trash(image: ByteImage, texture: TableTexture, trash: TrashObject, position: FloatArray) -> None:
    outline = trash_outline(trash, n_disc=64) @ _rotation(trash.yaw).T + position
    _fill(image, texture, outline, trash.color)


@lru_cache(maxsize=16)
def _marker_bits(marker_id: int) -> NDArray[np.uint8]:
    """(6, 6) uint8 cells of the ArUco marker, 0 black, 255 white."""
    bits = cv2.aruco.generateImageMarker(aruco_dictionary(MARKER_DICTIONARY), int(marker_id), MARKER_CELLS)
    return np.asarray(bits, dtype=np.uint8)


def _draw_marker(
    image: ByteImage, texture: TableTexture, marker_id: int, side: float, centre: FloatArray, yaw: float
) -> None:
    """The marker's cells and its white quiet zone, sampled at every texel centre (nearest cell)."""
    bits = _marker_bits(marker_id)
    cell = side / MARKER_CELLS
    half = side / 2 + cell  # with the one-cell quiet zone
    reach = half * math.sqrt(2.0)
    col_c, row_c = texture.table_to_texels(centre)
    rows = np.arange(
        max(0, math.floor(row_c - reach / texture.texel_size)),
        min(image.shape[0], math.ceil(row_c + reach / texture.texel_size) + 1),
    )
    cols = np.arange(
        max(0, math.floor(col_c - reach / texture.texel_size)),
        min(image.shape[1], math.ceil(col_c + reach / texture.texel_size) + 1),
    )
    if len(rows) == 0 or len(cols) == 0:
        return
    rr, cc = np.meshgrid(rows, cols, indexing="ij")
    x = texture.x_min + (rr + 0.5) * texture.texel_size - centre[0]
    y = texture.y_min + (cc + 0.5) * texture.texel_size - centre[1]
    c, s = math.cos(yaw), math.sin(yaw)
    u, v = c * x + s * y, -s * x + c * y  # texel centres in the marker frame [m]
    inside = (np.abs(u) < half) & (np.abs(v) < half)
    i = np.floor((side / 2 - u) / cell).astype(int)  # cell row, from the marker's +x edge
    j = np.floor((v + side / 2) / cell).astype(int)  # cell column, from its -y edge
    in_bits = inside & (i >= 0) & (i < MARKER_CELLS) & (j >= 0) & (j < MARKER_CELLS)
    value = np.full(u.shape, 255, dtype=np.uint8)
    value[in_bits] = bits[i[in_bits], j[in_bits]]
    image[rr[inside], cc[inside]] = value[inside][:, None]


def sweep_texture(
    scene: SweepScene, object_position: ArrayLike | None = None, config: SweepRenderConfig | None = None
) -> TableTexture:
    """The table top view (1 mm per texel) with the dustpan, the object and its marker.

    Args:
        scene: the sweep scene.
        object_position: (2,) where to draw the object [m]; default ``scene.trash.position``.
        config: drawing settings.

    Returns:
        The texture over ``scene.table``; rows along +x, columns along +y.
    """
    cfg = config or SweepRenderConfig()
    position = _object_position(scene, object_position)
    base = _table_background(scene.table, cfg.grain)
    image = base.image.copy()
    _draw_dustpan(image, base, scene.dustpan, cfg)
    _draw_trash(image, base, scene.trash, position)
    if scene.marker is not None:
        centre = marker_centre(scene, position)
        _draw_marker(image, base, scene.marker.marker_id, scene.marker.size, centre, scene.trash.yaw)
    return TableTexture(image, base.x_min, base.y_min, base.texel_size)


# --------------------------------------------------------------------------- camera


def render_sweep_frame(
    scene: SweepScene, object_position: ArrayLike | None = None, config: SweepRenderConfig | None = None
) -> SweepFrame:
    """Render the scene through its fixed camera: the 640 x 480 frame and the 200 x 200 image.

    Args:
        scene: the sweep scene; its camera must be 640 x 480.
        object_position: (2,) where the object is now [m] (say, during a sweep); default
            ``scene.trash.position``.
        config: drawing settings; default SweepRenderConfig().

    Returns:
        The frame, the network image and the marker's pixel and size in the image.

    Raises:
        SimulationError: not a SweepScene, a camera of another size, or a bad object_position.
    """
    cfg = config or SweepRenderConfig()
    position = _object_position(scene, object_position)
    _check_frame_size(scene.camera)
    texture = sweep_texture(scene, position, cfg)
    renderer = PlanarRenderer(
        texture, scene.table.height, RenderSettings(floor_rgb=cfg.floor_rgb, wall_rgb=cfg.wall_rgb)
    )
    frame = renderer.render_camera(scene.camera.T_world_camera(), sweep_camera(scene.camera))
    light = scene.lighting.gain * np.asarray(scene.lighting.tint, dtype=np.float32)
    shaded: NDArray[np.float32] = frame.astype(np.float32) * light
    if cfg.noise_sigma > 0:
        rng = np.random.default_rng(scene.seed)
        shaded += np.float32(cfg.noise_sigma) * rng.standard_normal(shaded.shape, dtype=np.float32)
    frame = np.clip(np.round(shaded), 0, 255).astype(np.uint8)
    crop = frame[:, CROP_COLUMNS[0] : CROP_COLUMNS[1]]
    image = np.asarray(cv2.resize(crop, (IMAGE_SIDE, IMAGE_SIDE), interpolation=cv2.INTER_AREA), np.uint8)
    return SweepFrame(frame, image, object_pixel(scene, position), marker_size_pixels(scene, position))


def render_sweep_image(
    scene: SweepScene, object_position: ArrayLike | None = None, config: SweepRenderConfig | None = None
) -> ByteImage:
    """The (200, 200, 3) uint8 RGB network image of the scene; see :func:`render_sweep_frame`."""
    return render_sweep_frame(scene, object_position, config).image
