"""A pinhole camera with radial and tangential lens distortion, as OpenCV models it.

A point (X, Y, Z) in the camera's optical frame (z forward, x right, y down) has
normalised coordinates (x, y) = (X / Z, Y / Z). With r^2 = x^2 + y^2 the lens
moves it to

    x_d = x (1 + k1 r^2 + k2 r^4) + 2 p1 x y + p2 (r^2 + 2 x^2)
    y_d = y (1 + k1 r^2 + k2 r^4) + p1 (r^2 + 2 y^2) + 2 p2 x y

and the pixel is (u, v) = (fx x_d + cx, fy y_d + cy), with OpenCV's pixel
convention (pixel centres at integer coordinates). This is OpenCV's model with
k3 = 0, which is what the iCub calibration files (``icubEyes.ini``) carry.

The defaults are the typical iCub right camera at 320 x 240 (DESIGN.md).
"""

from __future__ import annotations

import os
import re
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from tableclean.errors import CameraModelError, ImageFormatError
from tableclean.vision.atomic_files import write_text_atomic

FloatArray = NDArray[np.float64]

#: The ``icubEyes.ini`` section of the right camera (``..._LEFT`` for the left).
RIGHT_SECTION = "CAMERA_CALIBRATION_RIGHT"
LEFT_SECTION = "CAMERA_CALIBRATION_LEFT"
_INI_KEYS = ("w", "h", "fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2")
#: Newton steps of :meth:`PinholeCamera.undistort_points`; 3-5 reach 1e-12 inside the image.
_UNDISTORT_ITERATIONS = 20


