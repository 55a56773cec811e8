"""N-point planar calibration: image points + arm points → a pixel → table mapping with errors.

Two models: a homography (``cv2.findHomography`` with RANSAC, 4+ points, handles a tilted camera)
and an affine map (``cv2.estimateAffine2D`` with RANSAC, 3+ points, camera square to the table).
Errors are in millimetres on the table: on the fit points (residuals) and held out
(leave-one-out: each point predicted by a fit to the others). Points that RANSAC leaves out, or
whose residual exceeds the threshold, are flagged as outliers and left out of the final fit.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np
from numpy.typing import ArrayLike

from sorter_gui.calibration.lens import LensModel
from sorter_gui.calibration.mapping import PlanarMapping, apply_homography

log = logging.getLogger(__name__)

Model = Literal["homography", "affine"]
MODELS: tuple[str, ...] = ("homography", "affine")
MIN_POINTS: dict[str, int] = {"homography": 4, "affine": 3}
RECOMMENDED_POINTS = 9
DEFAULT_RANSAC_THRESHOLD_MM = 3.0
# Points closer than this (px) are the same point clicked twice.
_DUPLICATE_PX = 1.0
# Smallest/largest spread of a point set below which it counts as lying on a line.
_COLLINEAR_RATIO = 0.02
# Relative size of the second-smallest singular value of the normalised DLT system below which
# the homography is not determined by the points (e.g. all but one on a line).
_DLT_DEGENERATE = 1e-3


class CalibrationError(ValueError):
    """Point pairs that cannot give a calibration; the message says which and why."""


@dataclass(frozen=True)
class PlanarFit:
    """A fitted mapping and how well it agrees with the points it was fitted to."""

    mapping: PlanarMapping
    model: str
    pixels: np.ndarray  # (N, 2) as clicked (before any lens correction)
    arm: np.ndarray  # (N, 2) mm
    residuals_mm: np.ndarray  # (N,) |mapping(pixel) - arm|
    loo_mm: np.ndarray  # (N,) leave-one-out error; NaN where not computable (outliers, N small)
    outliers: np.ndarray  # (N,) bool
    ransac_threshold_mm: float

    @property
    def inliers(self) -> np.ndarray:
        return ~self.outliers

    @property
    def n_inliers(self) -> int:
        return int(self.inliers.sum())

    @property
    def rms_mm(self) -> float:
        r = self.residuals_mm[self.inliers]
        return float(np.sqrt(np.mean(r**2)))

    @property
    def max_mm(self) -> float:
        return float(self.residuals_mm[self.inliers].max())

    @property
    def loo_rms_mm(self) -> float | None:
        e = self.loo_mm[np.isfinite(self.loo_mm)]
        return float(np.sqrt(np.mean(e**2))) if len(e) else None

    @property
    def loo_max_mm(self) -> float | None:
        e = self.loo_mm[np.isfinite(self.loo_mm)]
        return float(e.max()) if len(e) else None

    @property
    def predicted_mm(self) -> np.ndarray:
        return self.mapping.pixel_to_table(self.pixels)

    def summary(self) -> str:
        lines = [
            f"model {self.model}, {len(self.pixels)} points, {self.n_inliers} inliers",
            f"fit error: RMS {self.rms_mm:.3f} mm, max {self.max_mm:.3f} mm",
        ]
        if self.loo_rms_mm is not None:
            lines.append(
                f"held-out (leave-one-out) error: RMS {self.loo_rms_mm:.3f} mm, "
                f"max {self.loo_max_mm:.3f} mm"
            )
        else:
            lines.append("held-out error: not computable (too few points to leave one out)")
        for i in np.flatnonzero(self.outliers):
            lines.append(
                f"outlier: point {i} pixel ({self.pixels[i, 0]:.1f}, {self.pixels[i, 1]:.1f}) "
                f"arm ({self.arm[i, 0]:.1f}, {self.arm[i, 1]:.1f}) is "
                f"{self.residuals_mm[i]:.2f} mm off (threshold {self.ransac_threshold_mm:g} mm)"
            )
        return "\n".join(lines)


def as_points(values: ArrayLike, name: str) -> np.ndarray:
    """(N, 2) finite float array, or a :class:`CalibrationError` naming ``name``."""
    try:
        pts = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError):
        raise CalibrationError(f"{name} must be a list of [a, b] number pairs") from None
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise CalibrationError(f"{name} must be a list of [a, b] pairs, got shape {pts.shape}")
    if not np.all(np.isfinite(pts)):
        bad = int(np.flatnonzero(~np.all(np.isfinite(pts), axis=1))[0])
        raise CalibrationError(f"{name}: point {bad} is not a finite number: {pts[bad].tolist()}")
    return pts


def _check_spread(pts: np.ndarray, name: str, unit: str) -> None:
    diffs = np.linalg.norm(pts[:, None, :] - pts[None, :, :], axis=2)
    i, j = np.triu_indices(len(pts), 1)
    close = diffs[i, j] < (_DUPLICATE_PX if unit == "px" else 0.5)
    if np.any(close):
        k = int(np.flatnonzero(close)[0])
        raise CalibrationError(
            f"{name} points {i[k]} and {j[k]} coincide ({diffs[i[k], j[k]]:.2f} {unit} apart); "
            "every calibration point must be a different place"
        )
    s = np.linalg.svd(pts - pts.mean(axis=0), compute_uv=False)
    if s[1] < _COLLINEAR_RATIO * s[0]:
        raise CalibrationError(
            f"{name} points lie (nearly) on one line (spread across it is "
            f"{s[1] / s[0]:.1%} of the spread along it); spread them over the table area"
        )


def _normalising(pts: np.ndarray) -> np.ndarray:
    c = pts.mean(axis=0)
    scale = math.sqrt(2) / max(float(np.mean(np.linalg.norm(pts - c, axis=1))), 1e-12)
    return np.array([[scale, 0, -scale * c[0]], [0, scale, -scale * c[1]], [0, 0, 1]])


def _check_homography_determined(src: np.ndarray, dst: np.ndarray) -> None:
    """Refuse configurations (e.g. all but one point on a line) that leave the 8 parameters of a
    homography underdetermined, by the conditioning of the normalised DLT system."""
    a = apply_homography(_normalising(src), src)
    b = apply_homography(_normalising(dst), dst)
    rows = []
    for (x, y), (u, v) in zip(a, b, strict=True):
        rows.append([-x, -y, -1, 0, 0, 0, u * x, u * y, u])
        rows.append([0, 0, 0, -x, -y, -1, v * x, v * y, v])
    s = np.linalg.svd(np.asarray(rows), compute_uv=False)
    if s[7] < _DLT_DEGENERATE * s[0]:
        raise CalibrationError(
            "the points do not determine a homography (too many of them on one line); "
            "place them over the whole area, at least 4 with no 3 on a line"
        )


def _fit_matrix(src: np.ndarray, dst: np.ndarray, model: str, robust: bool, thr: float):
    """3x3 matrix and inlier mask (N,) bool, or (None, None)."""
    method = cv2.RANSAC if robust else 0
    if model == "homography":
        h, mask = cv2.findHomography(src, dst, method, thr)
        if h is None:
            return None, None
        mask = np.ones(len(src), bool) if mask is None else mask.reshape(-1).astype(bool)
        return h, mask
    if robust:
        a, mask = cv2.estimateAffine2D(src, dst, method=cv2.RANSAC, ransacReprojThreshold=thr)
    else:
        # Plain least squares: an affine map is linear in its six parameters.
        design = np.hstack([src, np.ones((len(src), 1))])
        sol, *_ = np.linalg.lstsq(design, dst, rcond=None)
        a, mask = sol.T, np.ones(len(src), np.uint8)
    if a is None:
        return None, None
    return np.vstack([a, [0.0, 0.0, 1.0]]), mask.reshape(-1).astype(bool)


def _folds(h: np.ndarray, pts: np.ndarray) -> bool:
    """True when the plane's horizon passes between the points (w changes sign)."""
    w = h[2, 0] * pts[:, 0] + h[2, 1] * pts[:, 1] + h[2, 2]
    return bool(np.any(w <= 0)) and bool(np.any(w > 0))


