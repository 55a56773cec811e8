"""The yardstick every detector is measured with.

The figures, all fractions in [0, 1]:

(a) ``category``: COCO mAP50 and mAP50:95 (pycocotools) over the dataset's categories, on
    every labelled part;
(b) ``category_direction``: the same over the combined classes (category x 4 directions,
    ``stabilivolt3``...), the metric of the paper's Table II;
(c) ``direction_accuracy``: on detections matched to a ground-truth part (IoU >= 0.5, same
    category, greedy by descending score), the fraction whose direction is right;
(d) ``angle``: on the same matches, where both the label and the detection have an angle, the
    undirected angle error in degrees (median, 95th percentile, share within 5° and 15°).

(b), (c) and (d) count only parts whose direction is labelled (an axis-aligned label has
none): for (b), such parts are left out of the ground truth and so are the detections matched
to them (they are neither right nor false positives). ``EvaluationReport.direction_labelled``
says how many parts that is, and the printed table says so when it is not all of them.

``per_class`` holds AP50 and AP50:95 for each category and each combined class (``None`` for a
class with no ground truth in the dataset).

(e) ``operating_point`` (given a score threshold, the model's own): recall and precision of the
    detections scoring at least that, the share of images with every part found and the share
    with no false detection (:mod:`sorter_gui.vision.operating_point`), on every labelled part.
"""

from __future__ import annotations

import contextlib
import copy
import io
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sorter_gui.domain.angles import axial_difference
from sorter_gui.vision.dataset import CATEGORY_IDS, CocoDataset
from sorter_gui.vision.detection import (
    CATEGORIES,
    NUM_DIRECTIONS,
    Detection,
    Detector,
    combined_label,
)
from sorter_gui.vision.operating_point import ScoredMatches, figures_at, scored_matches
from sorter_gui.vision.results import check_results, detections_to_results

MATCH_IOU = 0.5
#: The combined classes of the default catalogue (``combined_labels(dataset.categories)``).
COMBINED_LABELS: tuple[str, ...] = tuple(
    combined_label(c, d) for c in range(len(CATEGORIES)) for d in range(NUM_DIRECTIONS)
)


def combined_labels(names: Sequence[str]) -> tuple[str, ...]:
    return tuple(f"{name}{d}" for name in names for d in range(NUM_DIRECTIONS))


Predictions = Sequence[Mapping[str, Any]] | Mapping[int, Sequence[Detection]]


@dataclass(frozen=True)
class EvaluationReport:
    """Everything measured; ``metrics`` is the ``--json`` document."""

    metrics: dict[str, Any]
    images: int
    ground_truth: int
    predictions: int
    #: detections matched one-to-one to a labelled part, with a direction label or without
    matched: int
    direction_correct: int
    #: rows: true direction, columns: predicted direction, on matched detections
    direction_confusion: np.ndarray = field(repr=False)
    #: undirected angle error (degrees) of each matched detection with an angle on both sides
    angle_errors: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0))
    categories: tuple[str, ...] = CATEGORIES
    #: how many ground-truth parts have a labelled direction (what (b), (c), (d) count)
    direction_labelled: int | None = None


def evaluate(dataset: CocoDataset, predictions: Predictions) -> dict[str, Any]:
    """``{"category": {"map50", "map50_95"}, "category_direction": {...},
    "direction_accuracy": float | None, "per_class": {name: {"ap50", "ap50_95"}}}``.

    ``predictions`` is a COCO results list (with ``direction`` per result) or a mapping
    ``image_id -> [Detection, ...]``.
    """
    return evaluate_report(dataset, predictions).metrics


def _checked_results(dataset: CocoDataset, predictions: Predictions) -> list[dict[str, Any]]:
    if isinstance(predictions, Mapping):
        results = detections_to_results(predictions)
    else:
        results = list(predictions)
    return check_results(
        results, image_ids=[e.id for e in dataset.images], categories=len(dataset.categories)
    )


