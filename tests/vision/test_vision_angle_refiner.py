"""The angle refiner: crops turned the right way, learning a residual, stored in a DiffDDet file."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
from test_vision_letterbox import bar_frame, measured_angle

from sorter_gui.domain.angles import axial_difference
from sorter_gui.vision.angle_refiner import AngleRefiner, RefinerConfig, crop_parts
from sorter_gui.vision.angle_refiner_train import (
    end_to_end_errors,
    train_refiner,
    wrap_residual,
)
from sorter_gui.vision.dataset import CocoDataset, write_image


@pytest.fixture(autouse=True)
def _one_thread():
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.mark.parametrize("angle", [0.0, 33.0, 90.0, 151.0])
@pytest.mark.parametrize("offset", [0.0, 12.0, -20.0])
def test_a_crop_turned_by_the_estimate_shows_the_residual(angle: float, offset: float) -> None:
    frame, corners = bar_frame(640, 512, (300.0, 260.0), angle)
    box = np.concatenate([corners.min(0), corners.max(0)])[None]
    crop = crop_parts(frame, box, [angle + offset], RefinerConfig(crop=96))[0]
    assert axial_difference(measured_angle(crop), -offset) < 1.0


def bars_dataset(folder: Path, images: int, seed: int) -> CocoDataset:
    """Bars at any angle, two or three per 160x128 image, some at the image edge."""
    rng = np.random.default_rng(seed)
    ds = CocoDataset(root=folder)
    folder.mkdir(parents=True, exist_ok=True)
    for i in range(images):
        image = np.full((128, 160, 3), 60, np.uint8)
        labels = []
        for cx, cy in ((45.0, 40.0), (115.0, 85.0), (50.0, 100.0))[: int(rng.integers(2, 4))]:
            angle = float(rng.uniform(0, 180))
            rect = ((cx + rng.uniform(-4, 4), cy + rng.uniform(-4, 4)), (44.0, 9.0), -angle)
            pts = cv2.boxPoints(rect)
            colour = tuple(int(c) for c in rng.integers(150, 255, 3))
            cv2.fillConvexPoly(image, np.round(pts * 16).astype(np.int32), colour, 16, 4)
            x0, y0 = pts.min(0)
            x1, y1 = pts.max(0)
            labels.append(
                {
                    "category": 0,
                    "bbox": (x0, y0, x1 - x0, y1 - y0),
                    "direction": round(angle / 45.0) % 4,
                    "angle": angle,
                }
            )
        name = f"bars_{i:03d}.png"
        write_image(folder / name, image)
        ds.add_image(name, 160, 128, labels)
    ds.save(folder)
    return CocoDataset.load(folder)


def test_training_learns_to_read_the_residual(tmp_path: Path) -> None:
    train = bars_dataset(tmp_path / "train", 40, seed=1)
    val = bars_dataset(tmp_path / "val", 10, seed=2)
    cfg = RefinerConfig(widths=(8, 16, 16, 32), hidden=32)
    untrained = AngleRefiner(cfg)
    before = end_to_end_errors(untrained, [val], np.random.default_rng(5), 10)
    model, summary = train_refiner([train], [val], cfg, steps=250, batch_size=64, lr=3e-3)
    after = end_to_end_errors(model, [val], np.random.default_rng(5), 10)
    assert summary["val"]["median_deg"] == pytest.approx(float(np.median(after)), abs=3.0)
    # started up to 15° off: the untrained refiner wanders, the trained one comes back
    assert np.median(after) < 3.0 < np.median(before)


def test_residuals_wrap_into_a_half_turn() -> None:
    assert wrap_residual(np.array([0.0, 91.0, -91.0, 179.0, 45.0])) == pytest.approx(
        [0.0, -89.0, 89.0, -1.0, 45.0]
    )
    assert math.isclose(float(wrap_residual(np.array([-90.0]))[0]), -90.0)
