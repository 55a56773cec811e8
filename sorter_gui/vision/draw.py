"""Oriented overlays: box, a bar along the part's direction, category colour, label and score."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from sorter_gui.domain.catalogue import FALLBACK_RGB, Catalogue
from sorter_gui.vision.dataset import CocoDataset, write_image
from sorter_gui.vision.detection import CATEGORIES, DIRECTION_DEGREES, Detection


def category_color(category: int, names: Sequence[str] = CATEGORIES) -> tuple[int, int, int]:
    """BGR colour of a category index into ``names`` (the catalogue's colours)."""
    if 0 <= category < len(names):
        return Catalogue.of(names).bgr(category)
    r, g, b = FALLBACK_RGB
    return (b, g, r)


def direction_segment(
    box_xyxy: Sequence[float], angle_deg: float, fill: float = 0.9
) -> tuple[tuple[float, float], tuple[float, float]]:
    """End points of a segment through the box centre along ``angle_deg`` (CCW on screen),
    as long as fits inside the box times ``fill``."""
    x0, y0, x1, y1 = box_xyxy
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    a = math.radians(angle_deg)
    dx, dy = math.cos(a), -math.sin(a)
    hw, hh = (x1 - x0) / 2, (y1 - y0) / 2
    limits = [
        hw / abs(dx) if abs(dx) > 1e-9 else math.inf,
        hh / abs(dy) if abs(dy) > 1e-9 else math.inf,
    ]
    t = min(limits) * fill
    return (cx - t * dx, cy - t * dy), (cx + t * dx, cy + t * dy)


def draw_label(
    image: np.ndarray,
    box_xyxy: Sequence[float],
    category: int,
    direction: int | None,
    *,
    angle_deg: float | None = None,
    score: float | None = None,
    thickness: int = 2,
    font_scale: float = 0.5,
    names: Sequence[str] = CATEGORIES,
    corners: np.ndarray | None = None,
) -> None:
    """Draw one part in place (no direction bar where the direction is unknown; the oriented
    box's outline where ``corners`` are given)."""
    color = category_color(category, names)
    x0, y0, x1, y1 = (round(v) for v in box_xyxy)
    cv2.rectangle(image, (x0, y0), (x1, y1), color, max(1, thickness // 2), cv2.LINE_AA)
    if corners is not None:
        cv2.polylines(image, [np.round(corners).astype(np.int32)], True, color, 1, cv2.LINE_AA)
    if direction is not None or angle_deg is not None:
        angle = float(DIRECTION_DEGREES[direction]) if angle_deg is None else angle_deg  # type: ignore[index]
        p, q = direction_segment(box_xyxy, angle)
        cv2.line(
            image,
            (round(p[0]), round(p[1])),
            (round(q[0]), round(q[1])),
            color,
            thickness + 1,
            cv2.LINE_AA,
        )
    name = names[category] if 0 <= category < len(names) else str(category)
    text = f"{name}{'' if direction is None else direction}" + (
        "" if score is None else f" {score:.2f}"
    )
    (tw, th), base = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, font_scale, 1)
    ty = y0 - 3 if y0 - th - base - 3 >= 0 else y1 + th + 3
    cv2.rectangle(image, (x0, ty - th - 2), (x0 + tw + 2, ty + base - 1), (0, 0, 0), -1)
    cv2.putText(
        image, text, (x0 + 1, ty - 1), cv2.FONT_HERSHEY_SIMPLEX, font_scale, color, 1, cv2.LINE_AA
    )


def draw_detections(
    image: np.ndarray,
    detections: Sequence[Detection],
    *,
    thickness: int = 2,
    names: Sequence[str] = CATEGORIES,
) -> np.ndarray:
    """A copy of ``image`` with every detection drawn (``names``: the detector's parts)."""
    out = image.copy()
    for d in detections:
        draw_label(
            out,
            d.box_xyxy,
            d.category,
            d.direction,
            angle_deg=d.angle_deg,
            score=d.score,
            thickness=thickness,
            names=names,
        )
    return out


def contact_sheet(
    dataset: CocoDataset,
    *,
    columns: int = 4,
    tile_width: int = 400,
    max_images: int = 16,
) -> np.ndarray:
    """The first ``max_images`` images of ``dataset``, labels drawn, in a grid."""
    entries = dataset.images[:max_images]
    if not entries:
        raise ValueError("the dataset has no images")
    by_image = dataset.annotations_by_image()
    tiles = []
    for entry in entries:
        image = dataset.read_image(entry)
        scale = tile_width / image.shape[1]
        tile = cv2.resize(
            image, (tile_width, max(1, round(image.shape[0] * scale))), interpolation=cv2.INTER_AREA
        )
        for a in by_image.get(entry.id, []):
            draw_label(
                tile,
                [v * scale for v in a.box_xyxy],
                a.category,
                a.direction,
                angle_deg=a.angle,
                thickness=1,
                font_scale=0.35,
                names=dataset.categories,
                corners=None if a.rbox is None else a.rbox.corners() * scale,
            )
        caption = f"{entry.file_name}  ({len(by_image.get(entry.id, []))} parts)"
        cv2.rectangle(tile, (0, 0), (tile_width, 16), (0, 0, 0), -1)
        cv2.putText(
            tile, caption, (4, 12), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1, cv2.LINE_AA
        )
        tiles.append(tile)
    tile_h = max(t.shape[0] for t in tiles)
    cols = min(columns, len(tiles))
    rows = math.ceil(len(tiles) / cols)
    gap = 4
    sheet = np.full(
        (rows * tile_h + (rows - 1) * gap, cols * tile_width + (cols - 1) * gap, 3), 32, np.uint8
    )
    for i, tile in enumerate(tiles):
        r, c = divmod(i, cols)
        y, x = r * (tile_h + gap), c * (tile_width + gap)
        sheet[y : y + tile.shape[0], x : x + tile_width] = tile
    return sheet


def save_contact_sheet(dataset: CocoDataset, path: str | Path, **kwargs: int) -> Path:
    return write_image(path, contact_sheet(dataset, **kwargs))
