"""The planar renderer: the table texture seen by a camera, or by the virtual camera.

For every pixel of the robot's camera, the ray through it (the lens distortion
inverted) is cut with the table plane z = h_t of frame O; the texel there is
the pixel's colour. Rays that hit the plane off the table see the floor colour,
rays that never reach the plane (above the horizon) the wall colour. Only the
plane is drawn: the robot's own arm does not occlude it.

Both the camera image and the ground-truth virtual image (paper 1 eq. 3,
rendered straight from the texture, with no camera in between) are single
``cv2.remap`` calls into a mip pyramid of the texture; the level is picked from
the median footprint of a pixel on the table, so the texture is pre-filtered as
a camera's pixel integrates it.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from tableclean.errors import SimulationError
from tableclean.sim.table_texture import TableTexture
from tableclean.vision.pinhole_camera import PinholeCamera
from tableclean.vision.virtual_camera import VIRTUAL_FRAME, VirtualImageFrame

FloatArray = NDArray[np.float64]

#: Mip levels kept (1, 2, 4, 8, 16 texels per level texel): up to 16 mm per
#: texel, the footprint of a 320 x 240 pixel about 3.5 m away.
MIP_LEVELS = 5
#: Rays that meet the plane farther than this are treated as above the horizon [m].
MAX_RAY_LENGTH = 10.0


@dataclass(frozen=True)
class RenderSettings:
    """Colours of what is not the table.

    Attributes:
        floor_rgb: the floor around the table, where rays hit the plane off the table.
        wall_rgb: where rays do not reach the plane.
    """

    floor_rgb: tuple[int, int, int] = (92, 88, 84)
    wall_rgb: tuple[int, int, int] = (168, 172, 178)


class PlanarRenderer:
    """Renders one table texture at height h_t into cameras.

    Args:
        texture: the table's top view.
        table_height: h_t, the plane z in frame O [m].
        settings: colours off the table.
    """

    def __init__(
        self, texture: TableTexture, table_height: float, settings: RenderSettings | None = None
    ) -> None:
        if not np.isfinite(table_height):
            raise SimulationError(f"table_height must be finite [m]; got {table_height!r}")
        self.texture = texture
        self.table_height = float(table_height)
        self.settings = settings or RenderSettings()
        self._pyramid = [texture.image]
        for _ in range(MIP_LEVELS - 1):
            if min(self._pyramid[-1].shape[:2]) < 4:
                break
            self._pyramid.append(np.asarray(cv2.pyrDown(self._pyramid[-1])))
        self._rays: dict[PinholeCamera, FloatArray] = {}

    def _camera_rays(self, camera: PinholeCamera) -> FloatArray:
        """(H * W, 3) ray directions of every pixel in the camera frame, z = 1; cached."""
        rays = self._rays.get(camera)
        if rays is None:
            cols, rows = np.meshgrid(
                np.arange(camera.width, dtype=float), np.arange(camera.height, dtype=float)
            )
            pixels = np.stack([cols.ravel(), rows.ravel()], axis=1)
            xy = camera.undistort_normalized(camera.pixels_to_normalized(pixels))
            rays = np.column_stack([xy, np.ones(len(xy))])
            self._rays[camera] = rays
        return rays

    def _sample(
        self, xy: FloatArray, valid: NDArray[np.bool_], footprint: float, shape: tuple[int, int]
    ) -> NDArray[np.uint8]:
        """Texels at table points xy (M, 2) [m], from the mip level of ``footprint`` [m]."""
        level = int(
            np.clip(
                np.round(np.log2(max(footprint, 1e-9) / self.texture.texel_size)), 0, len(self._pyramid) - 1
            )
        )
        scale = 2.0**level
        texels = self.texture.table_to_texels(xy)
        # cv2.pyrDown centres its 5-tap kernel on even texels: level-L texel i sits
        # at level-0 texel 2^L i
        coords = texels / scale
        coords[~valid] = -1e4
        map_x = coords[:, 0].reshape(shape).astype(np.float32)
        map_y = coords[:, 1].reshape(shape).astype(np.float32)
        image = cv2.remap(
            self._pyramid[level],
            map_x,
            map_y,
            cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=tuple(float(c) for c in self.settings.floor_rgb),
        )
        return np.asarray(image)

    def render_camera(self, T_root_camera: FloatArray, camera: PinholeCamera) -> NDArray[np.uint8]:
        """The image a real (distorted) camera at ``T_root_camera`` takes of the table.

        Args:
            T_root_camera: (4, 4) the camera's optical frame in frame O (the TRUE pose).
            camera: the TRUE intrinsics and distortion.

        Returns:
            (camera.height, camera.width, 3) uint8 RGB image.
        """
        T = np.asarray(T_root_camera, dtype=float)
        if T.shape != (4, 4) or not np.isfinite(T).all():
            raise SimulationError(f"T_root_camera must be a finite (4, 4) transform; got shape {T.shape}")
        rays = self._camera_rays(camera)
        directions = rays @ T[:3, :3].T
        origin = T[:3, 3]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (self.table_height - origin[2]) / directions[:, 2]
        hits = np.isfinite(t) & (t > 0) & (t * np.linalg.norm(directions, axis=1) < MAX_RAY_LENGTH)
        xy = origin[:2] + np.where(hits, t, 0.0)[:, None] * directions[:, :2]
        # pixel footprint on the table: range / f, stretched by the incidence angle
        lengths = t[hits] * np.linalg.norm(directions[hits], axis=1)
        cos_incidence = np.abs(directions[hits, 2]) / np.linalg.norm(directions[hits], axis=1)
        footprint = (
            float(np.median(lengths / camera.fx / np.sqrt(np.maximum(cos_incidence, 1e-3))))
            if hits.any()
            else 1.0
        )
        image = self._sample(xy, hits, footprint, (camera.height, camera.width))
        image.reshape(-1, 3)[~hits] = self.settings.wall_rgb
        return image

    def render_virtual(self, frame: VirtualImageFrame = VIRTUAL_FRAME) -> NDArray[np.uint8]:
        """The ground-truth virtual image (paper 1 eq. 3), straight from the texture.

        Returns:
            (frame.height, frame.width, 3) uint8 RGB image.
        """
        xy = frame.pixels_to_table(frame.pixel_grid().reshape(-1, 2))
        valid = np.ones(len(xy), dtype=bool)
        return self._sample(xy, valid, 1.0 / frame.pixels_per_metre, (frame.height, frame.width))

    def table_mask_virtual(
        self, frame: VirtualImageFrame = VIRTUAL_FRAME, inset_px: float = 1.0
    ) -> NDArray[np.bool_]:
        """(frame.height, frame.width) True where the virtual image shows only table.

        Args:
            frame: the virtual image.
            inset_px: keep pixels whose centre lies this far inside the table edge
                [virtual px]; one pixel keeps the sampling filter off the floor.
        """
        xy = frame.pixels_to_table(frame.pixel_grid())
        tex, d = self.texture, inset_px / frame.pixels_per_metre
        x, y = xy[..., 0], xy[..., 1]
        return np.asarray(
            (x > tex.x_min + d) & (x < tex.x_max - d) & (y > tex.y_min + d) & (y < tex.y_max - d)
        )
