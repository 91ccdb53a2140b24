"""Rendering an iCub table scene: the robot's camera image and the ground-truth virtual image.

A :class:`SceneRenderer` draws the CURRENT state of a
:class:`~tableclean.sim.cleaning_physics.TableWorld` (the ink left after wiping,
the lentils where the sponge pushed them), not only the scene as written:

1. **Top views** (:meth:`SceneRenderer.table_texture`). The table is a 1 mm/texel
   texture (:class:`~tableclean.sim.table_texture.TableTexture`): the table
   colour with its grain, the distractors that lie on it (an eraser), the marker
   ink alpha-blended by the ink left in each 1 mm cell (a half-wiped cell shows
   half the ink), and the lentils as antialiased discs. Everything off the
   table lies on the same plane z = h_t in a coarser "surround" texture
   (4 mm/texel): a blotchy floor and the distractors beyond the edge (a
   person's red shirt). Putting the background on the table plane keeps the
   whole camera image a plane-to-plane map, so the virtual image of paper 1
   (eq. 3) is defined everywhere and the ground truth can be compared with the
   warped camera image beyond the table too. Textures are cached per world
   state (the identity of its ink grid and lentil states, which every
   :meth:`~tableclean.sim.cleaning_physics.TableWorld.wipe` replaces).
2. **The robot's camera** (:meth:`SceneRenderer.robot_image`). The true camera
   pose comes from the encoder reading through the TRUE kinematics
   (:class:`~tableclean.sim.kinematic_errors.TrueKinematics`, the scene's joint
   offsets), and the true lens (the model's camera with the scene's intrinsic
   errors, distortion included). Each pixel's undistorted ray (cached per lens)
   meets the plane at a point given by one 3 x 3 homography of the ray, so a
   frame is two ``cv2.perspectiveTransform`` + ``cv2.remap`` pairs (surround,
   then the table drawn over it), a lighting look-up table
   (``gain * tint * rgb``, clipped) and additive sensor noise. Rays that never
   reach the plane (or reach it beyond :data:`MAX_RAY_LENGTH`) see the wall.
   The table is sampled from the mip level of the median pixel footprint on it,
   as :class:`~tableclean.sim.planar_renderer.PlanarRenderer` does. The robot's
   own arm is not drawn.
3. **The ground-truth virtual image** (:meth:`SceneRenderer.ground_truth_virtual`):
   eq. 3 straight from the textures, lit like the camera image, without noise.

Sensor noise is zero-mean Gaussian of ``noise_sigma`` RGB levels, drawn once per
process into a small bank of frames larger than the image; each image takes a
bank frame at a random offset from the caller's generator (by default one
seeded by the scene). Drawing 230,400 fresh normals costs about 2 ms, half the frame
budget; the bank gives thousands of distinct noise fields for the price of two
saturating adds.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass, field
from functools import lru_cache
from typing import NamedTuple

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from tableclean.errors import SimulationError
from tableclean.robots.icub import ICubArmModel
from tableclean.robots.table_workspace import TableWorkspace
from tableclean.sim.cleaning_physics import InkGrid, LentilParticles, TableWorld
from tableclean.sim.kinematic_errors import KinematicErrors, TrueKinematics
from tableclean.sim.scene import RGB, Distractor, RobotErrors, Table, TableScene
from tableclean.sim.table_texture import TableTexture
from tableclean.vision.pinhole_camera import PinholeCamera
from tableclean.vision.virtual_camera import VIRTUAL_FRAME, VirtualImageFrame

FloatArray = NDArray[np.float64]
ImageU8 = NDArray[np.uint8]

#: Mip levels of the table texture (1 to 16 mm per texel), as the planar renderer keeps.
MIP_LEVELS = 5
#: Rays that meet the plane farther than this see the wall [m]: beyond a room's size.
MAX_RAY_LENGTH = 10.0
#: Fixed-point bits of the cv2 drawing calls: 1/16 texel placement of discs and polygons.
_SHIFT = 4
#: Vertices of a drawn ellipse: under 0.1 texel of chord error for a 1.5 m shirt at 4 mm/texel.
_ELLIPSE_VERTICES = 96
#: Seed stream tags, so the noise bank and the floor never share draws with the table grain.
_NOISE_STREAM, _FLOOR_STREAM, _FRAME_STREAM = 0x6E6F, 0x666C, 0x6672
#: Ray grid step for the mip-level footprint estimate [px]: 1200 rays at 320 x 240.
_FOOTPRINT_STEP = 8


@dataclass(frozen=True)
class SceneRenderSettings:
    """How a scene looks beyond its own description.

    Attributes:
        camera: the robot camera the MODEL believes in (intrinsics, distortion, 320 x 240);
            the true lens adds the scene's ``kinematic_errors``. Default: the typical iCub
            right camera.
        floor_rgb: mean colour of the plane off the table; a grey-brown floor, darker than
            any table top so the table edge is visible.
        floor_contrast: standard deviation of the floor's blotches [RGB levels]; 12 gives
            texture without rivalling the dirt's contrast.
        floor_feature: size (Gaussian sigma) of the floor's blotches [m]; 3 cm, a carpet
            pattern seen from a metre.
        surround_texel: texel size of the surround texture [m]; 4 mm, the virtual image's
            4.2 mm pixel, so the surround costs 0.5 M texels instead of 7 M at 1 mm.
        surround_extent: (x_min, x_max, y_min, y_max) of the surround texture [m]: the
            virtual image (x in [-1, 0], y in [-2/3, 2/3]) with a margin; farther plane points
            take ``floor_rgb``.
        wall_rgb: seen by rays that do not meet the plane within :data:`MAX_RAY_LENGTH`.
        noise_sigma: sensor noise standard deviation [RGB levels]; 2 is a webcam-class
            sensor in good light at 8 bits. 0 turns it off.
        noise_bank: noise frames drawn once per process and shared by all renderers; 4 frames
            at 33 x 33 offsets give 4356 distinct noise fields.
        noise_margin: how much larger than the image each bank frame is [px]; see ``noise_bank``.
        grain: amplitude of the table's wood grain [RGB levels]; that of
            :meth:`TableTexture.plain`, below the segmenter's 35 % threshold.
        texture_cache: world states whose textures are kept (least recently used dropped).
    """

    camera: PinholeCamera = field(default_factory=PinholeCamera)
    floor_rgb: RGB = (96, 90, 84)
    floor_contrast: float = 12.0
    floor_feature: float = 0.03
    surround_texel: float = 0.004
    surround_extent: tuple[float, float, float, float] = (-1.6, 0.4, -1.2, 1.2)
    wall_rgb: RGB = (168, 172, 178)
    noise_sigma: float = 2.0
    noise_bank: int = 4
    noise_margin: int = 32
    grain: float = 10.0
    texture_cache: int = 4

    def __post_init__(self) -> None:
        if not isinstance(self.camera, PinholeCamera):
            raise SimulationError(f"SceneRenderSettings.camera must be a PinholeCamera, got {self.camera!r}")
        for name in ("floor_rgb", "wall_rgb"):
            rgb = getattr(self, name)
            if len(rgb) != 3 or not all(isinstance(c, int) and 0 <= c <= 255 for c in rgb):
                raise SimulationError(f"SceneRenderSettings.{name} must be 3 integers 0-255, got {rgb!r}")
        for name, lo, hi in (
            ("floor_contrast", 0.0, 100.0),
            ("noise_sigma", 0.0, 50.0),
            ("grain", 0.0, 50.0),
            ("floor_feature", 1e-3, 1.0),
            ("surround_texel", 1e-3, 0.05),
        ):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and lo <= value <= hi):
                raise SimulationError(
                    f"SceneRenderSettings.{name} must be in [{lo:g}, {hi:g}], got {value!r}"
                )
        x0, x1, y0, y1 = self.surround_extent
        if not (x1 - x0 >= 10 * self.surround_texel and y1 - y0 >= 10 * self.surround_texel):
            raise SimulationError(
                f"SceneRenderSettings.surround_extent must be (x_min, x_max, y_min, y_max) with room for "
                f"10 texels, got {self.surround_extent!r}"
            )
        for name, lo in (("noise_bank", 1), ("noise_margin", 0), ("texture_cache", 1)):
            value = getattr(self, name)
            if not isinstance(value, int) or value < lo:
                raise SimulationError(f"SceneRenderSettings.{name} must be an integer >= {lo}, got {value!r}")


def scene_kinematic_errors(errors: RobotErrors) -> KinematicErrors:
    """The simulator's :class:`KinematicErrors` of a scene's :class:`RobotErrors`.

    fx_error = fx_scale - 1, fy_error = fy_scale - 1, cx_error = cx_shift,
    cy_error = cy_shift [px]; the joint offsets [rad] are the same.
    """
    return KinematicErrors(
        dict(errors.joint_offsets),
        fx_error=errors.fx_scale - 1.0,
        fy_error=errors.fy_scale - 1.0,
        cx_error=errors.cx_shift,
        cy_error=errors.cy_shift,
    )


class _Views(NamedTuple):
    """What one world state renders from: the table texture, its mip pyramid, its virtual image."""

    texture: TableTexture
    pyramid: list[ImageU8]
    virtual: ImageU8


class _Rays(NamedTuple):
    """Undistorted rays of one lens, (H * W, 1, 2) float32 normalised (x, y) and their parts."""

    xy: NDArray[np.float32]
    x: NDArray[np.float32]
    y: NDArray[np.float32]
    norm: NDArray[np.float32]
    sparse: FloatArray  # (M, 3) rays of a coarse pixel grid, z = 1, for the footprint


class SceneRenderer:
    """Renders a table scene, in any state of cleaning, into the robot's camera and the virtual image.

    Args:
        scene: the iCub table scene (table, dirt, distractors, lighting, kinematic errors, seed).
        model: the robot's MODEL; default ``ICubArmModel(scene.arm)``. The TRUE kinematics are
            this model with ``scene.kinematic_errors``.
        settings: camera, background and noise; default :class:`SceneRenderSettings`.

    Raises:
        SimulationError: not a TableScene, a model of the other arm, or kinematic errors
            naming joints the model lacks.
    """

    def __init__(
        self,
        scene: TableScene,
        *,
        model: ICubArmModel | None = None,
        settings: SceneRenderSettings | None = None,
    ) -> None:
        if not isinstance(scene, TableScene):
            raise SimulationError(f"SceneRenderer needs a TableScene, got {type(scene).__name__}")
        self.scene = scene
        self.model = model if model is not None else ICubArmModel(scene.arm)
        if self.model.arm != scene.arm:
            raise SimulationError(
                f"the model is of the {self.model.arm} arm, the scene of the {scene.arm} arm; "
                f"pass ICubArmModel({scene.arm!r}) or leave model out"
            )
        self.settings = settings if settings is not None else SceneRenderSettings()
        self.frame: VirtualImageFrame = VIRTUAL_FRAME
        errors = scene_kinematic_errors(scene.kinematic_errors)
        self.truth = TrueKinematics(self.model, errors)
        self.model_camera = self.settings.camera
        self.true_camera = errors.true_camera(self.model_camera)
        self._base = self._table_base()
        self._surround = self._surround_texture()
        self._lut = _lighting_lut(scene.lighting.gain, scene.lighting.tint)
        self._noise = self._noise_bank()
        self._views: OrderedDict[int, tuple[InkGrid, tuple[LentilParticles, ...], _Views]] = OrderedDict()
        self._initial_world: TableWorld | None = None
        self._virtual_maps = self._virtual_sampling_maps()

    # --- public API ---------------------------------------------------------------

    def table_texture(self, world: TableWorld | None = None) -> TableTexture:
        """The table's top view in the state of ``world`` (default: the scene as given).

        Returns:
            The 1 mm/texel texture (unlit albedo): table, grain, distractors on the table,
            the ink left and the lentils where they are now.
        """
        return self._views_of(world).texture

    def robot_image(
        self,
        q_encoder: ArrayLike,
        world: TableWorld | None = None,
        *,
        eye: str = "right",
        rng: np.random.Generator | None = None,
    ) -> ImageU8:
        """The robot camera's image when the encoders read ``q_encoder``.

        Args:
            q_encoder: (10,) encoder readings of the model's free joints [rad]; the true joints
                add the scene's offsets.
            world: the cleaning state to draw; default the scene as given.
            eye: ``"right"`` or ``"left"`` camera.
            rng: the sensor noise's random source; default a generator seeded by ``scene.seed``
                (the same image for the same arguments).

        Returns:
            (240, 320, 3) uint8 RGB (the camera's height, width): the table through the true
            kinematics and true lens, the floor and distractors around it, the wall above the
            horizon, lit by the scene's lighting, with sensor noise.

        Raises:
            JointValueError: ``q_encoder`` of the wrong length or not finite.
            UnknownFrameError: no camera ``eye``.
        """
        views = self._views_of(world)
        T = self.truth.camera_pose(q_encoder, eye)
        image, _ = self._render_camera(views, T, self.true_camera)
        return self._add_noise(np.asarray(cv2.LUT(image, self._lut), np.uint8), rng)

    def ground_truth_virtual(self, world: TableWorld | None = None) -> ImageU8:
        """The error-free virtual image (paper 1 eq. 3) of ``world``, straight from the textures.

        Pixel (column, row) shows the plane point x = row / h - 1, y = column / h - 2/3
        (h = 240 px/m), lit like the camera image, without noise.

        Returns:
            (240, 320, 3) uint8 RGB; a read-only cached array (copy it to draw on it).
        """
        return self._views_of(world).virtual

    def table_mask_virtual(self, inset_px: float = 1.0) -> NDArray[np.bool_]:
        """(240, 320) bool: virtual pixels whose centre lies ``inset_px`` [px] inside the table."""
        return table_mask_virtual(self.scene.table, self.frame, inset_px)

    # --- textures -----------------------------------------------------------------

    def _table_base(self) -> TableTexture:
        """The clean table with its grain and the distractors on it (never changes)."""
        table = self.scene.table
        workspace = TableWorkspace(
            table.x_range, table.y_range, table.x_range, table.y_range, (table.height,)
        )
        plain = TableTexture.plain(
            workspace, rgb=table.color, grain=self.settings.grain, seed=self.scene.seed
        )
        image = plain.image.copy()
        for item in self.scene.distractors:
            _draw_distractor(image, item, plain.x_min, plain.y_min, plain.texel_size)
        return TableTexture(image, plain.x_min, plain.y_min, plain.texel_size)

    def _surround_texture(self) -> TableTexture:
        """The plane off the table: blotchy floor and every distractor, at ``surround_texel``."""
        s = self.settings
        x0, x1, y0, y1 = s.surround_extent
        ts = s.surround_texel
        rows, cols = round((x1 - x0) / ts), round((y1 - y0) / ts)
        rng = np.random.default_rng([self.scene.seed, _FLOOR_STREAM])
        image = np.empty((rows, cols, 3), np.float32)
        image[:] = np.asarray(s.floor_rgb, np.float32)
        if s.floor_contrast > 0:
            white = rng.standard_normal((rows, cols)).astype(np.float32)
            noise = np.asarray(cv2.GaussianBlur(white, (0, 0), s.floor_feature / ts), np.float32)
            noise /= max(float(np.std(noise)), 1e-9)
            image += s.floor_contrast * noise[..., None]
        out = np.clip(image, 0, 255).astype(np.uint8)
        for item in self.scene.distractors:
            _draw_distractor(out, item, x0, y0, ts)
        return TableTexture(out, x0, y0, ts)

    def _world_state(self, world: TableWorld | None) -> TableWorld:
        if world is None:
            if self._initial_world is None:
                self._initial_world = TableWorld.from_scene(self.scene)
            return self._initial_world
        if not isinstance(world, TableWorld):
            raise SimulationError(f"world must be a TableWorld, got {type(world).__name__}")
        if world.initial_scene is not self.scene and world.initial_scene != self.scene:
            raise SimulationError(
                "the world was built from another scene than this renderer's; "
                "make the renderer with SceneRenderer(world.initial_scene)"
            )
        return world

    def _views_of(self, world: TableWorld | None) -> _Views:
        """The cached textures of a world state, built on a miss."""
        state = self._world_state(world)
        ink, lentils = state.ink, tuple(state.lentils)
        for key, (c_ink, c_lentils, views) in self._views.items():
            # The cache holds the state objects, so identity cannot be recycled while cached.
            if (
                c_ink is ink
                and len(c_lentils) == len(lentils)
                and all(a is b for a, b in zip(c_lentils, lentils, strict=True))
            ):
                self._views.move_to_end(key)
                return views
        views = self._build_views(ink, lentils)
        key = max(self._views, default=-1) + 1
        self._views[key] = (ink, lentils, views)
        if len(self._views) > self.settings.texture_cache:
            self._views.popitem(last=False)
        return views

    def _build_views(self, ink: InkGrid, lentils: tuple[LentilParticles, ...]) -> _Views:
        base = self._base
        image = base.image.copy()
        _blend_ink(image, ink, base)
        for particles in lentils:
            _draw_lentils(image, particles, base)
        texture = TableTexture(image, base.x_min, base.y_min, base.texel_size)
        pyramid = [image]
        for _ in range(MIP_LEVELS - 1):
            if min(pyramid[-1].shape[:2]) < 4:
                break
            pyramid.append(np.asarray(cv2.pyrDown(pyramid[-1])))
        virtual = self._render_virtual(texture, pyramid)
        virtual.setflags(write=False)
        return _Views(texture, pyramid, virtual)

    # --- sampling -----------------------------------------------------------------

    def _virtual_sampling_maps(self) -> tuple[NDArray[np.float32], NDArray[np.float32], int]:
        """Remap maps of the virtual image into the surround and the table's mip level."""
        xy = self.frame.pixels_to_table(self.frame.pixel_grid())
        footprint = 1.0 / self.frame.pixels_per_metre
        level = _mip_level(footprint, self._base.texel_size)
        surround = self._surround.table_to_texels(xy).astype(np.float32)
        table = (self._base.table_to_texels(xy) / 2.0**level).astype(np.float32)
        return surround, table, level

    def _render_virtual(self, texture: TableTexture, pyramid: list[ImageU8]) -> ImageU8:
        surround_map, table_map, level = self._virtual_maps
        out = _remap(self._surround.image, surround_map, self.settings.floor_rgb)
        _remap_over(pyramid[min(level, len(pyramid) - 1)], table_map, out)
        return np.asarray(cv2.LUT(out, self._lut))

    def _render_camera(
        self, views: _Views, T_root_camera: FloatArray, camera: PinholeCamera
    ) -> tuple[ImageU8, NDArray[np.bool_]]:
        """The unlit, noise-free camera image and its (H, W) mask of rays that meet the plane."""
        rays = _camera_rays(camera)
        R, o = T_root_camera[:3, :3], T_root_camera[:3, 3]
        h = self.scene.table.height
        dz = o[2] - h  # camera height above the plane [m]
        # A ray r = (x, y, 1) leaves along d = R r and meets z = h at o + t d, t = -dz / d_z:
        # its (x, y) there is ((o_xy d_z - dz d_xy) / d_z), a homography M of r.
        M = np.vstack([o[0] * R[2] - dz * R[0], o[1] * R[2] - dz * R[1], R[2]])
        d_z = R[2, 0] * rays.x + R[2, 1] * rays.y + np.float32(R[2, 2])
        # Meets the plane ahead (t = -dz / d_z > 0) within MAX_RAY_LENGTH (t |r| < L).
        hits = (np.float32(dz) * d_z < 0) & (
            np.float32(abs(dz)) * rays.norm < np.float32(MAX_RAY_LENGTH) * np.abs(d_z)
        )
        shape = (camera.height, camera.width)
        surround_map = _perspective_map(rays.xy, _texel_affine(self._surround, 0) @ M, shape)
        level = self._footprint_level(rays.sparse, R, o, h, camera)
        table_map = _perspective_map(rays.xy, _texel_affine(views.texture, level) @ M, shape)
        misses = ~hits.reshape(shape)
        any_miss = bool(misses.any())
        if any_miss:
            surround_map[misses] = -1e4
            table_map[misses] = -1e4
        out = _remap(self._surround.image, surround_map, self.settings.floor_rgb)
        _remap_over(views.pyramid[min(level, len(views.pyramid) - 1)], table_map, out)
        if any_miss:
            out[misses] = self.settings.wall_rgb
        return out, ~misses

    def _footprint_level(
        self, sparse: FloatArray, R: FloatArray, o: FloatArray, h: float, camera: PinholeCamera
    ) -> int:
        """Mip level of the median footprint of a pixel on the table (range / f / sqrt(cos))."""
        d = sparse @ R.T
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (h - o[2]) / d[:, 2]
        p = o[:2] + t[:, None] * d[:, :2]
        on = (t > 0) & np.isfinite(t) & self.scene.table.contains(p)
        if not on.any():
            return 0
        norm = np.linalg.norm(d[on], axis=1)
        cos_incidence = np.abs(d[on, 2]) / norm
        footprint = float(np.median(t[on] * norm / camera.fx / np.sqrt(np.maximum(cos_incidence, 1e-3))))
        return _mip_level(footprint, self._base.texel_size)

    # --- noise --------------------------------------------------------------------

    def _noise_bank(self) -> tuple[ImageU8, ImageU8] | None:
        """The shared noise bank of this renderer's settings and image size, or None without noise."""
        s = self.settings
        if s.noise_sigma <= 0:
            return None
        cam = self.true_camera
        return _noise_bank(
            s.noise_sigma, s.noise_bank, cam.height + s.noise_margin, cam.width + s.noise_margin
        )

    def _add_noise(self, image: ImageU8, rng: np.random.Generator | None) -> ImageU8:
        if self._noise is None:
            return np.asarray(image)
        if rng is None:
            rng = np.random.default_rng([self.scene.seed, _FRAME_STREAM])
        positive, negative = self._noise
        m = self.settings.noise_margin
        b, dy, dx = (int(v) for v in rng.integers(0, [len(positive), m + 1, m + 1]))
        h, w = image.shape[:2]
        # Saturating adds: where the noise is positive its negative part is 0 and vice versa,
        # so add-then-subtract is exactly clip(image + noise, 0, 255).
        out = cv2.add(image, np.ascontiguousarray(positive[b, dy : dy + h, dx : dx + w]))
        return np.asarray(cv2.subtract(out, np.ascontiguousarray(negative[b, dy : dy + h, dx : dx + w])))


# --------------------------------------------------------------------------- helpers


def table_mask_virtual(
    table: Table, frame: VirtualImageFrame = VIRTUAL_FRAME, inset_px: float = 1.0
) -> NDArray[np.bool_]:
    """(frame.height, frame.width) bool: virtual pixels whose centre lies ``inset_px`` inside ``table``.

    Args:
        table: the table rectangle [m].
        frame: the virtual image (paper 1 eq. 3).
        inset_px: margin inside the table edge [virtual px]; one pixel keeps the sampling
            filter off the floor.
    """
    xy = frame.pixels_to_table(frame.pixel_grid())
    d = inset_px / frame.pixels_per_metre
    (x0, x1), (y0, y1) = table.x_range, table.y_range
    x, y = xy[..., 0], xy[..., 1]
    return np.asarray((x > x0 + d) & (x < x1 - d) & (y > y0 + d) & (y < y1 - d))


@lru_cache(maxsize=4)
def _noise_bank(sigma: float, frames: int, height: int, width: int) -> tuple[ImageU8, ImageU8]:
    """(frames, height, width, 3) positive and negative parts of rounded Gaussian noise [RGB levels].

    Drawn once per process for all renderers (15 ms), from a fixed seed: a scene's seed picks
    which frame and offset each image takes, so images stay deterministic per scene seed.
    """
    rng = np.random.default_rng(_NOISE_STREAM)
    noise = np.rint(rng.standard_normal((frames, height, width, 3), dtype=np.float32) * np.float32(sigma))
    positive, negative = np.clip(noise, 0, 255).astype(np.uint8), np.clip(-noise, 0, 255).astype(np.uint8)
    positive.setflags(write=False)
    negative.setflags(write=False)
    return positive, negative


@lru_cache(maxsize=8)
def _camera_rays(camera: PinholeCamera) -> _Rays:
    """The undistorted ray of every pixel of a lens; shared by all renderers (30 ms to build)."""
    cols, rows = np.meshgrid(np.arange(camera.width, dtype=float), np.arange(camera.height, dtype=float))
    pixels = np.stack([cols.ravel(), rows.ravel()], axis=1)
    xy = camera.undistort_normalized(camera.pixels_to_normalized(pixels))
    xy32 = np.ascontiguousarray(xy, dtype=np.float32).reshape(-1, 1, 2)
    grid = np.zeros((camera.height, camera.width), bool)
    grid[_FOOTPRINT_STEP // 2 :: _FOOTPRINT_STEP, _FOOTPRINT_STEP // 2 :: _FOOTPRINT_STEP] = True
    sparse = np.column_stack([xy[grid.ravel()], np.ones(int(grid.sum()))])
    for array in (xy32, sparse):
        array.setflags(write=False)
    return _Rays(
        xy32,
        np.ascontiguousarray(xy32[:, 0, 0]),
        np.ascontiguousarray(xy32[:, 0, 1]),
        np.sqrt(xy32[:, 0, 0] ** 2 + xy32[:, 0, 1] ** 2 + 1.0).astype(np.float32),
        sparse,
    )


def _mip_level(footprint: float, texel_size: float) -> int:
    return int(np.clip(np.round(np.log2(max(footprint, 1e-9) / texel_size)), 0, MIP_LEVELS - 1))


def _texel_affine(texture: TableTexture, level: int) -> FloatArray:
    """(3, 3) plane (x, y, 1) [m] -> mip-level texel (column, row, 1) of ``texture``.

    Level-L texel i sits at level-0 texel 2^L i (``cv2.pyrDown`` centres its kernel
    on even texels), so level coordinates are level-0 coordinates / 2^L.
    """
    s = 1.0 / (texture.texel_size * 2.0**level)
    c = 0.5 / 2.0**level
    return np.array([[0.0, s, -texture.y_min * s - c], [s, 0.0, -texture.x_min * s - c], [0.0, 0.0, 1.0]])


def _perspective_map(xy: NDArray[np.float32], H: FloatArray, shape: tuple[int, int]) -> NDArray[np.float32]:
    """(H, W, 2) float32 remap map: the homography H applied to every ray (N, 1, 2)."""
    return np.asarray(cv2.perspectiveTransform(xy, H), np.float32).reshape(*shape, 2)


def _remap(src: ImageU8, mapping: NDArray[np.float32], border: RGB) -> ImageU8:
    return np.asarray(
        cv2.remap(
            src,
            mapping,
            None,
            cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=tuple(float(c) for c in border),
        )
    )


def _remap_over(src: ImageU8, mapping: NDArray[np.float32], dst: ImageU8) -> None:
    """Sample ``src`` into ``dst`` in place where the map falls on it (elsewhere ``dst`` stays)."""
    cv2.remap(src, mapping, None, cv2.INTER_LINEAR, dst=dst, borderMode=cv2.BORDER_TRANSPARENT)


def _lighting_lut(gain: float, tint: tuple[float, float, float]) -> ImageU8:
    """(1, 256, 3) per-channel look-up table of ``clip(round(gain * tint_c * v), 0, 255)``."""
    levels = np.arange(256, dtype=np.float64)[:, None] * (gain * np.asarray(tint, dtype=np.float64))[None, :]
    return np.clip(np.rint(levels), 0, 255).astype(np.uint8).reshape(1, 256, 3)


def _to_fixed(points_texel: FloatArray) -> NDArray[np.int32]:
    """(N, 2) texel (column, row) -> cv2 fixed-point int32 with :data:`_SHIFT` fractional bits.

    cv2 puts integer coordinate k at the centre of pixel k, as ``table_to_texels`` does.
    """
    return np.rint(points_texel * (1 << _SHIFT)).astype(np.int32)


def _distractor_outline(item: Distractor) -> FloatArray:
    """(K, 2) outline of a distractor in frame O [m]."""
    a, b = item.size[0] / 2, item.size[1] / 2
    if item.shape == "rectangle":
        local = np.array([[-a, -b], [a, -b], [a, b], [-a, b]])
    else:
        t = np.linspace(0.0, 2 * np.pi, _ELLIPSE_VERTICES, endpoint=False)
        local = np.column_stack([a * np.cos(t), b * np.sin(t)])
    c, s = math.cos(item.yaw), math.sin(item.yaw)
    return local @ np.array([[c, s], [-s, c]]) + np.asarray(item.center)


def _draw_distractor(image: ImageU8, item: Distractor, x_min: float, y_min: float, texel: float) -> None:
    """Fill a distractor into a top-view image whose texel (0, 0) centre is (x_min, y_min) + texel / 2."""
    outline = _distractor_outline(item)
    texels = np.column_stack([(outline[:, 1] - y_min) / texel - 0.5, (outline[:, 0] - x_min) / texel - 0.5])
    cv2.fillPoly(image, [_to_fixed(texels)], tuple(int(c) for c in item.color), cv2.LINE_AA, _SHIFT)


def _blend_ink(image: ImageU8, ink: InkGrid, texture: TableTexture) -> None:
    """Alpha-blend the ink left into the texture in place: rgb = (1 - a) table + a ink colour.

    ``a`` is the cell's ink in [0, 1] (the physics' ink left); its colour is that of
    the stroke drawn last over the cell. Edge cells under half covered carry no
    colour index; they take their neighbour's.
    """
    amount = ink.ink
    if not ink.colors or not (amount > 0).any():
        return
    index = ink.color_index
    shape = image.shape[:2]
    if amount.shape != shape:
        # A grid of another resolution: resample it onto the texels (same table rectangle).
        size = (shape[1], shape[0])
        amount = np.asarray(
            cv2.resize(amount.astype(np.float32), size, interpolation=cv2.INTER_LINEAR), np.float64
        )
        index = np.asarray(cv2.resize(index, size, interpolation=cv2.INTER_NEAREST), np.int16)
    rows, cols = np.nonzero(amount > 0)
    r0, r1, c0, c1 = rows.min(), rows.max() + 1, cols.min(), cols.max() + 1
    a = np.asarray(amount[r0:r1, c0:c1], np.float32)
    idx = np.asarray(index[r0:r1, c0:c1], np.int16)
    if (idx < 0).any():
        grown = cv2.dilate((idx + 1).astype(np.uint16), np.ones((3, 3), np.uint8)).astype(np.int16) - 1
        idx = np.where(idx >= 0, idx, np.where(grown >= 0, grown, 0))
    palette = np.asarray(ink.colors, np.float32)
    patch = image[r0:r1, c0:c1].astype(np.float32)
    blended = patch * (1.0 - a[..., None]) + palette[idx] * a[..., None]
    image[r0:r1, c0:c1] = np.clip(np.rint(blended), 0, 255).astype(np.uint8)


def _draw_lentils(image: ImageU8, particles: LentilParticles, texture: TableTexture) -> None:
    """Draw the lentils still on the table as antialiased discs of their radius, in place."""
    on = particles.positions[particles.on_table]
    if len(on) == 0:
        return
    centres = _to_fixed(texture.table_to_texels(on))
    radius = round(particles.radius / texture.texel_size * (1 << _SHIFT))
    color = tuple(int(c) for c in particles.color)
    for cx, cy in centres.tolist():
        cv2.circle(image, (cx, cy), radius, color, -1, cv2.LINE_AA, _SHIFT)
