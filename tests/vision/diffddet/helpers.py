"""Hand-made images for the detector tests: coloured bars in the four directions."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np

from sorter_gui.vision.dataset import CocoDataset, write_image

COLOURS = ((40, 40, 220), (220, 80, 30), (40, 200, 60))  # BGR per category


def bar_image(
    width: int, height: int, parts: list[tuple[int, int, float, float]], length: float = 26.0
) -> tuple[np.ndarray, list[dict]]:
    """parts: (category, direction, cx, cy) → image and COCO-style labels."""
    image = np.full((height, width, 3), 200, np.uint8)
    labels = []
    for category, direction, cx, cy in parts:
        a = math.radians(45.0 * direction)
        u = np.array([math.cos(a), -math.sin(a)])  # CCW on screen, v down
        v = np.array([-u[1], u[0]])
        half_l, half_w = length / 2, 4.0
        corners = np.array(
            [
                [cx, cy] + su * half_l * u + sv * half_w * v
                for su, sv in ((-1, -1), (1, -1), (1, 1), (-1, 1))
            ]
        )
        cv2.fillPoly(image, [np.round(corners).astype(np.int32)], COLOURS[category])
        x0, y0 = corners.min(0)
        x1, y1 = corners.max(0)
        labels.append(
            {"category": category, "bbox": (x0, y0, x1 - x0, y1 - y0), "direction": direction}
        )
    return image, labels


def bar_dataset(
    folder: Path,
    count: int,
    width: int = 128,
    height: int = 96,
    seed: int = 0,
    parts: int = 3,
    grid: tuple[int, int] = (3, 2),
):
    """``count`` images with ``parts`` bars each, one per cell of a ``grid`` (columns, rows)."""
    rng = np.random.default_rng(seed)
    cols, rows = grid
    ds = CocoDataset(root=folder)
    folder.mkdir(parents=True, exist_ok=True)
    for i in range(count):
        placed = []
        for c in rng.permutation(cols * rows)[:parts]:
            cx = (c % cols + 0.5) * width / cols + rng.uniform(-3, 3)
            cy = (c // cols + 0.5) * height / rows + rng.uniform(-3, 3)
            placed.append((int(rng.integers(3)), int(rng.integers(4)), cx, cy))
        image, labels = bar_image(width, height, placed)
        name = f"bars_{i:03d}.png"
        write_image(folder / name, image)
        ds.add_image(name, width, height, labels)
    ds.save(folder)
    return CocoDataset.load(folder)
