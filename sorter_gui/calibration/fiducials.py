"""Finding the table's printed fiducials: saddle marks (the tool marker's pattern,
:mod:`sorter_gui.calibration.marker`) at known table positions.

Each mark is looked for only in a window around the pixel where the calibration puts it, so a
frame costs a few small crops, and a part or a glint elsewhere can never be taken for it. A
saddle's centre does not move with the light's level or colour, and the marker's checks (two
dark quadrants, a white rim all round) turn down a mark that clutter covers in part.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from sorter_gui.calibration.marker import find_marker

# a mark is believed at this score (the tool marker's MIN_SCORE is for a mark anywhere in view)
FIDUCIAL_MIN_SCORE = 0.35


@dataclass(frozen=True)
class FiducialHit:
    """Fiducial ``index`` seen at pixel (u, v) (observed, sub-pixel), ``score`` 0..1."""

    index: int
    u: float
    v: float
    score: float


def locate_fiducials(
    image: np.ndarray,
    expected_px: Sequence[tuple[float, float]] | np.ndarray,
    radius_px: Sequence[float],
    search_px: float,
    min_score: float = FIDUCIAL_MIN_SCORE,
) -> list[FiducialHit]:
    """The fiducials seen in ``image`` (BGR or grey), each looked for within ``search_px`` of
    its ``expected_px`` pixel; ``radius_px``: each mark's radius (its black quadrants) as seen.
    Marks not seen (covered, out of view, moved further than ``search_px``) are left out."""
    if image.ndim not in (2, 3):
        raise ValueError(f"expected a BGR or grey image, got shape {image.shape}")
    h, w = image.shape[:2]
    hits: list[FiducialHit] = []
    for index, ((u, v), r) in enumerate(
        zip(np.asarray(expected_px, float), radius_px, strict=True)
    ):
        reach = search_px + 1.4 * r
        x0, y0 = max(math.floor(u - reach), 0), max(math.floor(v - reach), 0)
        x1, y1 = min(math.ceil(u + reach) + 1, w), min(math.ceil(v + reach) + 1, h)
        if x1 - x0 < 16 or y1 - y0 < 16:
            continue  # the mark's place is out of the frame
        hit = find_marker(image[y0:y1, x0:x1], r, min_score=min_score)
        if hit is None:
            continue
        hu, hv = hit.u + x0, hit.v + y0
        if math.hypot(hu - u, hv - v) <= search_px:
            hits.append(FiducialHit(index, hu, hv, hit.score))
    return hits


def blank_fiducials(
    image: np.ndarray,
    centres_px: Sequence[tuple[float, float]] | np.ndarray,
    radius_px: Sequence[float],
    margin_px: float = 3.0,
) -> np.ndarray:
    """A copy of ``image`` with each fiducial (its white rim too, plus ``margin_px``) painted
    over in the median colour of a ring just outside it, so a detector never sees the marks
    (both detectors take them for objects, and they draw a diffusion detector's proposals)."""
    out = image.copy()
    h, w = out.shape[:2]
    for (u, v), r in zip(np.asarray(centres_px, float), radius_px, strict=True):
        reach = 1.25 * r + margin_px
        x0, y0 = max(math.floor(u - reach - 6), 0), max(math.floor(v - reach - 6), 0)
        x1, y1 = min(math.ceil(u + reach + 7), w), min(math.ceil(v + reach + 7), h)
        if x1 <= x0 or y1 <= y0:
            continue
        crop = out[y0:y1, x0:x1]
        yy, xx = np.ogrid[y0:y1, x0:x1]
        d = np.hypot(xx - u, yy - v)
        ring = crop[(d > reach + 1) & (d < reach + 5)]
        if len(ring):
            crop[d <= reach] = np.median(ring, axis=0)
    return out