def evaluate_report(
    dataset: CocoDataset, predictions: Predictions, score_threshold: float | None = None
) -> EvaluationReport:
    """The figures; with ``score_threshold`` (the model's operating point) also recall,
    precision and the shares of images with every part found and with no false detection for
    the detections scoring at least that (``metrics["operating_point"]``)."""
    results = _checked_results(dataset, predictions)
    matches = match_detections(dataset, results)
    cat_map50, cat_map, cat_ap = _coco_map(dataset, results, combined=False)
    directed = [r for i, r in enumerate(results) if i not in matches.unknown_direction]
    dir_map50, dir_map, dir_ap = _coco_map(dataset, directed, combined=True)
    matched, correct, confusion = matches.matched, matches.correct, matches.confusion
    labelled = sum(a.direction is not None for a in dataset.annotations)
    if not labelled:
        accuracy: float | None = None
    else:
        accuracy = correct / matched if matched else 0.0
    per_class = {}
    for name, (ap50, ap) in zip(dataset.categories, cat_ap, strict=True):
        per_class[name] = {"ap50": ap50, "ap50_95": ap}
    for name, (ap50, ap) in zip(combined_labels(dataset.categories), dir_ap, strict=True):
        per_class[name] = {"ap50": ap50, "ap50_95": ap}
    metrics = {
        "category": {"map50": cat_map50, "map50_95": cat_map},
        "category_direction": {"map50": dir_map50, "map50_95": dir_map},
        "direction_accuracy": accuracy,
        "angle": angle_summary(matches.angle_errors),
        "per_class": per_class,
    }
    if score_threshold is not None:
        point = figures_at(matches_by_score(dataset, results, matches), score_threshold)
        metrics["operating_point"] = point.to_dict()
    return EvaluationReport(
        metrics=metrics,
        images=len(dataset.images),
        ground_truth=len(dataset.annotations),
        predictions=len(results),
        matched=matches.all_matched,
        direction_correct=correct,
        direction_confusion=confusion,
        angle_errors=matches.angle_errors,
        categories=dataset.categories,
        direction_labelled=labelled,
    )


def angle_summary(errors: np.ndarray) -> dict[str, float | int] | None:
    """Median, 95th percentile and the shares within 5° and 15° of angle errors (degrees)."""
    if errors.size == 0:
        return None
    return {
        "matched": int(errors.size),
        "median_deg": float(np.median(errors)),
        "p95_deg": float(np.percentile(errors, 95)),
        "within_5": float(np.mean(errors <= 5.0)),
        "within_15": float(np.mean(errors <= 15.0)),
    }


# ------------------------------------------------------------------------- COCO mAP
def _class_id(category_id: int, direction: int, combined: bool) -> int:
    return (category_id - 1) * NUM_DIRECTIONS + direction + 1 if combined else category_id


def _coco_map(
    dataset: CocoDataset, results: list[dict[str, Any]], *, combined: bool
) -> tuple[float | None, float | None, list[tuple[float | None, float | None]]]:
    """(mAP50, mAP50:95, per-class [(AP50, AP50:95)]) for the categories, or for the combined
    classes (over the parts whose direction is labelled)."""
    # pycocotools prints progress on stdout; keep it quiet.
    with contextlib.redirect_stdout(io.StringIO()):
        from pycocotools.coco import COCO
        from pycocotools.cocoeval import COCOeval

    names = combined_labels(dataset.categories) if combined else dataset.categories
    categories = [{"id": i + 1, "name": n} for i, n in enumerate(names)]
    truth = [a for a in dataset.annotations if not combined or a.direction is not None]
    gt = {
        "images": [{"id": e.id, "width": e.width, "height": e.height} for e in dataset.images],
        "annotations": [
            {
                "id": index + 1,
                "image_id": a.image_id,
                "category_id": _class_id(a.category_id, a.direction or 0, combined),
                "bbox": list(a.bbox),
                "area": a.area,
                "iscrowd": 0,
            }
            for index, a in enumerate(truth)
        ],
        "categories": categories,
    }
    counts = np.zeros(len(names), dtype=int)
    for ann in gt["annotations"]:
        counts[ann["category_id"] - 1] += 1
    if not results:
        per = [(0.0, 0.0) if n else (None, None) for n in counts]
        value = 0.0 if counts.sum() else None
        return value, value, per

    dt_list = [
        {
            "image_id": r["image_id"],
            "category_id": _class_id(r["category_id"], r["direction"], combined),
            "bbox": [float(v) for v in r["bbox"]],
            "score": float(r["score"]),
        }
        for r in copy.deepcopy(results)
    ]
    with contextlib.redirect_stdout(io.StringIO()):
        coco_gt = COCO()
        coco_gt.dataset = gt
        coco_gt.createIndex()
        coco_dt = coco_gt.loadRes(dt_list)
        evaluator = COCOeval(coco_gt, coco_dt, iouType="bbox")
        evaluator.evaluate()
        evaluator.accumulate()
    # precision: [IoU thresholds T, recall points R, classes K, area ranges A, max dets M]
    precision = evaluator.eval["precision"][:, :, :, 0, -1]
    per: list[tuple[float | None, float | None]] = []
    for k in range(len(names)):
        per.append((_mean_valid(precision[0, :, k]), _mean_valid(precision[:, :, k])))
    return _mean_valid(precision[0]), _mean_valid(precision), per


