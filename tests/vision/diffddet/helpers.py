"""Hand-made images for the detector tests: coloured bars in the four directions."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import yaml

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


def part_colour(index: int) -> tuple[int, int, int]:
    """A distinct BGR colour per class index (hue steps)."""
    hsv = np.uint8([[[(index * 37) % 180, 220, 230]]])
    return tuple(int(v) for v in cv2.cvtColor(hsv, cv2.COLOR_HSV2BGR)[0, 0])  # type: ignore[return-value]


def write_yolo_obb(
    root: Path,
    names: tuple[str, ...],
    splits: dict[str, int],
    size: tuple[int, int] = (1280, 720),
    seed: int = 0,
) -> Path:
    """An Ultralytics YOLO-OBB dataset as a labelling tool exports it: ``images/<split>/*.jpg``,
    ``labels/<split>/*.txt`` (``class x1 y1 .. x4 y4``, normalised) and ``data.yaml``; every
    image holds one bar of each class at its own angle."""
    w, h = size
    rng = np.random.default_rng(seed)
    cols = max(1, min(len(names), 4))
    rows = -(-len(names) // cols)
    for split, count in splits.items():
        for i in range(count):
            image = rng.integers(90, 130, size=(h, w, 3), dtype=np.uint8)
            lines = []
            for k in range(len(names)):
                cx = (k % cols + 0.5) * w / cols + rng.uniform(-20, 20)
                cy = (k // cols + 0.5) * h / rows + rng.uniform(-20, 20)
                length, width = 0.6 * min(w / cols, h / rows), 0.15 * min(w / cols, h / rows)
                a = math.radians(rng.uniform(0, 180))
                u = np.array([math.cos(a), -math.sin(a)])
                v = np.array([math.sin(a), math.cos(a)])
                pts = np.array(
                    [
                        [cx, cy] + su * length / 2 * u + sv * width / 2 * v
                        for su, sv in ((-1, -1), (1, -1), (1, 1), (-1, 1))
                    ]
                )
                cv2.fillPoly(image, [np.round(pts).astype(np.int32)], part_colour(k))
                norm = (pts / [w, h]).reshape(-1)
                lines.append(f"{k} " + " ".join(f"{c:.6f}" for c in norm))
            path = root / "images" / split / f"{split}{i}.jpg"
            path.parent.mkdir(parents=True, exist_ok=True)
            cv2.imwrite(str(path), image)
            txt = root / "labels" / split / f"{split}{i}.txt"
            txt.parent.mkdir(parents=True, exist_ok=True)
            txt.write_text("\n".join(lines) + "\n")
    config = {"path": ".", **{s: f"images/{s}" for s in splits}, "names": list(names)}
    (root / "data.yaml").write_text(yaml.safe_dump(config))
    return root / "data.yaml"


TINY_NETWORK = """
[model]
input_width = 64
input_height = 64
widths = [8, 8, 16, 16]
stem_width = 8
layers = [1, 1, 1, 1]
hidden_dim = 16
num_heads = 2
dim_feedforward = 32
dim_dynamic = 4
num_stages = 2
num_proposals = 8
"""


def tiny_run_toml(
    iterations: int = 2, val_every: int = 2, val_images: int | None = None, **train: float
) -> str:
    """A sorter-train config of a tiny network that trains in seconds; ``train``: more
    ``[train]`` settings."""
    settings = {"iterations": iterations, "batch_size": 2, "checkpoint_every": 2}
    settings["val_every"] = val_every
    if val_images is not None:
        settings["val_images"] = val_images
    settings |= {"log_every": 1, "threads": 1, **train}
    return TINY_NETWORK + "\n[train]\n" + "".join(f"{k} = {v}\n" for k, v in settings.items())