@dataclass(frozen=True)
class PinholeCamera:
    """Intrinsics, distortion and image size of one camera.

    Attributes:
        width: image width [px].
        height: image height [px].
        fx: focal length along x [px].
        fy: focal length along y [px].
        cx: principal point, column [px].
        cy: principal point, row [px].
        k1: radial distortion, r^2 term.
        k2: radial distortion, r^4 term.
        p1: tangential distortion.
        p2: tangential distortion.

    Raises:
        CameraModelError: a non-positive size or focal length, a non-finite value,
            or a distortion so strong that the lens folds over inside the image.
    """

    width: int = 320
    height: int = 240
    fx: float = 225.9
    fy: float = 227.0
    cx: float = 157.9
    cy: float = 113.5
    k1: float = -0.35
    k2: float = 0.12
    p1: float = 0.0
    p2: float = 0.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
                raise CameraModelError(f"camera {f.name} must be a number; got {value!r}")
            if not np.isfinite(value):
                raise CameraModelError(f"camera {f.name} must be finite; got {value!r}")
        if (
            int(self.width) != self.width
            or int(self.height) != self.height
            or self.width < 2
            or self.height < 2
        ):
            raise CameraModelError(
                f"camera image size must be whole pixels >= 2; got {self.width} x {self.height}"
            )
        object.__setattr__(self, "width", int(self.width))
        object.__setattr__(self, "height", int(self.height))
        for name in ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2"):
            object.__setattr__(self, name, float(getattr(self, name)))
        if self.fx <= 0 or self.fy <= 0:
            raise CameraModelError(f"focal lengths must be positive [px]; got fx={self.fx}, fy={self.fy}")
        # The radial factor r (1 + k1 r^2 + k2 r^4) must grow with r up to the image
        # corners, or two scene directions land on one pixel.
        corners = np.array(
            [[0, 0], [self.width - 1, 0], [0, self.height - 1], [self.width - 1, self.height - 1]]
        )
        r2_max = float(
            np.max(((corners[:, 0] - self.cx) / self.fx) ** 2 + ((corners[:, 1] - self.cy) / self.fy) ** 2)
        )
        r2 = np.linspace(0.0, 2.0 * r2_max, 64)
        if np.any(1.0 + 3.0 * self.k1 * r2 + 5.0 * self.k2 * r2**2 <= 0.0):
            raise CameraModelError(
                f"distortion k1={self.k1}, k2={self.k2} folds the image over within the field of view; "
                "check the calibration values"
            )

    # --- matrices ----------------------------------------------------------------

    @property
    def K(self) -> FloatArray:
        """(3, 3) intrinsic matrix [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def dist_coeffs(self) -> FloatArray:
        """(5,) OpenCV distortion vector (k1, k2, p1, p2, k3 = 0)."""
        return np.array([self.k1, self.k2, self.p1, self.p2, 0.0])

    @property
    def size(self) -> tuple[int, int]:
        """(width, height) [px], OpenCV's ``dsize`` order."""
        return self.width, self.height

    def scaled(self, fx: float = 1.0, fy: float = 1.0) -> PinholeCamera:
        """This camera with its focal lengths multiplied by ``fx`` and ``fy``."""
        return replace(self, fx=self.fx * fx, fy=self.fy * fy)

    # --- points ------------------------------------------------------------------

    def distort_normalized(self, xy: FloatArray) -> FloatArray:
        """Apply the lens to normalised coordinates.

        Args:
            xy: (..., 2) ideal normalised coordinates (X / Z, Y / Z).

        Returns:
            (..., 2) distorted normalised coordinates (x_d, y_d).
        """
        x, y = xy[..., 0], xy[..., 1]
        r2 = x * x + y * y
        radial = 1.0 + r2 * (self.k1 + self.k2 * r2)
        xd = x * radial + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x)
        yd = y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y
        return np.stack([xd, yd], axis=-1)

    def project(self, points_camera: ArrayLike, *, distort: bool = True) -> FloatArray:
        """Pixels of 3-D points given in the camera's optical frame.

        Args:
            points_camera: (N, 3) points [m], z forward; every z must be positive.
            distort: apply the lens distortion (the real image); ``False`` gives the
                ideal pinhole pixel K [I | 0] X of paper 1 eq. 2.

        Returns:
            (N, 2) pixels (column, row) [px].

        Raises:
            CameraModelError: wrong shape, or a point not in front of the camera.
        """
        pts = np.asarray(points_camera, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise CameraModelError(f"points_camera must have shape (N, 3); got {pts.shape}")
        if np.any(pts[:, 2] <= 0.0):
            raise CameraModelError("every point must be in front of the camera (z > 0) to be projected")
        xy = pts[:, :2] / pts[:, 2:3]
        return self.normalized_to_pixels(self.distort_normalized(xy) if distort else xy)

    def normalized_to_pixels(self, xy: FloatArray) -> FloatArray:
        """(..., 2) normalised coordinates -> (..., 2) pixels, (fx x + cx, fy y + cy)."""
        return np.stack([self.fx * xy[..., 0] + self.cx, self.fy * xy[..., 1] + self.cy], axis=-1)

    def pixels_to_normalized(self, pixels: FloatArray) -> FloatArray:
        """(..., 2) pixels -> (..., 2) normalised coordinates, K^-1 (u, v, 1)."""
        return np.stack([(pixels[..., 0] - self.cx) / self.fx, (pixels[..., 1] - self.cy) / self.fy], axis=-1)

    def undistort_normalized(self, xy_distorted: FloatArray) -> FloatArray:
        """Invert the lens on normalised coordinates by Newton's method.

        OpenCV's ``cv2.undistortPoints`` runs a fixed-point iteration that stops
        at about 1e-3 px with iCub-strength distortion; Newton with the analytic
        2 x 2 Jacobian converges quadratically, to round-off.

        Args:
            xy_distorted: (..., 2) distorted normalised coordinates.

        Returns:
            (..., 2) ideal normalised coordinates.
        """
        target = np.asarray(xy_distorted, dtype=float)
        xy = target.copy()
        k1, k2, p1, p2 = self.k1, self.k2, self.p1, self.p2
        for _ in range(_UNDISTORT_ITERATIONS):
            x, y = xy[..., 0], xy[..., 1]
            r2 = x * x + y * y
            radial = 1.0 + r2 * (k1 + k2 * r2)
            dradial = 2.0 * (k1 + 2.0 * k2 * r2)  # d radial / d r2, times 2 for d r2 / dx = 2x
            residual = self.distort_normalized(xy) - target
            j00 = radial + x * x * dradial + 2.0 * p1 * y + 6.0 * p2 * x
            j01 = x * y * dradial + 2.0 * p1 * x + 2.0 * p2 * y
            j10 = x * y * dradial + 2.0 * p1 * x + 2.0 * p2 * y
            j11 = radial + y * y * dradial + 6.0 * p1 * y + 2.0 * p2 * x
            det = j00 * j11 - j01 * j10
            dx = (j11 * residual[..., 0] - j01 * residual[..., 1]) / det
            dy = (j00 * residual[..., 1] - j10 * residual[..., 0]) / det
            xy = xy - np.stack([dx, dy], axis=-1)
            if float(np.max(np.abs(residual), initial=0.0)) < 1e-14:
                break
        return xy

    def undistort_points(self, pixels: ArrayLike) -> FloatArray:
        """Ideal (undistorted) pixels of distorted image pixels.

        Args:
            pixels: (N, 2) pixels (column, row) of the real, distorted image [px].

        Returns:
            (N, 2) pixels of the same rays in the ideal pinhole image, K x_ideal [px].
        """
        pix = np.asarray(pixels, dtype=float)
        if pix.ndim != 2 or pix.shape[1] != 2:
            raise CameraModelError(f"pixels must have shape (N, 2); got {pix.shape}")
        return self.normalized_to_pixels(self.undistort_normalized(self.pixels_to_normalized(pix)))

    def distort_points(self, pixels: ArrayLike) -> FloatArray:
        """Distorted image pixels of ideal pinhole pixels (inverse of :meth:`undistort_points`).

        Args:
            pixels: (N, 2) ideal pixels [px].

        Returns:
            (N, 2) pixels of the real image [px].
        """
        pix = np.asarray(pixels, dtype=float)
        if pix.ndim != 2 or pix.shape[1] != 2:
            raise CameraModelError(f"pixels must have shape (N, 2); got {pix.shape}")
        return self.normalized_to_pixels(self.distort_normalized(self.pixels_to_normalized(pix)))

    def field_of_view_r2(self) -> float:
        """The largest squared ideal normalised radius r^2 that the image shows.

        It is taken over the undistorted image border, with a 5 % margin; rays
        beyond it fall outside the image (and the lens polynomial, fitted only
        inside, may fold back there).
        """
        w, h = self.width - 1.0, self.height - 1.0
        t = np.linspace(0.0, 1.0, 33)
        border = np.concatenate(
            [
                np.stack([t * w, np.zeros_like(t)], 1),
                np.stack([t * w, np.full_like(t, h)], 1),
                np.stack([np.zeros_like(t), t * h], 1),
                np.stack([np.full_like(t, w), t * h], 1),
            ]
        )
        ideal = self.undistort_normalized(self.pixels_to_normalized(border))
        return float(np.max(np.sum(ideal**2, axis=1))) * 1.05

    # --- images ------------------------------------------------------------------

    def check_image(self, image: object, name: str = "image") -> NDArray[np.uint8]:
        """Validate a camera image where it enters the library.

        Args:
            image: the image, (height, width, 3) RGB or (height, width) grey, uint8.
            name: what the image is, for the message.

        Returns:
            The same array.

        Raises:
            ImageFormatError: not a uint8 numpy array of this camera's size.
        """
        if not isinstance(image, np.ndarray):
            raise ImageFormatError(f"{name} must be a numpy uint8 array; got {type(image).__name__}")
        if image.dtype != np.uint8:
            raise ImageFormatError(
                f"{name} must be uint8 (0-255); got dtype {image.dtype}. "
                "Convert it, e.g. (img * 255).astype(np.uint8)."
            )
        if image.ndim not in (2, 3) or (image.ndim == 3 and image.shape[2] != 3):
            raise ImageFormatError(f"{name} must be (H, W, 3) RGB or (H, W) grey; got shape {image.shape}")
        if image.shape[:2] != (self.height, self.width):
            raise ImageFormatError(
                f"{name} must be {self.width} x {self.height} px (this camera's size); got "
                f"{image.shape[1]} x {image.shape[0]}. Resize it or load the matching calibration."
            )
        return image

    def undistort_image(self, image: NDArray[np.uint8]) -> NDArray[np.uint8]:
        """The image an ideal pinhole camera with the same K would see (``cv2.undistort``).

        Args:
            image: (height, width, 3) or (height, width) uint8 image of this camera.

        Returns:
            Undistorted image of the same shape; pixels with no source are black.
        """
        self.check_image(image)
        return np.asarray(cv2.undistort(image, self.K, self.dist_coeffs))

    # --- files -------------------------------------------------------------------

    def to_dict(self) -> dict[str, float | int]:
        """The camera as plain JSON-able values."""
        return asdict(self)

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> PinholeCamera:
        """Inverse of :meth:`to_dict`; unknown or missing keys are an error."""
        names = {f.name for f in fields(cls)}
        if not isinstance(values, dict) or set(values) != names:
            got = sorted(values) if isinstance(values, dict) else type(values).__name__
            raise CameraModelError(f"camera must have exactly the keys {sorted(names)}; got {got}")
        return cls(**values)

    def to_ini(self, section: str = RIGHT_SECTION) -> str:
        """The camera as an ``icubEyes.ini`` section (w, h, fx, fy, cx, cy, k1, k2, p1, p2)."""
        values = (
            self.width,
            self.height,
            self.fx,
            self.fy,
            self.cx,
            self.cy,
            self.k1,
            self.k2,
            self.p1,
            self.p2,
        )
        body = "\n".join(f"{key:<3}{value!r}" for key, value in zip(_INI_KEYS, values, strict=True))
        return f"[{section}]\nprojection pinhole\ndrawCenterCross 0\n{body}\n"

    @classmethod
    def from_ini(cls, text: str, section: str = RIGHT_SECTION) -> PinholeCamera:
        """Read one camera section of an iCub ``icubEyes.ini`` text.

        YARP ini files hold ``key value`` lines under ``[SECTION]`` headers, with
        ``//`` or ``#`` comments; keys other than the ten the model needs
        (``projection``, ``drawCenterCross``, ...) are ignored.

        Args:
            text: the file's text.
            section: ``CAMERA_CALIBRATION_RIGHT`` (default) or ``CAMERA_CALIBRATION_LEFT``.

        Raises:
            CameraModelError: the section or one of its ten keys is missing or not a number.
        """
        sections = _parse_ini(text)
        if section not in sections:
            available = ", ".join(sections) or "none"
            raise CameraModelError(f"no [{section}] section in the camera file; sections found: {available}")
        entries = sections[section]
        missing = [key for key in _INI_KEYS if key not in entries]
        if missing:
            raise CameraModelError(f"[{section}] lacks {', '.join(missing)}; it needs {', '.join(_INI_KEYS)}")
        values: dict[str, float] = {}
        for key in _INI_KEYS:
            try:
                values[key] = float(entries[key])
            except ValueError:
                raise CameraModelError(f"[{section}] {key} must be a number; got {entries[key]!r}") from None
        return cls(
            width=int(values["w"]),
            height=int(values["h"]),
            fx=values["fx"],
            fy=values["fy"],
            cx=values["cx"],
            cy=values["cy"],
            k1=values["k1"],
            k2=values["k2"],
            p1=values["p1"],
            p2=values["p2"],
        )

    @classmethod
    def load_ini(cls, path: str | os.PathLike[str], section: str = RIGHT_SECTION) -> PinholeCamera:
        """Load a camera from an ``icubEyes.ini`` file (see :meth:`from_ini`)."""
        try:
            text = Path(path).read_text(encoding="utf-8")
        except OSError as exc:
            raise CameraModelError(f"cannot read the camera file {path}: {exc}") from exc
        return cls.from_ini(text, section)

    def save_ini(self, path: str | os.PathLike[str], section: str = RIGHT_SECTION) -> None:
        """Write the camera as an ``icubEyes.ini`` section, atomically.

        If ``path`` exists, its other sections are kept as they are and only
        ``section`` is replaced (or appended).
        """
        target = Path(path)
        kept = ""
        if target.exists():
            kept = _drop_section(target.read_text(encoding="utf-8"), section).rstrip()
            kept = kept + "\n\n" if kept else ""
        write_text_atomic(target, kept + self.to_ini(section))


def _strip_comment(line: str) -> str:
    return re.split(r"//|#", line, maxsplit=1)[0].strip()


def _parse_ini(text: str) -> dict[str, dict[str, str]]:
    sections: dict[str, dict[str, str]] = {}
    current: dict[str, str] | None = None
    for raw in text.splitlines():
        line = _strip_comment(raw)
        if not line:
            continue
        header = re.fullmatch(r"\[([^\]]+)\]", line)
        if header:
            current = sections.setdefault(header.group(1).strip(), {})
            continue
        if current is not None:
            key, _, value = line.partition(" ")
            current[key.strip()] = value.strip()
    return sections


def _drop_section(text: str, section: str) -> str:
    out: list[str] = []
    skipping = False
    for raw in text.splitlines():
        header = re.fullmatch(r"\[([^\]]+)\]", _strip_comment(raw))
        if header:
            skipping = header.group(1).strip() == section
        if not skipping:
            out.append(raw)
    return "\n".join(out)
