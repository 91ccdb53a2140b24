"""The virtual bird's-eye camera of paper 1, section II-A (eqs. 1-4).

The robot's camera sees the table in perspective, from a pose that changes with
the joint values q. The virtual camera is a fixed camera looking straight down
on the table plane z = h_t of frame O; its image is 320 x 240 px at
h = 240 px/m and shows the 1 m x 4/3 m rectangle x in [-1, 0], y in [-2/3, 2/3]
(eq. 3): a table point (x, y) is the virtual pixel

    (column, row) = ((y + 2/3) h, (x + 1) h).

The homography H_virtual_robotcam maps ideal (undistorted) robot-camera pixels
to virtual pixels (eq. 1). It is fitted to four table points X(i) = (x, y, h_t)
projected into the robot camera by the forward kinematics and the intrinsics K
(eq. 2, z X_r = K [I | 0] T_camera_root(q) X) and into the virtual image by
eq. 3. A constant correction G (eq. 4, see :mod:`tableclean.vision.g_correction`)
may follow it: X'_v = G H X_r.

Pixels use OpenCV's convention: integer coordinates are pixel centres.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass
from typing import NamedTuple

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from tableclean.errors import CalibrationError, DegenerateMarkersError, TableNotInViewError
from tableclean.robots.robot_model import RobotModel
from tableclean.vision.homography import apply_homography, dlt_homography
from tableclean.vision.pinhole_camera import PinholeCamera

FloatArray = NDArray[np.float64]

#: Table points nearer the camera's image plane than this are not "in front" [m]:
#: about the iCub's eye radius.
MIN_DEPTH = 0.02
#: Fraction of the robot image the table must cover to count as in view: below
#: 2 % (a 45 x 35 px patch at 320 x 240) nothing useful can be warped.
MIN_VIEW_FRACTION = 0.02


@dataclass(frozen=True)
class VirtualImageFrame:
    """The fixed virtual image of paper 1 eq. 3.

    Attributes:
        width: image width [px] (320).
        height: image height [px] (240).
        pixels_per_metre: the scale h [px/m] (240).
        x_offset: x + x_offset is the row in metres [m] (1).
        y_offset: y + y_offset is the column in metres [m] (2/3).
    """

    width: int = 320
    height: int = 240
    pixels_per_metre: float = 240.0
    x_offset: float = 1.0
    y_offset: float = 2.0 / 3.0

    @property
    def size(self) -> tuple[int, int]:
        """(width, height) [px]."""
        return self.width, self.height

    @property
    def H_virtual_table(self) -> FloatArray:
        """(3, 3) the affine map of eq. 3 from table (x, y, 1) [m] to (column, row, 1) [px]."""
        h = self.pixels_per_metre
        return np.array([[0.0, h, h * self.y_offset], [h, 0.0, h * self.x_offset], [0.0, 0.0, 1.0]])

    def table_to_pixels(self, xy: ArrayLike) -> FloatArray:
        """Eq. 3: (..., 2) table points (x, y) [m] -> (..., 2) virtual pixels (column, row) [px]."""
        pts = np.asarray(xy, dtype=float)
        h = self.pixels_per_metre
        return np.stack([(pts[..., 1] + self.y_offset) * h, (pts[..., 0] + self.x_offset) * h], axis=-1)

    def pixels_to_table(self, pixels: ArrayLike) -> FloatArray:
        """Inverse of eq. 3: (..., 2) virtual pixels (column, row) [px] -> (..., 2) (x, y) [m]."""
        pix = np.asarray(pixels, dtype=float)
        h = self.pixels_per_metre
        return np.stack([pix[..., 1] / h - self.x_offset, pix[..., 0] / h - self.y_offset], axis=-1)

    def mirror_image(self, image: NDArray[np.uint8]) -> NDArray[np.uint8]:
        """The virtual image of the table mirrored across the robot's sagittal plane (y -> -y).

        Column u [px] of the result shows what column 2 u0 - u shows in ``image``, u0 =
        ``y_offset * pixels_per_metre`` the column of y = 0, so table points keep eq. 3
        exactly (``np.fliplr`` would shift them by one pixel). Columns whose mirror falls
        outside the image repeat the edge.

        Args:
            image: (height, width, C) or (height, width) virtual image.

        Returns:
            The mirrored image, same shape and dtype.
        """
        u0 = self.y_offset * self.pixels_per_metre
        cols = np.arange(self.width, dtype=np.float32)
        map_x = np.broadcast_to(np.float32(2.0 * u0) - cols, (self.height, self.width))
        map_y = np.broadcast_to(np.arange(self.height, dtype=np.float32)[:, None], (self.height, self.width))
        mirrored = cv2.remap(
            np.ascontiguousarray(image),
            np.ascontiguousarray(map_x),
            np.ascontiguousarray(map_y),
            cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_REPLICATE,
        )
        return mirrored.reshape(image.shape).astype(image.dtype, copy=False)

    def pixel_grid(self) -> FloatArray:
        """(height, width, 2) the (column, row) of every virtual pixel centre [px]."""
        cols, rows = np.meshgrid(np.arange(self.width, dtype=float), np.arange(self.height, dtype=float))
        return np.stack([cols, rows], axis=-1)


#: The virtual image of paper 1 (320 x 240, 240 px/m).
VIRTUAL_FRAME = VirtualImageFrame()


class HomographyInputs(NamedTuple):
    """The four point pairs behind H and the homography itself (paper 1 eqs. 1-3).

    Attributes:
        table_points: (4, 3) X(i) = (x, y, h_t) in frame O [m]: the table corners.
        robot_pixels: (4, 2) X_r(i), ideal robot-camera pixels of eq. 2 [px].
        virtual_pixels: (4, 2) X_v(i), virtual pixels of eq. 3 [px].
        H_virtual_robotcam: (3, 3) eq. 1, normalised (unit Frobenius norm).
        view_fraction: fraction of the robot image that the table covers.
    """

    table_points: FloatArray
    robot_pixels: FloatArray
    virtual_pixels: FloatArray
    H_virtual_robotcam: FloatArray
    view_fraction: float


class RemapMaps(NamedTuple):
    """Fixed-point maps of one ``cv2.remap`` that undistorts and warps at once.

    Attributes:
        map_xy: (240, 320, 2) int16 integer parts (``cv2.CV_16SC2``).
        map_frac: (240, 320) uint16 interpolation table indices.
        valid: (240, 320) bool, virtual pixels that see a robot-image pixel.
    """

    map_xy: NDArray[np.int16]
    map_frac: NDArray[np.uint16]
    valid: NDArray[np.bool_]


class VirtualCamera:
    """H from the kinematics, an optional G, and the warp into the virtual image.

    Args:
        robot: a robot model with a camera (``robot.camera_pose``), e.g. an
            :class:`~tableclean.robots.ICubArmModel`.
        camera: the robot camera's intrinsics and distortion (the model's belief).
        table_height: h_t, the table plane z in frame O [m].
        eye: which camera of ``robot``.
        G: (3, 3) the eq. 4 correction; default the identity (eq. 1 alone).
        frame: the virtual image (eq. 3).
        cache_size: how many (q, calibration) remap maps to keep.

    Raises:
        UnknownFrameError: ``robot`` has no camera ``eye``.
        TableNotInViewError: ``table_height`` is not finite.
        CalibrationError: ``G`` is not a finite invertible (3, 3) matrix.
    """

    def __init__(
        self,
        robot: RobotModel,
        camera: PinholeCamera | None = None,
        table_height: float = -0.10,
        *,
        eye: str = "right",
        G: ArrayLike | None = None,
        frame: VirtualImageFrame = VIRTUAL_FRAME,
        cache_size: int = 16,
    ) -> None:
        robot.camera_pose(robot.neutral(), eye)  # fails early, naming the available cameras
        if not np.isfinite(table_height):
            raise TableNotInViewError(f"table_height must be finite [m]; got {table_height!r}")
        G_arr = np.eye(3) if G is None else np.array(G, dtype=float)
        if G_arr.shape != (3, 3) or not np.isfinite(G_arr).all() or abs(np.linalg.det(G_arr)) < 1e-12:
            raise CalibrationError(f"G must be a finite invertible (3, 3) homography; got {G_arr!r}")
        self.robot = robot
        self.camera = camera or PinholeCamera()
        self.table_height = float(table_height)
        self.eye = eye
        self.G = G_arr / G_arr[2, 2] if abs(G_arr[2, 2]) > 1e-12 else G_arr
        self.frame = frame
        self.cache_size = max(1, int(cache_size))
        self._maps: OrderedDict[tuple[bytes, bytes], RemapMaps] = OrderedDict()
        self._virtual_grid = frame.pixel_grid().reshape(-1, 2)
        self._fov_r2 = self.camera.field_of_view_r2()

    def with_correction(self, G: ArrayLike | None) -> VirtualCamera:
        """The same virtual camera with another eq. 4 correction G (3, 3)."""
        return VirtualCamera(
            self.robot,
            self.camera,
            self.table_height,
            eye=self.eye,
            G=G,
            frame=self.frame,
            cache_size=self.cache_size,
        )

    # --- eqs. 1-3 ----------------------------------------------------------------

    def table_corners(self) -> FloatArray:
        """(4, 3) the table rectangle's corners at z = h_t in frame O [m]: the four X(i)."""
        (x0, x1), (y0, y1) = self.robot.workspace.table_x, self.robot.workspace.table_y
        xy = np.array([[x0, y0], [x0, y1], [x1, y1], [x1, y0]])
        return np.column_stack([xy, np.full(4, self.table_height)])

    def homography_inputs(self, q: ArrayLike) -> HomographyInputs:
        """Eqs. 1-3 for one posture: the four point pairs and H_virtual_robotcam.

        Args:
            q: (n,) joint values of ``robot`` [rad] (encoder readings).

        Raises:
            TableNotInViewError: the table plane is not in front of the camera, or
                covers less than :data:`MIN_VIEW_FRACTION` of the image.
        """
        T_root_camera = self.robot.camera_pose(q, self.eye)
        corners = self.table_corners()
        fraction = self._view_fraction(T_root_camera, corners)
        if fraction < MIN_VIEW_FRACTION:
            raise TableNotInViewError(
                f"the table (z = {self.table_height:+.3f} m) covers {100 * fraction:.1f} % of the "
                f"{self.eye} camera image at this posture, below the {100 * MIN_VIEW_FRACTION:.0f} % "
                "needed for H (paper 1 eq. 1). Move the torso or head so that the camera looks at the table."
            )
        # eq. 2: z X_r = K [I | 0] T_camera_root X; X_r may have any non-zero z.
        points_camera = _to_camera(T_root_camera, corners)
        homogeneous = points_camera @ self.camera.K.T
        robot_pixels = homogeneous[:, :2] / homogeneous[:, 2:3]
        virtual_pixels = self.frame.table_to_pixels(corners[:, :2])  # eq. 3
        try:
            fit = dlt_homography(robot_pixels, virtual_pixels)
        except DegenerateMarkersError as exc:
            raise TableNotInViewError(f"H is degenerate at this posture: {exc}") from exc
        return HomographyInputs(corners, robot_pixels, virtual_pixels, fit.H, fraction)

    def H_virtual_robotcam(self, q: ArrayLike) -> FloatArray:
        """(3, 3) G H(q): ideal robot-camera pixels -> (corrected) virtual pixels (eqs. 1 and 4)."""
        GH = self.G @ self.homography_inputs(q).H_virtual_robotcam
        return np.asarray(GH / GH[2, 2])

    def _view_fraction(self, T_root_camera: FloatArray, corners: FloatArray) -> float:
        """Fraction of the (ideal) image covered by the table polygon in front of the camera."""
        depth = _to_camera(T_root_camera, corners)[:, 2]
        polygon = _clip_polygon(corners, depth - MIN_DEPTH)
        if len(polygon) < 3:
            return 0.0
        pc = _to_camera(T_root_camera, polygon)
        pixels = self.camera.normalized_to_pixels(pc[:, :2] / pc[:, 2:3]).astype(np.float32)
        hull = cv2.convexHull(pixels)
        w, h = self.camera.size
        image = np.array([[0, 0], [w - 1, 0], [w - 1, h - 1], [0, h - 1]], dtype=np.float32)
        area, _ = cv2.intersectConvexConvex(hull, image.reshape(-1, 1, 2))
        return float(area) / float((w - 1) * (h - 1))

    # --- the warp ----------------------------------------------------------------

    def remap_maps(self, q: ArrayLike) -> RemapMaps:
        """The single-remap maps for posture ``q``, cached per (q, G).

        Every virtual pixel X'_v goes back through (G H)^-1 to an ideal robot
        pixel, then through the lens model to the distorted pixel it samples, so
        undistortion and the eq. 4 warp cost one ``cv2.remap``.

        Args:
            q: (n,) joint values [rad].
        """
        q_arr = self.robot.check_q(q, within_limits=False)
        key = (q_arr.tobytes(), self.G.tobytes())
        maps = self._maps.get(key)
        if maps is not None:
            self._maps.move_to_end(key)
            return maps
        maps = self._build_maps(q_arr)
        self._maps[key] = maps
        if len(self._maps) > self.cache_size:
            self._maps.popitem(last=False)
        return maps

    def _build_maps(self, q: FloatArray) -> RemapMaps:
        inputs = self.homography_inputs(q)
        robot_from_virtual = np.linalg.inv(self.G @ inputs.H_virtual_robotcam)
        homogeneous = self._virtual_grid @ robot_from_virtual[:, :2].T + robot_from_virtual[:, 2]
        # The homogeneous w has the sign of the depth times a constant; a table
        # corner in front of the camera (one is, since the table is in view) sets it.
        corner_w = inputs.virtual_pixels @ robot_from_virtual[2, :2] + robot_from_virtual[2, 2]
        T_root_camera = self.robot.camera_pose(q, self.eye)
        corner_depth = _to_camera(T_root_camera, inputs.table_points)[:, 2]
        sign = np.sign(corner_w[int(np.argmax(corner_depth))])
        w = homogeneous[:, 2]
        in_front = w * sign > 1e-9
        # whole-array arithmetic (no boolean gathers): invalid pixels are masked at the end
        ideal = homogeneous[:, :2] / np.where(in_front, w, 1.0)[:, None]
        normalized = self.camera.pixels_to_normalized(ideal)
        # Beyond the field of view the lens polynomial may fold back into the image.
        in_fov = in_front & (np.einsum("ij,ij->i", normalized, normalized) <= self._fov_r2)
        pixels = self.camera.normalized_to_pixels(self.camera.distort_normalized(normalized))
        w_img, h_img = self.camera.size
        x, y = pixels[:, 0], pixels[:, 1]
        inside = in_fov & (x > -1) & (x < w_img) & (y > -1) & (y < h_img)
        pixels[~inside] = -10.0  # off-image: remap's constant border (black)
        shape = (self.frame.height, self.frame.width)
        map_x = pixels[:, 0].reshape(shape).astype(np.float32)
        map_y = pixels[:, 1].reshape(shape).astype(np.float32)
        map_xy, map_frac = cv2.convertMaps(map_x, map_y, cv2.CV_16SC2)
        return RemapMaps(np.asarray(map_xy, np.int16), np.asarray(map_frac, np.uint16), inside.reshape(shape))

    def warp(self, image: NDArray[np.uint8], q: ArrayLike) -> NDArray[np.uint8]:
        """The virtual image of a robot-camera image: undistortion and G H in one remap.

        Args:
            image: (height, width, 3) RGB or (height, width) grey uint8 image of
                ``camera``, taken at posture ``q``.
            q: (n,) joint values [rad] when the image was taken.

        Returns:
            (240, 320, 3) or (240, 320) uint8 virtual image; black where the robot
            camera does not see.

        Raises:
            ImageFormatError: the image does not match ``camera``.
            TableNotInViewError: the table is not in view at ``q``.
        """
        self.camera.check_image(image)
        maps = self.remap_maps(q)
        return np.asarray(
            cv2.remap(image, maps.map_xy, maps.map_frac, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
        )

    # --- pixels <-> metres --------------------------------------------------------

    def robot_pixels_to_virtual(self, pixels: ArrayLike, q: ArrayLike) -> FloatArray:
        """(N, 2) distorted robot-camera pixels -> (N, 2) virtual pixels X'_v = G H X_r [px]."""
        return apply_homography(self.H_virtual_robotcam(q), self.camera.undistort_points(pixels))

    def virtual_pixels_to_robot(self, pixels: ArrayLike, q: ArrayLike) -> FloatArray:
        """(N, 2) virtual pixels -> (N, 2) distorted robot-camera pixels [px] (inverse chain)."""
        ideal = apply_homography(np.linalg.inv(self.H_virtual_robotcam(q)), pixels)
        return self.camera.distort_points(ideal)

    def robot_pixels_to_table(self, pixels: ArrayLike, q: ArrayLike) -> FloatArray:
        """(N, 2) distorted robot-camera pixels -> (N, 2) table points (x, y) [m]."""
        return self.frame.pixels_to_table(self.robot_pixels_to_virtual(pixels, q))

    def table_to_robot_pixels(self, xy: ArrayLike, q: ArrayLike) -> FloatArray:
        """(N, 2) table points (x, y) [m] -> (N, 2) distorted robot-camera pixels [px].

        With G the identity this is eq. 2 followed by the lens: where the model
        says the point appears.
        """
        return self.virtual_pixels_to_robot(self.frame.table_to_pixels(xy), q)


def _to_camera(T_root_camera: FloatArray, points_root: FloatArray) -> FloatArray:
    """(N, 3) points in frame O -> (N, 3) the same points in the camera frame [m]."""
    R, t = T_root_camera[:3, :3], T_root_camera[:3, 3]
    return np.asarray((points_root - t) @ R)


def _clip_polygon(vertices: FloatArray, signed: FloatArray) -> FloatArray:
    """Sutherland-Hodgman clip of a convex polygon (N, 3) to ``signed >= 0`` (N,)."""
    out: list[FloatArray] = []
    n = len(vertices)
    for i in range(n):
        a, b = vertices[i], vertices[(i + 1) % n]
        sa, sb = signed[i], signed[(i + 1) % n]
        if sa >= 0:
            out.append(a)
        if (sa >= 0) != (sb >= 0):
            out.append(a + (b - a) * (sa / (sa - sb)))
    return np.array(out).reshape(-1, 3)