def _mean_valid(values: np.ndarray) -> float | None:
    valid = values[values > -1]
    return float(np.mean(valid)) if valid.size else None


# ---------------------------------------------------------------- direction accuracy
def box_iou(a_xywh: np.ndarray, b_xywh: np.ndarray) -> np.ndarray:
    """IoU matrix (len(a), len(b)) of COCO ``[x, y, w, h]`` boxes."""
    a = np.asarray(a_xywh, dtype=np.float64).reshape(-1, 4)
    b = np.asarray(b_xywh, dtype=np.float64).reshape(-1, 4)
    ax1, ay1 = a[:, 0] + a[:, 2], a[:, 1] + a[:, 3]
    bx1, by1 = b[:, 0] + b[:, 2], b[:, 1] + b[:, 3]
    iw = np.clip(
        np.minimum(ax1[:, None], bx1[None]) - np.maximum(a[:, None, 0], b[None, :, 0]), 0, None
    )
    ih = np.clip(
        np.minimum(ay1[:, None], by1[None]) - np.maximum(a[:, None, 1], b[None, :, 1]), 0, None
    )
    inter = iw * ih
    union = (a[:, 2] * a[:, 3])[:, None] + (b[:, 2] * b[:, 3])[None] - inter
    return np.where(union > 0, inter / np.where(union > 0, union, 1.0), 0.0)


@dataclass(frozen=True)
class Matches:
    """Detections matched one-to-one to labelled parts (IoU >= 0.5, same category)."""

    confusion: np.ndarray  # 4x4, true x predicted direction, parts with a labelled direction
    angle_errors: np.ndarray  # degrees, where both sides have an angle
    #: indices (into the results) of detections matched to a part of unknown direction
    unknown_direction: frozenset[int] = frozenset()
    #: per result: whether it matched a labelled part (with a direction or without)
    hit: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    #: per annotation (dataset order): the score of the detection matched to it (-inf: none)
    found_at: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def matched(self) -> int:
        """Matched parts whose direction is labelled (what direction accuracy counts)."""
        return int(self.confusion.sum())

    @property
    def all_matched(self) -> int:
        """Every matched part, with a labelled direction or without."""
        return int(np.count_nonzero(self.hit))

    @property
    def correct(self) -> int:
        return int(np.trace(self.confusion))


def match_detections(
    dataset: CocoDataset, results: Sequence[Mapping[str, Any]], iou_threshold: float = MATCH_IOU
) -> Matches:
    """Greedy matching by descending score, per image and category."""
    confusion = np.zeros((NUM_DIRECTIONS, NUM_DIRECTIONS), dtype=int)
    angle_errors: list[float] = []
    unknown: set[int] = set()
    hit = np.zeros(len(results), dtype=bool)
    found_at = np.full(len(dataset.annotations), -np.inf)
    gt_by_key: dict[tuple[int, int], list[int]] = {}
    for g, a in enumerate(dataset.annotations):
        gt_by_key.setdefault((a.image_id, a.category_id), []).append(g)
    dt_by_key: dict[tuple[int, int], list[tuple[int, Mapping[str, Any]]]] = {}
    for index, r in enumerate(results):
        dt_by_key.setdefault((int(r["image_id"]), int(r["category_id"])), []).append((index, r))
    for key, dts in dt_by_key.items():
        gts = [dataset.annotations[g] for g in gt_by_key.get(key, ())]
        if not gts:
            continue
        dts = sorted(dts, key=lambda item: -float(item[1]["score"]))
        iou = box_iou(np.array([d["bbox"] for _, d in dts]), np.array([g.bbox for g in gts]))
        taken = np.zeros(len(gts), dtype=bool)
        for i, (index, det) in enumerate(dts):
            row = np.where(taken, -1.0, iou[i])
            j = int(np.argmax(row))
            if row[j] >= iou_threshold:
                taken[j] = True
                hit[index] = True
                found_at[gt_by_key[key][j]] = float(det["score"])
                true_direction = gts[j].direction
                if true_direction is None:
                    unknown.add(index)
                    continue
                confusion[true_direction, int(det["direction"])] += 1
                true_angle, found_angle = gts[j].angle, det.get("angle")
                if true_angle is not None and found_angle is not None:
                    angle_errors.append(axial_difference(float(found_angle), true_angle))
    return Matches(
        confusion,
        np.asarray(angle_errors, dtype=np.float64),
        frozenset(unknown),
        hit,
        found_at,
    )