def fit_planar(
    pixels: ArrayLike,
    arm: ArrayLike,
    *,
    model: str = "homography",
    ransac_threshold_mm: float = DEFAULT_RANSAC_THRESHOLD_MM,
    lens: LensModel | None = None,
    gripper_offset_deg: float = 0.0,
    image_size: tuple[int, int] | None = None,
) -> PlanarFit:
    """Fit pixel → table mm to N point pairs and measure the error.

    Raises :class:`CalibrationError` for too few, duplicate, collinear or otherwise degenerate
    points, for a fit that folds the image (points paired in the wrong order), and when fewer
    points than the model needs agree within ``ransac_threshold_mm``.
    """
    if model not in MODELS:
        raise CalibrationError(f"model must be one of {', '.join(MODELS)}, got {model!r}")
    if not (math.isfinite(ransac_threshold_mm) and ransac_threshold_mm > 0):
        raise CalibrationError(f"ransac threshold must be > 0 mm, got {ransac_threshold_mm}")
    px = as_points(pixels, "pixel")
    xy = as_points(arm, "arm")
    if len(px) != len(xy):
        raise CalibrationError(f"{len(px)} pixel points but {len(xy)} arm points")
    need = MIN_POINTS[model]
    if len(px) < need:
        raise CalibrationError(
            f"a {model} needs at least {need} point pairs ({RECOMMENDED_POINTS} recommended), "
            f"got {len(px)}"
        )
    src = px if lens is None else lens.undistort(px)
    _check_spread(px, "pixel", "px")
    _check_spread(xy, "arm", "mm")
    if model == "homography":
        _check_homography_determined(src, xy)

    robust = len(px) > need
    h, mask = _fit_matrix(src, xy, model, robust, ransac_threshold_mm)
    if h is None:
        raise CalibrationError(f"OpenCV found no {model} for these points")
    # A fit most points disagree with is a fit to the wrong points.
    if mask.sum() < max(need, len(px) // 2 + 1):
        raise CalibrationError(
            f"only {int(mask.sum())} of {len(px)} points agree within {ransac_threshold_mm:g} mm; "
            "check that each pixel was paired with its own arm position"
        )
    # Final least-squares fit on the inliers; points still beyond the threshold become outliers.
    for _ in range(3):
        h_ls, _ = _fit_matrix(src[mask], xy[mask], model, False, ransac_threshold_mm)
        if h_ls is None:
            break
        h = h_ls
        res = np.linalg.norm(apply_homography(h, src) - xy, axis=1)
        new_mask = res <= ransac_threshold_mm
        if new_mask.sum() < need or np.array_equal(new_mask, mask):
            break
        mask = new_mask
    corners = src
    if image_size is not None:
        w, hh = image_size
        frame = np.array([[0, 0], [w, 0], [0, hh], [w, hh]], dtype=np.float64)
        corners = np.vstack([src, frame if lens is None else lens.undistort(frame)])
    if _folds(h, corners) or abs(np.linalg.det(h)) < 1e-12:
        raise CalibrationError(
            "the fitted mapping folds the image over (the points are not a view of one plane); "
            "check that each pixel was paired with its own arm position"
        )
    mapping = PlanarMapping(h, gripper_offset_deg, lens=lens)
    residuals = np.linalg.norm(mapping.pixel_to_table(px) - xy, axis=1)
    loo = leave_one_out(src, xy, mask, model)
    fit = PlanarFit(mapping, model, px, xy, residuals, loo, ~mask, float(ransac_threshold_mm))
    log.info(
        "%s fit to %d points: RMS %.3f mm, max %.3f mm, held-out RMS %s, %d outliers",
        model, len(px), fit.rms_mm, fit.max_mm,
        "n/a" if fit.loo_rms_mm is None else f"{fit.loo_rms_mm:.3f} mm", int((~mask).sum()),
    )  # fmt: skip
    return fit


def leave_one_out(src: np.ndarray, xy: np.ndarray, inliers: np.ndarray, model: str) -> np.ndarray:
    """Error (mm) at each inlier of a least-squares fit to the other inliers; NaN elsewhere."""
    loo = np.full(len(src), np.nan)
    idx = np.flatnonzero(inliers)
    if len(idx) - 1 < MIN_POINTS[model]:
        return loo
    for i in idx:
        others = idx[idx != i]
        h, _ = _fit_matrix(src[others], xy[others], model, False, 1.0)
        if h is not None and abs(np.linalg.det(h)) > 1e-12:
            loo[i] = float(np.linalg.norm(apply_homography(h, src[i : i + 1])[0] - xy[i]))
    return loo
