"""Lens-distortion correction from checkerboard views (``cv2.calibrateCamera``).

A :class:`LensModel` moves observed (distorted) pixels to where an ideal pinhole camera with the
same camera matrix would have seen them, so the planar homography that follows only has to model
the perspective of the table plane.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import ArrayLike

from sorter_gui.fileio import atomic_write_json, read_text

log = logging.getLogger(__name__)

# Iterate the point undistortion to convergence: OpenCV's default is a fixed 5 iterations, which
# leaves a visible error in the image corners with strong distortion.
_UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-10)


class LensCalibrationError(ValueError):
    """Checkerboard views that cannot give a lens model; the message says why."""


@dataclass(frozen=True)
class LensModel:
    """Camera matrix and distortion coefficients for one camera at one resolution."""

    camera_matrix: np.ndarray
    dist_coeffs: np.ndarray
    image_size: tuple[int, int]  # (width, height) in pixels
    rms_px: float | None = None  # reprojection RMS of the checkerboard fit, when known
    views: int | None = None

    def __post_init__(self) -> None:
        k = np.asarray(self.camera_matrix, dtype=np.float64)
        d = np.asarray(self.dist_coeffs, dtype=np.float64).reshape(-1)
        if k.shape != (3, 3) or not np.all(np.isfinite(k)) or k[0, 0] <= 0 or k[1, 1] <= 0:
            raise ValueError(f"camera_matrix must be a finite 3x3 with fx, fy > 0, got {k!r}")
        if d.size not in (4, 5, 8, 12, 14) or not np.all(np.isfinite(d)):
            raise ValueError(
                f"dist_coeffs must be 4, 5, 8, 12 or 14 finite numbers, got {d.size}: {d!r}"
            )
        w, h = (int(self.image_size[0]), int(self.image_size[1]))
        if w <= 0 or h <= 0:
            raise ValueError(f"image_size must be positive (width, height), got {self.image_size}")
        object.__setattr__(self, "camera_matrix", k)
        object.__setattr__(self, "dist_coeffs", d)
        object.__setattr__(self, "image_size", (w, h))

    def undistort(self, uv: ArrayLike) -> np.ndarray:
        """Observed pixels (N, 2) → ideal pinhole pixels (N, 2), same camera matrix."""
        pts = np.asarray(uv, dtype=np.float64).reshape(-1, 1, 2)
        if len(pts) == 0:
            return np.zeros((0, 2))
        out = cv2.undistortPoints(
            pts, self.camera_matrix, self.dist_coeffs, P=self.camera_matrix,
            criteria=_UNDISTORT_CRITERIA,
        )  # fmt: skip
        return out.reshape(-1, 2)

    def distort(self, uv: ArrayLike) -> np.ndarray:
        """Ideal pinhole pixels (N, 2) → where the real lens puts them (N, 2)."""
        pts = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        if len(pts) == 0:
            return np.zeros((0, 2))
        k = self.camera_matrix
        normalised = np.linalg.solve(k, np.hstack([pts, np.ones((len(pts), 1))]).T).T
        zero = np.zeros(3)
        out, _ = cv2.projectPoints(normalised.reshape(-1, 1, 3), zero, zero, k, self.dist_coeffs)
        return out.reshape(-1, 2)

    def to_dict(self) -> dict[str, object]:
        return {
            "camera_matrix": self.camera_matrix.tolist(),
            "dist_coeffs": self.dist_coeffs.tolist(),
            "image_size": list(self.image_size),
            "rms_px": self.rms_px,
            "views": self.views,
        }


def checkerboard_object_points(pattern: tuple[int, int], square_mm: float) -> np.ndarray:
    """Inner-corner positions (cols*rows, 3) of a flat checkerboard, row by row, z = 0."""
    cols, rows = pattern
    grid = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2).astype(np.float64) * square_mm
    return np.hstack([grid, np.zeros((len(grid), 1))])


def find_checkerboard(image: np.ndarray, pattern: tuple[int, int]) -> np.ndarray | None:
    """Inner corners (cols*rows, 2) of a checkerboard in a BGR or grey image, or None."""
    grey = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) if image.ndim == 3 else image
    found, corners = cv2.findChessboardCorners(
        grey, pattern, flags=cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
    )
    if not found:
        return None
    criteria = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-4)
    corners = cv2.cornerSubPix(grey, corners, (5, 5), (-1, -1), criteria)
    return corners.reshape(-1, 2).astype(np.float64)


def calibrate_from_corners(
    corners: Sequence[np.ndarray],
    pattern: tuple[int, int],
    square_mm: float,
    image_size: tuple[int, int],
) -> LensModel:
    """Fit a lens model to corner sets found in several checkerboard views."""
    views = [np.asarray(c, dtype=np.float64).reshape(-1, 2) for c in corners]
    expected = pattern[0] * pattern[1]
    if len(views) < 3:
        raise LensCalibrationError(
            f"lens calibration needs at least 3 checkerboard views, got {len(views)}"
        )
    for i, view in enumerate(views):
        if len(view) != expected:
            raise LensCalibrationError(
                f"view {i}: expected {expected} corners for a {pattern[0]}x{pattern[1]} "
                f"pattern, got {len(view)}"
            )
    obj = checkerboard_object_points(pattern, square_mm).astype(np.float32)
    rms, k, d, _, _ = cv2.calibrateCamera(
        [obj] * len(views),
        [v.astype(np.float32).reshape(-1, 1, 2) for v in views],
        tuple(int(s) for s in image_size),
        None,
        None,
    )
    if not np.isfinite(rms):
        raise LensCalibrationError("cv2.calibrateCamera did not converge")
    log.info("lens model from %d views: reprojection RMS %.3f px", len(views), rms)
    return LensModel(k, d, image_size, rms_px=float(rms), views=len(views))


def calibrate_from_images(
    images: Sequence[np.ndarray], pattern: tuple[int, int], square_mm: float
) -> LensModel:
    """Find the checkerboard in each image and fit a lens model; images without it are skipped."""
    if not images:
        raise LensCalibrationError("no checkerboard images given")
    sizes = {(int(im.shape[1]), int(im.shape[0])) for im in images}
    if len(sizes) != 1:
        raise LensCalibrationError(f"checkerboard images differ in size: {sorted(sizes)}")
    corners = []
    for i, image in enumerate(images):
        found = find_checkerboard(image, pattern)
        if found is None:
            log.warning("image %d: no %dx%d checkerboard found, skipped", i, *pattern)
        else:
            corners.append(found)
    return calibrate_from_corners(corners, pattern, square_mm, sizes.pop())


LENS_FORMAT = "sorter-lens"


def save_lens(path: str | Path, lens: LensModel) -> Path:
    """Write a lens model as JSON, atomically."""
    return atomic_write_json(path, {"format": LENS_FORMAT, **lens.to_dict()})


def load_lens(path: str | Path) -> LensModel:
    """Read a lens model written by :func:`save_lens`; errors name the file and key."""
    p = Path(path)
    text = read_text(p, "lens file", LensCalibrationError)
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise LensCalibrationError(f"{p}: cannot read lens file: {exc}") from None
    if not isinstance(data, dict) or data.get("format") != LENS_FORMAT:
        raise LensCalibrationError(f"{p}: key 'format': expected {LENS_FORMAT!r}")
    for key in ("camera_matrix", "dist_coeffs", "image_size"):
        if key not in data:
            raise LensCalibrationError(f"{p}: key {key!r} is missing")
    try:
        return LensModel(
            np.asarray(data["camera_matrix"], dtype=np.float64),
            np.asarray(data["dist_coeffs"], dtype=np.float64),
            tuple(data["image_size"]),
            data.get("rms_px"),
            data.get("views"),
        )
    except (TypeError, ValueError) as exc:
        raise LensCalibrationError(f"{p}: {exc}") from None
