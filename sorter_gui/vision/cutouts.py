"""Cut-outs of labelled parts, and the photos they came from with the parts taken out.

A label is a box; what makes a pasted part not carry its old table along as a rectangle is its
foreground mask. The mask of a part is estimated inside its box with GrabCut, started from the
colour distance to the table in a ring around the box (the ring is taken as certain background;
inside the box, pixels far in colour from the ring are likely part). When GrabCut gives a mask
that is almost empty or almost the whole box, the colour distance alone is used, and when that
is no better, the whole box (``method`` says which).

A part's long axis comes from its label's angle when the label has one, else from the mask when
the mask is clearly elongated (see :data:`ELONGATION_FOR_AXIS`); round parts have none.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from sorter_gui.vision.dataset import CocoDataset
from sorter_gui.vision.formats.rbox import axis_angle

log = logging.getLogger(__name__)

#: A mask's long axis is its part's axis when the mask is this many times longer than wide
#: (square root of the ratio of its second moments); a bolt on its side is 2-5, a nut flat ~1.1.
ELONGATION_FOR_AXIS = 1.6
#: Parts whose box is smaller than this (pixels, either side) are not cut out.
MIN_CUTOUT_SIDE_PX = 6
#: A box whose pixels vary less than this (grey levels, standard deviation) shows no part: a
#: label left on a blank patch (some public sets erase parts and keep their labels).
MIN_CUTOUT_CONTRAST = 6.0
#: A mask covering less or more than this share of its box is taken as a failed estimate.
MASK_SHARE_RANGE = (0.08, 0.97)
GRABCUT_ITERATIONS = 4
GRABCUT_SEED = 0x5EED  # OpenCV's GrabCut draws from its global RNG; seeded for each part


@dataclass(frozen=True)
class Cutout:
    """One part, ready to paste: ``pixels`` (h, w, 3) BGR uint8 and ``alpha`` (h, w) float32
    in [0, 1] over the same rectangle. ``category`` is the 0-based part index of the dataset
    (-1 for clutter, never labelled); ``angle`` the long axis in this rectangle's frame
    (degrees CCW on screen, [0, 180)), ``None`` where unknown. ``method`` says how the mask was
    found (``grabcut``, ``colour``, ``box``, ``rendered``)."""

    category: int
    pixels: np.ndarray
    alpha: np.ndarray
    angle: float | None
    method: str
    source: str = ""

    @property
    def mask(self) -> np.ndarray:
        return self.alpha > 0.5

    @property
    def long_side_px(self) -> float:
        """The length of the part along its longest extent (pixels)."""
        ys, xs = np.nonzero(self.mask)
        if len(xs) < 3:
            return float(max(self.alpha.shape))
        (_, _), (w, h), _ = cv2.minAreaRect(np.column_stack([xs, ys]).astype(np.float32))
        return float(max(w, h, 1.0))


def _int_box(box_xyxy: Sequence[float], width: int, height: int) -> tuple[int, int, int, int]:
    """The pixels a COCO box covers (edge coordinates → pixel index range), clipped."""
    x0 = max(math.floor(box_xyxy[0]), 0)
    y0 = max(math.floor(box_xyxy[1]), 0)
    x1 = min(math.ceil(box_xyxy[2]), width)
    y1 = min(math.ceil(box_xyxy[3]), height)
    return x0, y0, x1, y1


def ring_width(box_w: int, box_h: int) -> int:
    """How far around a box the table is sampled (pixels)."""
    return max(4, round(0.25 * max(box_w, box_h)))


def colour_distance_mask(crop: np.ndarray, inside: np.ndarray) -> np.ndarray:
    """Pixels of ``crop`` inside the box (``inside``) that differ in colour from the ring
    around it, by Otsu's threshold on the Lab distance to the ring's median colour."""
    lab = cv2.cvtColor(crop, cv2.COLOR_BGR2LAB).astype(np.float32)
    ring = lab[~inside]
    if len(ring) == 0:
        return inside.copy()
    distance = np.linalg.norm(lab - np.median(ring, axis=0), axis=2)
    scaled = np.clip(distance * (255.0 / max(float(distance.max()), 1e-6)), 0, 255)
    values = scaled[inside].astype(np.uint8).reshape(-1, 1)
    threshold, _ = cv2.threshold(values, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    return inside & (scaled > threshold)


def _clean(mask: np.ndarray) -> np.ndarray:
    """Specks removed: an opening, then only components at least a tenth of the largest."""
    m = cv2.morphologyEx(mask.astype(np.uint8), cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    count, labels, stats, _ = cv2.connectedComponentsWithStats(m, connectivity=8)
    if count <= 1:
        return m.astype(bool)
    areas = stats[1:, cv2.CC_STAT_AREA]
    keep = np.flatnonzero(areas >= 0.1 * areas.max()) + 1
    return np.isin(labels, keep)


def _plausible(mask: np.ndarray, inside: np.ndarray) -> bool:
    share = float(mask.sum()) / max(float(inside.sum()), 1.0)
    return MASK_SHARE_RANGE[0] <= share <= MASK_SHARE_RANGE[1]


def foreground_mask(
    image: np.ndarray, box_xyxy: Sequence[float]
) -> tuple[np.ndarray, tuple[int, int, int, int], str]:
    """The part's pixels in and around its box: (mask, (x0, y0, x1, y1) of the crop the mask
    covers, method). The mask is False outside the box."""
    height, width = image.shape[:2]
    bx0, by0, bx1, by1 = _int_box(box_xyxy, width, height)
    ring = ring_width(bx1 - bx0, by1 - by0)
    cx0, cy0 = max(bx0 - ring, 0), max(by0 - ring, 0)
    cx1, cy1 = min(bx1 + ring, width), min(by1 + ring, height)
    crop = np.ascontiguousarray(image[cy0:cy1, cx0:cx1])
    inside = np.zeros(crop.shape[:2], bool)
    inside[by0 - cy0 : by1 - cy0, bx0 - cx0 : bx1 - cx0] = True
    rect = (cx0, cy0, cx1, cy1)
    if inside.all():
        return inside, rect, "box"  # no table around the box to learn from
    by_colour = colour_distance_mask(crop, inside)
    seeds = np.full(crop.shape[:2], cv2.GC_BGD, np.uint8)
    seeds[inside] = cv2.GC_PR_BGD
    seeds[by_colour] = cv2.GC_PR_FGD
    bgd, fgd = np.zeros((1, 65), np.float64), np.zeros((1, 65), np.float64)
    cv2.setRNGSeed(GRABCUT_SEED)
    try:
        cv2.grabCut(crop, seeds, None, bgd, fgd, GRABCUT_ITERATIONS, cv2.GC_INIT_WITH_MASK)
        cut = _clean(((seeds == cv2.GC_FGD) | (seeds == cv2.GC_PR_FGD)) & inside)
    except cv2.error:  # too few pixels of one kind for its colour model
        cut = np.zeros_like(inside)
    if _plausible(cut, inside):
        return cut, rect, "grabcut"
    by_colour = _clean(by_colour)
    if _plausible(by_colour, inside):
        return by_colour, rect, "colour"
    return inside, rect, "box"


def mask_axis(mask: np.ndarray) -> float | None:
    """The long axis of ``mask`` (degrees CCW on screen, [0, 180)) when it is clearly
    elongated, else None."""
    ys, xs = np.nonzero(mask)
    if len(xs) < 5:
        return None
    points = np.column_stack([xs, ys]).astype(np.float64)
    cov = np.cov(points, rowvar=False)
    values, vectors = np.linalg.eigh(cov)  # ascending
    if values[0] <= 1e-9 or math.sqrt(values[1] / values[0]) < ELONGATION_FOR_AXIS:
        return None
    dx, dy = vectors[:, 1]
    return axis_angle(float(dx), float(dy))


def feathered(mask: np.ndarray, sigma: float = 0.7) -> np.ndarray:
    """A hard mask as soft coverage (its edge a pixel wide), float32 in [0, 1]."""
    soft = cv2.GaussianBlur(mask.astype(np.float32), (0, 0), sigma)
    return np.clip(soft, 0.0, 1.0)


@dataclass(frozen=True)
class CutoutReport:
    """What was cut from a dataset: the cut-outs, and per image the pixels its labelled boxes
    cover (what to inpaint to see the table without its parts)."""

    cutouts: list[Cutout]
    part_masks: dict[int, np.ndarray]
    skipped: int  # parts too small, cut by the image's edge, or on a blank patch


def cut_dataset(dataset: CocoDataset) -> CutoutReport:
    """Every labelled part of ``dataset`` that lies whole in its image, cut out."""
    cutouts: list[Cutout] = []
    part_masks: dict[int, np.ndarray] = {}
    skipped = 0
    by_image = dataset.annotations_by_image()
    for entry in dataset.images:
        image = dataset.read_image(entry)
        height, width = image.shape[:2]
        covered = np.zeros((height, width), bool)
        for ann in by_image.get(entry.id, []):
            x0, y0, x1, y1 = _int_box(ann.box_xyxy, width, height)
            at_edge = x0 <= 0 or y0 <= 0 or x1 >= width or y1 >= height
            if at_edge or min(x1 - x0, y1 - y0) < MIN_CUTOUT_SIDE_PX:
                covered[y0:y1, x0:x1] = True
                skipped += 1
                continue
            if float(image[y0:y1, x0:x1].std()) < MIN_CUTOUT_CONTRAST:
                skipped += 1
                continue
            mask, (cx0, cy0, _cx1, _cy1), method = foreground_mask(image, ann.box_xyxy)
            covered[y0:y1, x0:x1] = True  # the whole box: a mask may miss a part's rim
            tight = mask[y0 - cy0 : y1 - cy0, x0 - cx0 : x1 - cx0]
            pixels = image[y0:y1, x0:x1].copy()
            angle = ann.angle if ann.angle is not None else mask_axis(tight)
            cutouts.append(
                Cutout(
                    ann.category,
                    pixels,
                    feathered(tight),
                    None if angle is None else float(angle) % 180.0,
                    method,
                    f"{entry.file_name}#{ann.id}",
                )
            )
        part_masks[entry.id] = covered
    methods = {m: sum(c.method == m for c in cutouts) for m in ("grabcut", "colour", "box")}
    log.info("cut %d parts (%s), %d left out", len(cutouts), methods, skipped)
    return CutoutReport(cutouts, part_masks, skipped)


def remove_parts(image: np.ndarray, covered: np.ndarray, grow_px: int = 4) -> np.ndarray:
    """``image`` with the ``covered`` pixels (grown by ``grow_px`` to take the parts' shadows
    and soft edges too) filled in from the table around them."""
    if not covered.any():
        return image.copy()
    size = 2 * grow_px + 1
    grown = cv2.dilate(covered.astype(np.uint8), np.ones((size, size), np.uint8))
    return cv2.inpaint(image, grown, 7, cv2.INPAINT_TELEA)
