"""The one small interface the sorting job uses to turn pixels into arm coordinates."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from sorter_gui.calibration.lens import LensModel
from sorter_gui.domain.angles import gripper_r_for_part


def apply_homography(h: np.ndarray, points: ArrayLike) -> np.ndarray:
    """Map (N, 2) points through a 3x3 homography."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    homog = np.hstack([pts, np.ones((len(pts), 1))]) @ np.asarray(h, dtype=np.float64).T
    return homog[:, :2] / homog[:, 2:3]


@dataclass(frozen=True)
class PlanarMapping:
    """Image pixel (u, v) ↔ table (x, y) mm through a homography, plus the gripper mounting.

    ``pixel_to_table`` is the 3x3 homography from pixels to millimetres. Angles in the image are
    counter-clockwise on screen (v points down); on the table, counter-clockwise seen from above.

    ``lens`` (optional) corrects lens distortion first: observed pixels are undistorted, then the
    homography maps the ideal pixels to the table.
    """

    pixel_to_table_h: np.ndarray
    gripper_offset_deg: float = 0.0
    lens: LensModel | None = None

    def __post_init__(self) -> None:
        h = np.asarray(self.pixel_to_table_h, dtype=np.float64)
        if h.shape != (3, 3) or not np.all(np.isfinite(h)) or abs(np.linalg.det(h)) < 1e-12:
            raise ValueError(f"a homography must be a finite, invertible 3x3 matrix, got {h!r}")
        object.__setattr__(self, "pixel_to_table_h", h / h[2, 2])
        if self.lens is not None and not isinstance(self.lens, LensModel):
            raise ValueError(f"lens must be a LensModel or None, got {type(self.lens).__name__}")

    @property
    def table_to_pixel_h(self) -> np.ndarray:
        return np.linalg.inv(self.pixel_to_table_h)

    def pixel_to_table(self, uv: ArrayLike) -> np.ndarray:
        if self.lens is not None:
            uv = self.lens.undistort(uv)
        return apply_homography(self.pixel_to_table_h, uv)

    def table_to_pixel(self, xy: ArrayLike) -> np.ndarray:
        uv = apply_homography(self.table_to_pixel_h, xy)
        return uv if self.lens is None else self.lens.distort(uv)

    def jacobian(self, u: float, v: float, step_px: float = 0.5) -> np.ndarray:
        """d(x, y)/d(u, v) in mm per pixel at pixel (u, v), by central differences."""
        p = np.array([u, v], dtype=np.float64)
        e = np.eye(2) * step_px
        t = self.pixel_to_table(np.stack([p + e[0], p - e[0], p + e[1], p - e[1]]))
        return np.column_stack([t[0] - t[1], t[2] - t[3]]) / (2 * step_px)

    def table_angle(self, u: float, v: float, image_angle_deg: float) -> float:
        """The table angle (deg, CCW from +x, in [0, 180)) of an axis drawn at ``image_angle_deg``
        through pixel (u, v), pushed through the mapping's local Jacobian."""
        a = math.radians(image_angle_deg)
        step = 1.0
        p0 = np.array([u, v], dtype=np.float64)
        p1 = p0 + step * np.array([math.cos(a), -math.sin(a)])
        t0, t1 = self.pixel_to_table(np.stack([p0 - (p1 - p0), p1]))
        d = t1 - t0
        return math.degrees(math.atan2(d[1], d[0])) % 180.0

    def gripper_angle(self, u: float, v: float, image_angle_deg: float) -> float:
        """Tool angle r for a part seen at (u, v) with its long axis at ``image_angle_deg``."""
        return gripper_r_for_part(self.table_angle(u, v, image_angle_deg), self.gripper_offset_deg)
