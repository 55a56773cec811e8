"""Hand-made images and datasets for the vision-data tests (drawn with OpenCV)."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np

from sorter_gui.vision.dataset import CocoDataset, write_image
from sorter_gui.vision.detection import direction_of_angle


def part_corners(
    center: tuple[float, float], length: float, width: float, angle_deg: float
) -> np.ndarray:
    """Corners (4, 2) of a rectangle whose long axis is at ``angle_deg`` CCW on screen."""
    a = math.radians(angle_deg)
    ux, uy = math.cos(a), -math.sin(a)  # image v points down
    vx, vy = -uy, ux
    cx, cy = center
    hl, hw = length / 2.0, width / 2.0
    return np.array(
        [
            (cx + sx * hl * ux + sy * hw * vx, cy + sx * hl * uy + sy * hw * vy)
            for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))
        ],
        dtype=np.float64,
    )


def draw_part(
    image: np.ndarray,
    center: tuple[float, float],
    length: float,
    width: float,
    angle_deg: float,
    color: tuple[int, int, int] = (40, 160, 40),
) -> tuple[float, float, float, float]:
    """Fill an oriented rectangle; returns its axis-aligned COCO bbox."""
    corners = part_corners(center, length, width, angle_deg)
    cv2.fillPoly(image, [np.round(corners).astype(np.int32)], color, lineType=cv2.LINE_AA)
    x0, y0 = corners.min(axis=0)
    x1, y1 = corners.max(axis=0)
    return (float(x0), float(y0), float(x1 - x0), float(y1 - y0))


def measured_angle(image: np.ndarray) -> float:
    """Long-axis angle (deg CCW on screen, [0, 180)) of the one bright blob in ``image``."""
    gray = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    ys, xs = np.nonzero(gray > 60)
    pts = np.stack([xs, -ys], axis=1).astype(np.float64)  # y up, so angles are CCW
    pts -= pts.mean(axis=0)
    _, vecs = np.linalg.eigh(pts.T @ pts)
    major = vecs[:, -1]
    return math.degrees(math.atan2(major[1], major[0])) % 180.0


PARTS = (
    # (category 0-based, centre, length, width, angle)
    (0, (60.0, 60.0), 70.0, 16.0, 0.0),
    (1, (180.0, 70.0), 80.0, 30.0, 45.0),
    (2, (80.0, 170.0), 90.0, 20.0, 90.0),
    (0, (200.0, 180.0), 70.0, 16.0, 135.0),
)


def make_dataset(root: Path, images: int = 2, size: tuple[int, int] = (256, 240)) -> CocoDataset:
    """A small dataset of drawn parts on a grey background, saved to ``root``."""
    width, height = size
    dataset = CocoDataset(root=root)
    for index in range(images):
        image = np.full((height, width, 3), 90, dtype=np.uint8)
        labels = []
        for category, center, length, w, angle in PARTS[: 2 + index % 3]:
            bbox = draw_part(image, center, length, w, angle + 3.0 * index)
            labels.append(
                {
                    "category": category,
                    "bbox": bbox,
                    "direction": direction_of_angle(angle + 3.0 * index),
                    "angle": (angle + 3.0 * index) % 180.0,
                }
            )
        name = f"img_{index:03d}.png"
        write_image(root / name, image)
        dataset.add_image(name, width, height, labels)
    dataset.save(root)
    return dataset