def matches_by_score(
    dataset: CocoDataset, results: Sequence[Mapping[str, Any]], matches: Matches
) -> ScoredMatches:
    """``matches`` in the form the operating-point figures read (scores, hits, per image)."""
    return scored_matches(
        [e.id for e in dataset.images],
        np.array([float(r["score"]) for r in results], dtype=np.float64),
        matches.hit,
        [int(r["image_id"]) for r in results],
        [a.image_id for a in dataset.annotations],
        matches.found_at,
    )


def scored_results(
    dataset: CocoDataset, predictions: Predictions
) -> tuple[list[dict[str, Any]], ScoredMatches]:
    """The checked COCO results of ``predictions`` and their matches by score."""
    results = _checked_results(dataset, predictions)
    return results, matches_by_score(dataset, results, match_detections(dataset, results))


# ------------------------------------------------------------------ running a detector
def detect_dataset(
    detector: Detector, dataset: CocoDataset
) -> tuple[dict[int, list[Detection]], list[float]]:
    """Run ``detector`` on every image: (detections per image id, seconds per ``detect`` call).
    Reading the image is not timed."""
    found: dict[int, list[Detection]] = {}
    seconds: list[float] = []
    for entry in dataset.images:
        image = dataset.read_image(entry)
        started = time.perf_counter()
        found[entry.id] = list(detector.detect(image))
        seconds.append(time.perf_counter() - started)
    return found, seconds


# --------------------------------------------------------------------------- table
def _pct(value: float | None) -> str:
    return "   n/a" if value is None else f"{100.0 * value:6.1f}"


def format_report(report: EvaluationReport) -> str:
    """The figures as a plain-text table (percent)."""
    m = report.metrics
    k = len(report.categories)
    labelled = (
        report.ground_truth if report.direction_labelled is None else report.direction_labelled
    )
    lines = [
        f"images {report.images}, ground-truth parts {report.ground_truth}, "
        f"predictions {report.predictions}, matched (IoU>=0.5, same category) {report.matched}",
    ]
    if labelled < report.ground_truth:
        lines.append(
            f"direction labelled on {labelled} of {report.ground_truth} parts: (b), (c) and (d)"
            " count only those (and the detections matched to them)"
        )
    lines += [
        "",
        f"{'metric':<34}{'mAP50 %':>9}{'mAP50:95 %':>12}",
        f"{f'(a) category ({k} classes)':<34}{_pct(m['category']['map50']):>9}"
        f"{_pct(m['category']['map50_95']):>12}",
        f"{f'(b) category x direction ({k * NUM_DIRECTIONS})':<34}"
        f"{_pct(m['category_direction']['map50']):>9}"
        f"{_pct(m['category_direction']['map50_95']):>12}",
        f"{'(c) direction accuracy, matched':<34}{_pct(m['direction_accuracy']):>9}",
    ]
    point = m.get("operating_point")
    if point is not None:
        lines.append(
            f"at the score threshold {point['threshold']:.3f}: recall {_pct(point['recall'])} %"
            f" ({point['found']} of {point['ground_truth']}), precision"
            f" {_pct(point['precision'])} % ({point['detections']} detections); images with"
            f" every part found {_pct(point['images_all_found'])} %, with no false detection"
            f" {_pct(point['images_no_false'])} %"
        )
    angle = m.get("angle")
    if angle is not None:
        lines.append(
            f"(d) angle error on {angle['matched']} matched: median {angle['median_deg']:.2f}°, "
            f"p95 {angle['p95_deg']:.2f}°, within 5° {100 * angle['within_5']:.1f} %, "
            f"within 15° {100 * angle['within_15']:.1f} %"
        )
    lines += [
        "",
        f"{'class':<16}{'AP50 %':>9}{'AP50:95 %':>12}",
    ]
    for name, ap in m["per_class"].items():
        lines.append(f"{name:<16}{_pct(ap['ap50']):>9}{_pct(ap['ap50_95']):>12}")
    lines += ["", "direction confusion (rows true 0..3, columns predicted 0..3):"]
    for d, row in enumerate(report.direction_confusion):
        lines.append(f"  {d}: " + " ".join(f"{int(v):6d}" for v in row))
    return "\n".join(lines)


__all__ = [
    "CATEGORY_IDS",
    "COMBINED_LABELS",
    "EvaluationReport",
    "angle_summary",
    "box_iou",
    "combined_labels",
    "detect_dataset",
    "evaluate",
    "evaluate_report",
    "format_report",
    "match_detections",
    "matches_by_score",
    "scored_results",
]
