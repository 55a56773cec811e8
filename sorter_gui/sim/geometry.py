"""The simulated camera's mounting: a known table→image homography and optional lens distortion.

The camera looks straight down at the table with image "up" pointing along the arm's +x
(away from the base), so image +u runs along table -y. The mounting is slightly imperfect on
purpose, as a real one is: the view centre is offset from the nominal point, the camera is
rotated a little about its optical axis and tilted a little (a weak perspective term).

Lens distortion uses OpenCV's radial model (``k1``, ``k2``) around the principal point, so the
calibration code's lens model (``cv2.undistortPoints``) describes it exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import ArrayLike

from sorter_gui.calibration.mapping import apply_homography

DEFAULT_WIDTH = 1280
DEFAULT_HEIGHT = 1024


@dataclass(frozen=True)
class CameraMount:
    """Where the camera sits over the table, independent of the image resolution.

    ``view_mm`` (along image u, along image v) is the table area every resolution is guaranteed
    to see; an image whose aspect ratio differs from it sees a little more in one direction.
    ``tilt_per_mm`` are the perspective coefficients of the slightly tilted camera (1/mm).
    ``k1``/``k2`` are radial distortion coefficients relative to a focal length of
    ``focal_factor`` x the image width (0 = an ideal lens).
    """

    center_mm: tuple[float, float] = (221.5, -1.8)
    view_mm: tuple[float, float] = (186.0, 148.8)
    rotation_deg: float = 1.6
    tilt_per_mm: tuple[float, float] = (6e-5, -4e-5)
    principal_offset_px: tuple[float, float] = (6.0, -4.0)  # at 1280 px wide; scaled with width
    k1: float = 0.0
    k2: float = 0.0
    focal_factor: float = 1.2

    def __post_init__(self) -> None:
        if not (self.view_mm[0] > 0 and self.view_mm[1] > 0):
            raise ValueError(f"CameraMount.view_mm must be positive, got {self.view_mm}")

    @property
    def has_distortion(self) -> bool:
        return self.k1 != 0.0 or self.k2 != 0.0

    def geometry(self, width: int = DEFAULT_WIDTH, height: int = DEFAULT_HEIGHT) -> CameraGeometry:
        return CameraGeometry(self, width, height)

    def table_from_camera_axes(self, eu_ev: ArrayLike) -> np.ndarray:
        """Camera-aligned metric coordinates (mm along image u, v, no tilt) → table (x, y) mm;
        the rotation is CCW on screen."""
        q = np.asarray(eu_ev, dtype=np.float64).reshape(-1, 2)
        c, s = math.cos(math.radians(self.rotation_deg)), math.sin(math.radians(self.rotation_deg))
        a = c * q[:, 0] - s * q[:, 1]
        b = s * q[:, 0] + c * q[:, 1]
        return np.column_stack([self.center_mm[0] - b, self.center_mm[1] - a])


class CameraGeometry:
    """The mounting at one resolution: homographies, distortion and the remap tables."""

    def __init__(self, mount: CameraMount, width: int, height: int) -> None:
        if int(width) < 16 or int(height) < 16:
            raise ValueError(
                f"camera resolution must be at least 16x16 pixels, got {width}x{height}"
            )
        self.mount = mount
        self.width = int(width)
        self.height = int(height)
        self.scale_px_per_mm = min(self.width / mount.view_mm[0], self.height / mount.view_mm[1])
        ppu = self.width / DEFAULT_WIDTH
        self.principal = (
            self.width / 2.0 + mount.principal_offset_px[0] * ppu,
            self.height / 2.0 + mount.principal_offset_px[1] * ppu,
        )
        self.table_to_pixel_h = self._build_homography()
        self.pixel_to_table_h = np.linalg.inv(self.table_to_pixel_h)
        self.pixel_to_table_h /= self.pixel_to_table_h[2, 2]
        f = mount.focal_factor * self.width
        self.camera_matrix = np.array(
            [[f, 0.0, self.principal[0]], [0.0, f, self.principal[1]], [0.0, 0.0, 1.0]]
        )
        self.dist_coeffs = np.array([mount.k1, mount.k2, 0.0, 0.0, 0.0])
        self._remap: tuple[np.ndarray, np.ndarray] | None = None

    def _build_homography(self) -> np.ndarray:
        m = self.mount
        c, s = math.cos(math.radians(m.rotation_deg)), math.sin(math.radians(m.rotation_deg))
        # table (x, y, 1) → camera axes (a, b) → rotated metric (eu, ev)
        to_axes = np.array(
            [[0.0, -1.0, m.center_mm[1]], [-1.0, 0.0, m.center_mm[0]], [0.0, 0.0, 1.0]]
        )
        rot = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
        tilt = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [m.tilt_per_mm[0], m.tilt_per_mm[1], 1]])
        k = self.scale_px_per_mm
        to_px = np.array(
            [[k, 0.0, self.principal[0]], [0.0, k, self.principal[1]], [0.0, 0.0, 1.0]]
        )
        h = to_px @ tilt @ rot @ to_axes
        return h / h[2, 2]

    # --- points -----------------------------------------------------------------------
    def table_to_ideal_pixel(self, xy: ArrayLike) -> np.ndarray:
        return apply_homography(self.table_to_pixel_h, xy)

    def distort(self, uv: ArrayLike) -> np.ndarray:
        """Ideal pinhole pixels → observed pixels (identity without distortion)."""
        pts = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        if not self.mount.has_distortion:
            return pts.copy()
        f = self.camera_matrix[0, 0]
        c = np.asarray(self.principal)
        n = (pts - c) / f
        r2 = np.sum(n * n, axis=1, keepdims=True)
        factor = 1.0 + self.mount.k1 * r2 + self.mount.k2 * r2 * r2
        return c + f * n * factor

    def undistort(self, uv: ArrayLike) -> np.ndarray:
        """Observed pixels → ideal pinhole pixels."""
        pts = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        if not self.mount.has_distortion or len(pts) == 0:
            return pts.copy()
        criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-10)
        out = cv2.undistortPoints(
            pts.reshape(-1, 1, 2),
            self.camera_matrix,
            self.dist_coeffs,
            P=self.camera_matrix,
            criteria=criteria,
        )
        return out.reshape(-1, 2)

    def table_to_pixel(self, xy: ArrayLike) -> np.ndarray:
        """Table mm → observed pixel (distortion included when the mount has it)."""
        return self.distort(self.table_to_ideal_pixel(xy))

    def pixel_to_table(self, uv: ArrayLike) -> np.ndarray:
        return apply_homography(self.pixel_to_table_h, self.undistort(uv))

    def local_affine(self, x: float, y: float) -> np.ndarray:
        """2x2 Jacobian d(u, v)/d(x, y) (px per mm) of the ideal mapping at table point (x, y)."""
        e = 0.5
        pts = np.array([[x + e, y], [x - e, y], [x, y + e], [x, y - e]])
        uv = self.table_to_ideal_pixel(pts)
        return np.column_stack([uv[0] - uv[1], uv[2] - uv[3]]) / (2 * e)

    def remap_tables(self) -> tuple[np.ndarray, np.ndarray]:
        """Fixed-point maps for ``cv2.remap``: observed pixel ← ideal pixel (computed once)."""
        if self._remap is None:
            us, vs = np.meshgrid(
                np.arange(self.width, dtype=np.float64), np.arange(self.height, dtype=np.float64)
            )
            ideal = self.undistort(np.column_stack([us.ravel(), vs.ravel()]))
            mx = ideal[:, 0].reshape(self.height, self.width).astype(np.float32)
            my = ideal[:, 1].reshape(self.height, self.width).astype(np.float32)
            self._remap = cv2.convertMaps(mx, my, cv2.CV_16SC2)
        return self._remap

    def apply_distortion(self, ideal_image: np.ndarray) -> np.ndarray:
        """Turn an image rendered through the ideal homography into what the lens would show."""
        if not self.mount.has_distortion:
            return ideal_image
        m1, m2 = self.remap_tables()
        return cv2.remap(ideal_image, m1, m2, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)

    def view_polygon_mm(self) -> np.ndarray:
        """The table area the (ideal) image covers, as four corners in mm."""
        corners = np.array(
            [[0, 0], [self.width, 0], [self.width, self.height], [0, self.height]], float
        )
        return apply_homography(self.pixel_to_table_h, corners)
