"""Finding the calibration marker at the tool tip: a white disc with two opposite black quadrants.

The marker's centre is a saddle point of the image brightness (dark-light-dark-light around it),
which the determinant of the Hessian finds at any rotation; ``cv2.cornerSubPix`` then puts it
on the saddle to a fraction of a pixel. Each candidate is checked before it is believed: on a
ring inside the marker the brightness must alternate twice (a strong second circular harmonic)
and a ring just outside the quadrants must be uniformly bright (the white rim).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import cv2
import numpy as np

log = logging.getLogger(__name__)

# Radii (px) tried when the caller does not know how large the marker looks.
DEFAULT_RADII_PX: tuple[float, ...] = (10.0, 16.0, 26.0, 40.0, 60.0)
MIN_SCORE = 0.35
_RING_SAMPLES = 96
# The square wave of an ideal saddle has a second harmonic of 2/π of its contrast.
_IDEAL_HARMONIC = 2.0 / math.pi
_WORK_RADIUS_PX = 9.0  # candidates are searched at a resolution where the marker is this big


@dataclass(frozen=True)
class MarkerHit:
    """Where the marker is (pixels, sub-pixel) and how much it looks like one (0..1)."""

    u: float
    v: float
    score: float
    radius_px: float


def _grey(image: np.ndarray) -> np.ndarray:
    g = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) if image.ndim == 3 else image
    return g.astype(np.float32) / 255.0


def _ring(grey: np.ndarray, u: float, v: float, r: float) -> np.ndarray:
    t = np.linspace(0, 2 * math.pi, _RING_SAMPLES, endpoint=False)
    mx = (u + r * np.cos(t)).astype(np.float32).reshape(1, -1)
    my = (v + r * np.sin(t)).astype(np.float32).reshape(1, -1)
    return cv2.remap(grey, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE).ravel()


def marker_score(grey: np.ndarray, u: float, v: float, radius_px: float) -> float:
    """0..1: how much (u, v) looks like the centre of a marker of ``radius_px``."""
    h, w = grey.shape
    if not (radius_px <= u < w - radius_px and radius_px <= v < h - radius_px):
        return 0.0
    inner = _ring(grey, u, v, 0.6 * radius_px)
    t = np.linspace(0, 2 * math.pi, _RING_SAMPLES, endpoint=False)
    second = 2.0 * abs(np.mean(inner * np.exp(-2j * t)))
    first = 2.0 * abs(np.mean(inner * np.exp(-1j * t)))
    outer = _ring(grey, u, v, 1.12 * radius_px)
    contrast = second / _IDEAL_HARMONIC  # ≈ white level - black level
    if contrast <= 0:
        return 0.0
    # The rim is as bright as the white quadrants and even all round.
    white = float(np.percentile(inner, 90))
    rim_ok = 1.0 - min(1.0, (np.std(outer) + max(0.0, white - float(outer.mean()))) / contrast)
    symmetric = 1.0 - min(1.0, first / second)
    return float(max(0.0, min(1.0, contrast)) * rim_ok * symmetric)


def _candidates(grey: np.ndarray, radius_px: float, count: int = 8) -> list[tuple[float, float]]:
    """Strongest saddle points at the marker's scale, in full-resolution pixels."""
    factor = max(1.0, radius_px / _WORK_RADIUS_PX)
    small = grey
    if factor > 1.0:
        small = cv2.resize(grey, None, fx=1 / factor, fy=1 / factor, interpolation=cv2.INTER_AREA)
    sigma = radius_px / factor / 3.0
    blurred = cv2.GaussianBlur(small, (0, 0), sigma)
    ixx = cv2.Sobel(blurred, cv2.CV_32F, 2, 0, ksize=3)
    iyy = cv2.Sobel(blurred, cv2.CV_32F, 0, 2, ksize=3)
    ixy = cv2.Sobel(blurred, cv2.CV_32F, 1, 1, ksize=3)
    saddle = np.maximum(ixy * ixy - ixx * iyy, 0)  # > 0 only where the curvatures differ in sign
    size = max(3, int(2 * round(radius_px / factor) + 1))
    peaks = (saddle == cv2.dilate(saddle, np.ones((size, size), np.uint8))) & (saddle > 0)
    vs, us = np.nonzero(peaks)
    if len(us) == 0:
        return []
    order = np.argsort(saddle[vs, us])[::-1][:count]
    return [((us[i] + 0.5) * factor - 0.5, (vs[i] + 0.5) * factor - 0.5) for i in order]


def _refine(grey: np.ndarray, u: float, v: float, radius_px: float) -> tuple[float, float]:
    half = max(2, round(radius_px * 0.45))
    pt = np.array([[[u, v]]], dtype=np.float32)
    criteria = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_MAX_ITER, 60, 1e-3)
    for _ in range(2):
        pt = cv2.cornerSubPix(grey, pt, (half, half), (-1, -1), criteria)
    return float(pt[0, 0, 0]), float(pt[0, 0, 1])


def find_marker(
    image: np.ndarray,
    radius_px: float | None = None,
    *,
    min_score: float = MIN_SCORE,
) -> MarkerHit | None:
    """The calibration marker in a BGR (or grey) image, or None when none is visible.

    ``radius_px`` is the radius of the black quadrants as seen in the image (e.g. the marker's
    radius in mm times the camera's pixels per mm); without it a few sizes are tried.
    """
    if image.ndim not in (2, 3) or image.shape[0] < 16 or image.shape[1] < 16:
        raise ValueError(f"expected an image of at least 16x16 pixels, got shape {image.shape}")
    grey = _grey(image)
    radii = DEFAULT_RADII_PX if radius_px is None else (float(radius_px),)
    best: MarkerHit | None = None
    for r in radii:
        for u0, v0 in _candidates(grey, r):
            if marker_score(grey, u0, v0, r) < min_score * 0.5:
                continue
            u, v = _refine(grey, u0, v0, r)
            if math.hypot(u - u0, v - v0) > r * 0.5:
                continue  # the refinement wandered off: not this candidate's saddle
            score = marker_score(grey, u, v, r)
            if score >= min_score and (best is None or score > best.score):
                best = MarkerHit(u, v, score, r)
    if best is not None:
        log.debug("marker at (%.2f, %.2f), score %.2f", best.u, best.v, best.score)
    return best
