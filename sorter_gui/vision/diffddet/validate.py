"""Validation during training: detections on a dataset, scored with ``vision.evaluate``, and
their matches by score (what the operating point is chosen from)."""

from __future__ import annotations

from typing import Any

import torch

from sorter_gui.vision.dataset import CocoDataset
from sorter_gui.vision.detection import Detection
from sorter_gui.vision.diffddet.detector import DiffDDetDetector
from sorter_gui.vision.diffddet.model import DiffDDet
from sorter_gui.vision.evaluate import evaluate_report, scored_results
from sorter_gui.vision.operating_point import ScoredMatches

EVAL_SCORE_THRESHOLD = 0.05  # low, so mAP sees the whole precision-recall curve


def predict_dataset(
    detector: DiffDDetDetector, dataset: CocoDataset, batch_size: int = 4
) -> dict[int, list[Detection]]:
    out: dict[int, list[Detection]] = {}
    entries = list(dataset.images)
    for i in range(0, len(entries), batch_size):
        chunk = entries[i : i + batch_size]
        images = [dataset.read_image(e) for e in chunk]
        for entry, dets in zip(chunk, detector.detect_batch(images), strict=True):
            out[entry.id] = dets
    return out


def subset(dataset: CocoDataset, max_images: int) -> CocoDataset:
    """The first ``max_images`` images (the whole dataset when it has no more)."""
    return dataset if len(dataset) <= max_images else dataset.select(dataset.images[:max_images])


@torch.no_grad()
def validate_scored(
    model: DiffDDet, dataset: CocoDataset, max_images: int, device: str = "cpu", steps: int = 1
) -> tuple[dict[str, Any], ScoredMatches]:
    """The metrics on (the first ``max_images`` of) ``dataset`` and the matches by score."""
    part = subset(dataset, max_images)
    detector = DiffDDetDetector(model, device, steps, EVAL_SCORE_THRESHOLD)
    was_training = model.training
    try:
        results, matches = scored_results(part, predict_dataset(detector, part))
        return evaluate_report(part, results).metrics, matches
    finally:
        model.train(was_training)


def validate_model(
    model: DiffDDet, dataset: CocoDataset, max_images: int, device: str = "cpu", steps: int = 1
) -> dict[str, Any]:
    return validate_scored(model, dataset, max_images, device, steps)[0]
