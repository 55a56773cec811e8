"""A new model against the current one on the held-out images: per-part AP, direction and
angle error (``sorter_gui.vision.evaluate``), and the misses and false positives to look at.

Detections name their part by the detector's own class order; they are mapped to the
dataset's parts by name first, so models with other catalogues compare fairly (a part the
dataset does not have counts as neither).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sorter_gui.domain.angles import axial_difference
from sorter_gui.vision.dataset import CocoDataset
from sorter_gui.vision.detection import Detection
from sorter_gui.vision.evaluate import MATCH_IOU, box_iou, evaluate_report


@dataclass(frozen=True)
class ErrorCase:
    """A labelled part the model did not find (``miss``), or a find with no labelled part
    under it (``false positive``)."""

    kind: str
    image_id: int
    image: str
    part: str
    box_xyxy: tuple[float, float, float, float]
    angle_deg: float | None = None
    score: float | None = None


@dataclass(frozen=True)
class PartScore:
    ap50: float | None
    ap50_95: float | None
    labelled: int
    found: int
    direction_accuracy: float | None
    angle_median_deg: float | None


@dataclass(frozen=True)
class ModelScore:
    name: str
    metrics: dict[str, Any]
    parts: dict[str, PartScore]
    misses: list[ErrorCase] = field(default_factory=list)
    false_positives: list[ErrorCase] = field(default_factory=list)
    seconds_per_image: float | None = None
    foreign: int = 0  # detections of parts the dataset does not have

    @property
    def map50(self) -> float | None:
        return self.metrics["category"]["map50"]


@dataclass(frozen=True)
class Comparison:
    images: int
    ground_truth: int
    parts: tuple[str, ...]
    new: ModelScore
    current: ModelScore


def remap(
    found: Mapping[int, Sequence[Detection]], detector_parts: Sequence[str], parts: Sequence[str]
) -> tuple[dict[int, list[Detection]], int]:
    """Detections re-indexed into ``parts`` by name; and how many named another part."""
    index = {name: parts.index(name) for name in detector_parts if name in parts}
    out: dict[int, list[Detection]] = {}
    foreign = 0
    for image_id, dets in found.items():
        kept = []
        for d in dets:
            name = detector_parts[d.category] if 0 <= d.category < len(detector_parts) else None
            if name in index:
                kept.append(d if index[name] == d.category else _recat(d, index[name]))
            else:
                foreign += 1
        out[image_id] = kept
    return out, foreign


def _recat(d: Detection, category: int) -> Detection:
    return Detection(d.box_xyxy, category, d.direction, d.score, d.angle_deg, d.angle_confidence)


def score_model(
    name: str,
    dataset: CocoDataset,
    found: Mapping[int, Sequence[Detection]],
    detector_parts: Sequence[str],
    seconds_per_image: float | None = None,
) -> ModelScore:
    parts = dataset.categories
    mapped, foreign = remap(found, detector_parts, parts)
    for entry in dataset.images:
        mapped.setdefault(entry.id, [])
    report = evaluate_report(dataset, mapped)
    misses, false_pos, pairs = _match(dataset, mapped)
    per_part = {}
    for k, part in enumerate(parts):
        ap = report.metrics["per_class"][part]
        mine = [(a, d) for a, d in pairs if a.category == k]
        directed = [(a, d) for a, d in mine if a.direction is not None]
        angles = [
            axial_difference(d.angle_deg, a.angle)
            for a, d in directed
            if a.angle is not None and d.angle_confidence > 0
        ]
        per_part[part] = PartScore(
            ap50=ap["ap50"],
            ap50_95=ap["ap50_95"],
            labelled=sum(a.category == k for a in dataset.annotations),
            found=len(mine),
            direction_accuracy=(
                sum(a.direction == d.direction for a, d in directed) / len(directed)
                if directed
                else None
            ),
            angle_median_deg=float(np.median(angles)) if angles else None,
        )
    return ModelScore(name, report.metrics, per_part, misses, false_pos, seconds_per_image, foreign)


def _match(dataset: CocoDataset, found: Mapping[int, Sequence[Detection]]):
    """Greedy by score per image and part, IoU >= 0.5 (as the evaluation matches)."""
    misses: list[ErrorCase] = []
    false_pos: list[ErrorCase] = []
    pairs = []
    parts = dataset.categories
    for entry in dataset.images:
        anns = dataset.annotations_for(entry.id)
        dets = sorted(found.get(entry.id, ()), key=lambda d: -d.score)
        for k in range(len(parts)):
            gts = [a for a in anns if a.category == k]
            mine = [d for d in dets if d.category == k]
            taken = [False] * len(gts)
            if gts and mine:
                iou = box_iou(
                    np.array([_xywh(d.box_xyxy) for d in mine]), np.array([a.bbox for a in gts])
                )
            for i, d in enumerate(mine):
                j = -1
                if gts:
                    row = np.where(taken, -1.0, iou[i])
                    j = int(np.argmax(row))
                    if row[j] < MATCH_IOU:
                        j = -1
                if j >= 0:
                    taken[j] = True
                    pairs.append((gts[j], d))
                else:
                    false_pos.append(
                        ErrorCase(
                            "false positive",
                            entry.id,
                            entry.file_name,
                            parts[k],
                            d.box_xyxy,
                            d.angle_deg,
                            d.score,
                        )
                    )
            for a, hit in zip(gts, taken, strict=True):
                if not hit:
                    misses.append(
                        ErrorCase("miss", entry.id, entry.file_name, parts[k], a.box_xyxy, a.angle)
                    )
    return misses, false_pos, pairs


def _xywh(box: tuple[float, float, float, float]) -> list[float]:
    x0, y0, x1, y1 = box
    return [x0, y0, x1 - x0, y1 - y0]
