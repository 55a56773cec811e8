"""The classical baseline: OpenCV only, no learning.

1. Background model: a wide median of a 160-pixel-wide copy of the image, so lighting
   gradients, paper, foam and mats drop out while parts (narrower than half the kernel) stay.
2. Foreground: the colour distance (CIE Lab, lightness down-weighted because shading and wood
   grain change mostly lightness) to that background, thresholded at a level set from the
   image's own spread of distances; thin bright lines (a white top-hat of the lightness:
   the leads, which fade when the image is small) join the regions they touch; rows/columns
   that are foreground almost end to end are a cutting mat's grid lines and are cleared.
3. Touching parts: a region is eroded step by step (leads go first, then the seams between
   bodies); when it falls into several sizeable cores, a watershed on the distance transform
   grows them back into one region per part, kept only if every piece is part-sized. A region
   that fills its rectangle poorly and does not fall apart that way is split by the local
   orientation of its outline (structure tensor): parts crossing or touching at different
   angles give two orientation peaks, and each peak's pixels seed one piece.
4. Contours → minimum-area rectangle: its long side gives the continuous angle and so the
   direction class; the axis-aligned extent of the contour is the box.
5. Part by simple rules, one per part (:mod:`sorter_gui.domain.part_rules`): the hue of
   the bright, saturated body pixels that stand out most from the background and the width
   across the long axis. The paper's parts have default rules (an inductor is green or blue; a
   drum coil is about twice as wide as a Zener diode's glass or black body); other parts get
   theirs from the cell config (``[parts.<name>.classic]``).

Known weaknesses, which DiffDDet does not share: parts lying side by side at the same angle
stay one region; a soft shadow on light paper widens the box; an orange body on orange wood loses
its body pixels.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from sorter_gui.domain.part_rules import PAPER_RULES, PartRule, check_rules, hue_inside, trial_order
from sorter_gui.vision.detection import Detection, Detector, direction_of_angle

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ClassicParams:
    """Tuning, in pixels of a 1280-pixel-wide image (scaled to the actual width)."""

    work_width: int = 640  # images are processed at this width (or their own, if smaller)
    background_width: int = 160  # the background model's width (px), whatever the input
    background_kernel: int = 21  # its median kernel (odd)
    lightness_weight: float = 0.3
    min_threshold: float = 7.0  # Lab units
    spread_factor: float = 4.0  # threshold = median + factor x robust sigma of the distance
    lead_kernel_px: float = 14.0  # top-hat size that picks out thin bright leads; 0 = off
    lead_min_contrast: float = 20.0  # Lab lightness units
    grid_fraction: float = 0.3  # a row / column more foreground than this is a grid line
    min_area_px: float = 120.0  # at 1280 wide
    min_length_px: float = 24.0
    max_length_px: float = 190.0
    split_erosion_px: float = 12.0  # most erosion (1280-wide px) tried to separate bodies
    split_min_core_px: float = 60.0  # smallest core area (1280-wide px²) that counts as a part
    split_min_length_px: float = 36.0  # every piece of a split must be at least this long
    split_min_width_px: float = 8.0  # ... and this wide (a lead alone is narrower)
    split_on_distance: bool = True  # watershed on the distance transform (else on colour)
    split_by_orientation: bool = True  # split crossing parts by outline orientation
    split_max_fill: float = 0.6  # only regions that fill their rectangle less than this
    orientation_sigma_px: float = 8.0  # structure-tensor window (1280-wide px)
    orientation_min_length_px: float = 48.0  # longer than a drum coil's flange is wide
    orientation_second_peak: float = 0.3  # the second direction's weight relative to the first
    saturation_min: int = 70
    value_min: int = 80  # and at least this bright (HSV value)
    colour_min_strength: float = 2.5  # only pixels this far from the background give colour


class ClassicDetector(Detector):
    """Background difference → contours → ``minAreaRect`` → colour/shape rules.

    ``rules``: one :class:`~sorter_gui.domain.part_rules.PartRule` per part, in class order
    (``part_names``); the paper's three parts by default."""

    name = "classic"

    def __init__(
        self,
        score_threshold: float = 0.0,
        params: ClassicParams | None = None,
        rules: Sequence[PartRule] = PAPER_RULES,
    ) -> None:
        self.score_threshold = float(score_threshold)
        self.params = params or ClassicParams()
        self.rules = check_rules(rules)
        self.part_names = tuple(r.name for r in self.rules)
        self._order = trial_order(self.rules)

    # ------------------------------------------------------------------ steps
    def foreground(self, image: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """(mask uint8 0/255, distance / threshold, working scale) for a BGR image; the mask
        and distance are at the working size."""
        small, scale = self._working_image(image)
        mask, strength = self._foreground(small)
        return mask, strength, scale

    def _working_image(self, image: np.ndarray) -> tuple[np.ndarray, float]:
        h, w = image.shape[:2]
        scale = min(1.0, self.params.work_width / w)
        if scale >= 1.0:
            return image, 1.0
        size = (round(w * scale), round(h * scale))
        return cv2.resize(image, size, interpolation=cv2.INTER_AREA), scale

    def _foreground(self, small: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        p = self.params
        sh, sw = small.shape[:2]
        lab = cv2.cvtColor(small, cv2.COLOR_BGR2LAB)
        # the background model has a fixed width whatever the input, so its median kernel
        # always spans the same share of the view (parts scale with the image too)
        bscale = p.background_width / sw
        tiny = cv2.resize(
            lab,
            (max(8, round(sw * bscale)), max(8, round(sh * bscale))),
            interpolation=cv2.INTER_AREA,
        )
        largest_odd = (min(tiny.shape[:2]) - 1) | 1
        bg_tiny = cv2.medianBlur(tiny, max(3, min(p.background_kernel | 1, largest_odd)))
        bg = cv2.resize(bg_tiny, (sw, sh), interpolation=cv2.INTER_LINEAR)
        # per-pixel weighted Lab distance, in OpenCV calls (several times faster than numpy)
        diff = cv2.absdiff(lab, bg).astype(np.float32)
        weights = np.array([[p.lightness_weight**2, 1.0, 1.0]], np.float32)
        dist = cv2.sqrt(cv2.transform(cv2.multiply(diff, diff), weights))
        med, sigma = _robust_spread(dist)
        threshold = max(p.min_threshold, med + p.spread_factor * sigma)
        mask = (dist > threshold).astype(np.uint8)
        lead_kernel = round(p.lead_kernel_px * sw / 1280.0) | 1
        if p.lead_kernel_px > 0 and lead_kernel >= 3:
            # thin bright lines (leads) that touch the foreground join it
            k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (lead_kernel, lead_kernel))
            hat = cv2.morphologyEx(lab[..., 0], cv2.MORPH_TOPHAT, k)
            hm, hs = _robust_spread(hat)
            thin = (hat > max(p.lead_min_contrast, hm + p.spread_factor * hs)).astype(np.uint8)
            count, labels = cv2.connectedComponents(mask | thin, connectivity=8)
            keep = np.zeros(count, bool)
            keep[np.unique(labels[mask > 0])] = True
            keep[0] = False
            mask = keep[labels].astype(np.uint8)
        rows = cv2.reduce(mask, 1, cv2.REDUCE_AVG, dtype=cv2.CV_32F).ravel()
        cols = cv2.reduce(mask, 0, cv2.REDUCE_AVG, dtype=cv2.CV_32F).ravel()
        mask[rows > p.grid_fraction, :] = 0
        mask[:, cols > p.grid_fraction] = 0
        mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8))
        return mask * 255, dist * (1.0 / max(threshold, 1e-6))

    def detect(self, image: np.ndarray) -> list[Detection]:
        if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
            raise ValueError(f"ClassicDetector: expected (H, W, 3) uint8 BGR, got {image.shape}")
        p = self.params
        h, w = image.shape[:2]
        small, scale = self._working_image(image)
        mask, strength = self._foreground(small)
        res = w / 1280.0  # image-size factor for the pixel thresholds
        px = scale * res  # from "1280-wide pixels" to working pixels
        contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        detections = []
        for contour in contours:
            if cv2.contourArea(contour) < p.min_area_px * px * px:
                continue
            for part, (ox, oy), crop in self._split(small, mask, contour, px):
                detection = self._describe(part, crop, small, strength, (ox, oy), px, scale, (w, h))
                if detection is not None and detection.score >= self.score_threshold:
                    detections.append(detection)
        detections.sort(key=lambda d: -d.score)
        return detections

    def _split(
        self, small: np.ndarray, mask: np.ndarray, contour: np.ndarray, px: float
    ) -> list[tuple[np.ndarray, tuple[int, int], np.ndarray]]:
        """One region → its parts: [(part contour in crop coordinates, crop origin, crop mask)].

        Eroding a region removes the thin leads and opens the seams between touching bodies;
        if that leaves several sizeable cores, a watershed from those cores splits the region.
        """
        p = self.params
        x, y, bw, bh = cv2.boundingRect(contour)
        pad = 3
        x0, y0 = max(0, x - pad), max(0, y - pad)
        x1, y1 = min(mask.shape[1], x + bw + pad), min(mask.shape[0], y + bh + pad)
        region = np.zeros((y1 - y0, x1 - x0), np.uint8)
        cv2.drawContours(region, [contour], -1, 255, -1, offset=(-x0, -y0))
        region &= mask[y0:y1, x0:x1]
        parts: list[np.ndarray] = []
        kernel = np.ones((3, 3), np.uint8)
        cores = region
        for _ in range(max(1, round(p.split_erosion_px * px))):
            cores = cv2.erode(cores, kernel)
            count, labels, stats, _ = cv2.connectedComponentsWithStats(cores, connectivity=8)
            big = [
                i
                for i in range(1, count)
                if stats[i, cv2.CC_STAT_AREA] >= p.split_min_core_px * px * px
            ]
            if not big:
                break
            if len(big) >= 2:
                parts = self._watershed(small[y0:y1, x0:x1], region, labels, big, px)
                if parts:
                    break
        if not parts and p.split_by_orientation:
            (_, _), (rw, rh), _ = cv2.minAreaRect(contour)
            fill = cv2.contourArea(contour) / max(rw * rh, 1e-6)
            if fill < p.split_max_fill:
                parts = self._orientation_split(region, px)
        if not parts:
            found, _ = cv2.findContours(region, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
            parts = [max(found, key=cv2.contourArea)] if found else []
        return [(c, (x0, y0), region) for c in parts]

    def _orientation_split(self, region: np.ndarray, px: float) -> list[np.ndarray]:
        """Parts crossing at different angles: cluster the outline's local orientation
        (structure tensor of the region mask) into its two strongest directions and grow each
        back over the region; [] unless that gives part-sized pieces for both."""
        p = self.params
        f = cv2.GaussianBlur(region.astype(np.float32) * (1.0 / 255.0), (0, 0), 1.0)
        gx = cv2.Sobel(f, cv2.CV_32F, 1, 0, ksize=3)
        gy = cv2.Sobel(f, cv2.CV_32F, 0, 1, ksize=3)
        sigma = max(1.0, p.orientation_sigma_px * px)
        jxx = cv2.GaussianBlur(gx * gx, (0, 0), sigma)
        jyy = cv2.GaussianBlur(gy * gy, (0, 0), sigma)
        jxy = cv2.GaussianBlur(gx * gy, (0, 0), sigma)
        coherence = np.sqrt((jxx - jyy) ** 2 + 4.0 * jxy * jxy)
        angle = (np.degrees(0.5 * np.arctan2(2.0 * jxy, jxx - jyy)) + 90.0) % 180.0
        sel = (region > 0) & (coherence > 0.15 * float(coherence.max()))
        if sel.sum() < 20:
            return []
        bins = (angle[sel] / 5.0).astype(np.int64) % 36
        hist = np.bincount(bins, weights=coherence[sel], minlength=36)
        hist = hist + 0.5 * (np.roll(hist, 1) + np.roll(hist, -1))
        first = int(np.argmax(hist))
        away = np.abs(((np.arange(36) - first) + 18) % 36 - 18) >= 6  # at least 30 degrees off
        second = int(np.argmax(np.where(away, hist, -1.0)))
        if hist[second] < p.orientation_second_peak * hist[first]:
            return []
        markers = np.zeros(region.shape, np.int32)
        markers[region == 0] = 1
        for label, peak in ((2, first), (3, second)):
            centre = peak * 5.0 + 2.5
            near = np.abs((angle - centre + 90.0) % 180.0 - 90.0) < 12.0
            markers[sel & near] = label
        cv2.watershed(_distance_relief(region), markers)
        pieces = []
        for label in (2, 3):
            piece = ((markers == label) & (region > 0)).astype(np.uint8) * 255
            found, _ = cv2.findContours(piece, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
            sized = [c for c in found if self._part_sized(c, px, p.orientation_min_length_px)]
            if not sized:
                return []
            pieces.extend(sized)
        return pieces

    def _part_sized(self, piece: np.ndarray, px: float, min_length: float | None = None) -> bool:
        """Could this piece of a split region be a whole part (not a lead)?"""
        p = self.params
        (_, _), (rw, rh), _ = cv2.minAreaRect(piece)
        length = p.split_min_length_px if min_length is None else min_length
        return max(rw, rh) >= length * px and min(rw, rh) >= p.split_min_width_px * px

    def _watershed(
        self, crop: np.ndarray, region: np.ndarray, labels: np.ndarray, cores: list[int], px: float
    ) -> list[np.ndarray]:
        """Grow the cores back over the region; [] unless every piece is part-sized."""
        markers = np.zeros(region.shape, np.int32)
        markers[region == 0] = 1
        for n, i in enumerate(cores, start=2):
            markers[labels == i] = n
        if self.params.split_on_distance:
            cv2.watershed(_distance_relief(region), markers)
        else:
            cv2.watershed(np.ascontiguousarray(crop), markers)
        pieces = []
        for n in range(2, len(cores) + 2):
            piece = ((markers == n) & (region > 0)).astype(np.uint8) * 255
            found, _ = cv2.findContours(piece, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
            if not found:
                return []
            best = max(found, key=cv2.contourArea)
            if not self._part_sized(best, px):
                return []
            pieces.append(best)
        return pieces

    def _describe(
        self,
        contour: np.ndarray,
        crop: np.ndarray,
        small: np.ndarray,
        strength: np.ndarray,
        origin: tuple[int, int],
        px: float,
        scale: float,
        size: tuple[int, int],
    ) -> Detection | None:
        """Features of one part contour (crop coordinates) → a Detection, or None."""
        p = self.params
        area = cv2.contourArea(contour)
        if area < p.min_area_px * px * px:
            return None
        (_, _), (rw, rh), _ = cv2.minAreaRect(contour)
        length, width = max(rw, rh), min(rw, rh)
        if length < p.min_length_px * px or length > p.max_length_px * px * 1.6:
            return None
        angle = _long_axis_angle(contour)
        x, y, bw, bh = cv2.boundingRect(contour)
        ox, oy = origin
        region = np.zeros(crop.shape, np.uint8)
        cv2.drawContours(region, [contour], -1, 255, -1)
        region &= crop
        ch, cw = crop.shape
        local_strength = strength[oy : oy + ch, ox : ox + cw]
        body = region & (local_strength > p.colour_min_strength).astype(np.uint8) * 255
        found = self._category(
            cv2.cvtColor(small[oy : oy + ch, ox : ox + cw], cv2.COLOR_BGR2HSV),
            body if body.any() else region,
            width / px,
        )
        if found is None:  # no rule claims it (the catalogue has no fallback part)
            return None
        category, colour_conf = found
        fill = area / max(rw * rh, 1e-6)
        elong = length / max(width, 1e-6)
        inside = local_strength[region > 0]
        mean_strength = float(np.mean(inside)) if inside.size else 0.0
        score = _score(length / px, elong, fill, mean_strength, colour_conf, p)
        w, h = size
        box = (
            max(0.0, (ox + x) / scale),
            max(0.0, (oy + y) / scale),
            min(float(w), (ox + x + bw) / scale),
            min(float(h), (oy + y + bh) / scale),
        )
        return Detection(box, category, direction_of_angle(angle), round(score, 4), angle)

    def _category(
        self, hsv: np.ndarray, region: np.ndarray, width_px: float
    ) -> tuple[int, float] | None:
        """(part index, confidence 0..1) of the first rule that holds for the region's width
        (1280-wide pixels) and body hue; None when none does."""
        p = self.params
        pix = hsv[region > 0]
        # dark pixels have no reliable hue (a black body's rim blended with a green mat)
        sat = pix[(pix[:, 1] >= p.saturation_min) & (pix[:, 2] >= p.value_min)]
        fractions: dict[int, float] = {}
        for i, rule in enumerate(self.rules):
            if rule.hue is not None:
                inside = hue_inside(sat[:, 0], *rule.hue) if len(sat) >= 4 else None
                fractions[i] = float(np.mean(inside)) if inside is not None else 0.0
        for i in self._order:
            rule = self.rules[i]
            if rule.hue is not None and fractions[i] < rule.min_hue_fraction:
                continue
            if rule.min_width_px is not None and width_px < rule.min_width_px:
                continue
            if rule.max_width_px is not None and width_px > rule.max_width_px:
                continue
            if rule.hue is not None:
                return i, fractions[i]
            if rule.is_fallback:
                return i, 1.0 - max(fractions.values(), default=0.0)
            margins = []
            if rule.min_width_px is not None:
                margins.append(width_px - rule.min_width_px)
            if rule.max_width_px is not None:
                margins.append(rule.max_width_px - width_px)
            return i, min(1.0, 0.5 + min(margins) / 10.0)
        return None


def _distance_relief(region: np.ndarray) -> np.ndarray:
    """A 3-channel image that is darkest deep inside ``region``: watershed basins are bodies."""
    dist = cv2.distanceTransform(region, cv2.DIST_L2, 3)
    relief = 255 - np.clip(dist * (255.0 / max(float(dist.max()), 1e-6)), 0, 255)
    return cv2.cvtColor(relief.astype(np.uint8), cv2.COLOR_GRAY2BGR)


def _robust_spread(values: np.ndarray) -> tuple[float, float]:
    """(median, robust sigma from the median absolute deviation) of an image's values, from
    every third pixel each way (plenty for a threshold, and ten times faster)."""
    sample = values[::3, ::3].astype(np.float32).ravel()
    med = float(np.median(sample))
    return med, float(np.median(np.abs(sample - med))) * 1.4826


def _long_axis_angle(contour: np.ndarray) -> float:
    """Image angle (deg CCW on screen, [0, 180)) of the minimum-area rectangle's long side."""
    pts = cv2.boxPoints(cv2.minAreaRect(contour))
    e1, e2 = pts[1] - pts[0], pts[2] - pts[1]
    edge = e1 if np.hypot(*e1) >= np.hypot(*e2) else e2
    return math.degrees(math.atan2(-float(edge[1]), float(edge[0]))) % 180.0


def _score(
    length: float, elong: float, fill: float, strength: float, colour: float, p: ClassicParams
) -> float:
    """How much a region looks like one part (0..1): size in range, elongated, solid, distinct
    from the background, a clear colour."""
    size = 1.0 if p.min_length_px * 1.5 <= length <= p.max_length_px else 0.6
    shape = min(1.0, elong / 2.5)
    solid = min(1.0, fill / 0.5)
    contrast = min(1.0, strength / 3.0)
    return float(
        size
        * (0.35 + 0.65 * shape)
        * (0.5 + 0.5 * solid)
        * (0.5 + 0.5 * contrast)
        * (0.6 + 0.4 * colour)
    )
