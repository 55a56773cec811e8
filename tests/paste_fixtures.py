"""A tiny labelled dataset drawn by hand for the copy-paste tests: a mottled grey table with
red elongated ellipses (part 0, "pin") and blue discs (part 1, "washer"), each boxed exactly,
and the true mask of every part kept beside it. Imported by name (``tests/`` is on
``sys.path``, as for ``support``) by the vision and sim copy-paste tests."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from sorter_gui.vision.dataset import CocoDataset, write_image

WIDTH, HEIGHT = 160, 128
PARTS = ("pin", "washer")
RED, BLUE = (40, 40, 210), (200, 90, 30)


@dataclass(frozen=True)
class DrawnPart:
    category: int
    mask: np.ndarray  # (HEIGHT, WIDTH) bool
    angle: float | None  # degrees CCW on screen, None for a disc

    @property
    def box_xyxy(self) -> tuple[float, float, float, float]:
        ys, xs = np.nonzero(self.mask)
        return float(xs.min()), float(ys.min()), float(xs.max() + 1), float(ys.max() + 1)


def table(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    base = rng.normal(150, 6, size=(HEIGHT // 8, WIDTH // 8, 3)).astype(np.float32)
    image = cv2.resize(base, (WIDTH, HEIGHT), interpolation=cv2.INTER_CUBIC)
    image += rng.normal(0, 2.0, size=image.shape).astype(np.float32)
    return np.clip(image, 0, 255).astype(np.uint8)


def ellipse_mask(cx: float, cy: float, half_l: float, half_w: float, angle: float) -> np.ndarray:
    """An ellipse whose long axis lies ``angle`` degrees CCW on screen."""
    mask = np.zeros((HEIGHT, WIDTH), np.uint8)
    # OpenCV's ellipse angle turns clockwise on screen
    cv2.ellipse(mask, ((cx, cy), (2 * half_l, 2 * half_w), -angle), 1, -1)
    return mask.astype(bool)


def draw(seed: int) -> tuple[np.ndarray, list[DrawnPart]]:
    image = table(seed)
    parts = [
        DrawnPart(0, ellipse_mask(45, 40, 22, 7, 30.0), 30.0),
        DrawnPart(1, ellipse_mask(110, 45, 13, 13, 0.0), None),
        DrawnPart(0, ellipse_mask(80, 95, 20, 6, 120.0), 120.0),
    ]
    for part in parts:
        image[part.mask] = RED if part.category == 0 else BLUE
    return image, parts


def write_dataset(folder: Path, images: int = 3) -> CocoDataset:
    """``images`` drawn photos with axis-aligned labels (no angles, as YOLO labels give)."""
    dataset = CocoDataset(root=folder, categories=PARTS)
    folder.mkdir(parents=True, exist_ok=True)
    for i in range(images):
        image, parts = draw(i)
        name = f"photo_{i}.png"
        write_image(folder / name, image)
        labels = []
        for p in parts:
            x0, y0, x1, y1 = p.box_xyxy
            labels.append({"category": p.category, "bbox": (x0, y0, x1 - x0, y1 - y0)})
        dataset.add_image(name, WIDTH, HEIGHT, labels)
    dataset.save(folder)
    return dataset


def axial_gap(a: float, b: float) -> float:
    d = abs(a - b) % 180.0
    return min(d, 180.0 - d)


def mask_angle(mask: np.ndarray) -> float:
    ys, xs = np.nonzero(mask)
    _values, vectors = np.linalg.eigh(np.cov(np.column_stack([xs, ys]).astype(float), rowvar=False))
    dx, dy = vectors[:, 1]
    return math.degrees(math.atan2(-dy, dx)) % 180.0
