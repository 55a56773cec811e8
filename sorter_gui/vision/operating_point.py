"""The model's operating point: the score threshold it reports parts at, chosen on a validation
split, and the figures a threshold gives (recall, precision, images with every part found,
images with no false detection).

The matches come from :func:`sorter_gui.vision.evaluate.match_detections` (one-to-one, greedy by
descending score, IoU >= 0.5, same category). Because that matching is greedy by score, the
detections at or above any threshold are matched exactly as they are in the whole list, so one
matching gives the figures at every threshold.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

#: the threshold of a model that records no operating point (the product's old fixed one)
DEFAULT_THRESHOLD = 0.5
#: the precision training aims for when it chooses the threshold
TARGET_PRECISION = 0.98
#: a validation split with fewer labelled parts than this chooses no operating point: a
#: threshold fitted to a handful of parts says nothing about the next table
MIN_VALIDATION_PARTS = 10


class OperatingPointError(ValueError):
    """A recorded operating point that is not usable; the message names what is wrong."""


@dataclass(frozen=True)
class OperatingPoint:
    """A score threshold and what it gave on the split that chose it."""

    threshold: float
    precision: float
    recall: float
    #: how it was chosen: "precision >= 0.98" (the highest recall there) or "best F1"
    rule: str
    #: the data that chose it, e.g. "validation: data/val (61 images, 321 parts)"
    split: str
    target_precision: float | None = TARGET_PRECISION

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, raw: object, source: str) -> OperatingPoint:
        """The recorded ``operating_point`` table; every figure a finite number in [0, 1]."""
        if not isinstance(raw, Mapping):
            raise OperatingPointError(f"{source}: operating_point is not a table")
        values: dict[str, float] = {}
        for key in ("threshold", "precision", "recall"):
            value = raw.get(key)
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise OperatingPointError(
                    f"{source}: operating_point.{key} = {value!r}; expected a number in [0, 1]"
                )
            if not math.isfinite(value) or not 0.0 <= value <= 1.0:
                raise OperatingPointError(
                    f"{source}: operating_point.{key} = {value!r}; expected a number in [0, 1]"
                )
            values[key] = float(value)
        target = raw.get("target_precision")
        if target is not None and (
            isinstance(target, bool)
            or not isinstance(target, int | float)
            or not 0.0 <= target <= 1.0
        ):
            raise OperatingPointError(
                f"{source}: operating_point.target_precision = {target!r}; expected a number "
                "in [0, 1] or none"
            )
        return cls(
            values["threshold"],
            values["precision"],
            values["recall"],
            str(raw.get("rule", "")),
            str(raw.get("split", "")),
            None if target is None else float(target),
        )

    def describe(self) -> str:
        return (
            f"score threshold {self.threshold:.3f} (precision {100 * self.precision:.1f} %, "
            f"recall {100 * self.recall:.1f} % on {self.split or 'an unnamed split'}; "
            f"{self.rule})"
        )


@dataclass(frozen=True)
class ScoredMatches:
    """Every detection's score and whether it matched a part, and per image the score each
    labelled part was found at (-inf: never) and the highest score of a false detection."""

    scores: np.ndarray  # (N,) detection scores
    true_positive: np.ndarray  # (N,) bool
    ground_truth: int
    #: per image: the scores its labelled parts were matched at (-inf where unmatched)
    found_at: tuple[np.ndarray, ...]
    #: per image: the highest score of a detection that matched no part (-inf: none)
    worst_false: np.ndarray

    @property
    def images(self) -> int:
        return len(self.found_at)

    @classmethod
    def join(cls, parts: Sequence[ScoredMatches]) -> ScoredMatches:
        """Several splits' matches as one (their images side by side)."""
        return cls(
            np.concatenate([p.scores for p in parts]) if parts else np.zeros(0),
            np.concatenate([p.true_positive for p in parts]) if parts else np.zeros(0, bool),
            sum(p.ground_truth for p in parts),
            tuple(f for p in parts for f in p.found_at),
            np.concatenate([p.worst_false for p in parts]) if parts else np.zeros(0),
        )


@dataclass(frozen=True)
class PointFigures:
    """What one threshold gives on a dataset (fractions in [0, 1])."""

    threshold: float
    recall: float
    precision: float
    images_all_found: float
    images_no_false: float
    images: int
    found: int
    ground_truth: int
    detections: int

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def scored_matches(
    image_ids: Sequence[int],
    scores: np.ndarray,
    hit: np.ndarray,
    result_images: Sequence[int],
    truth_images: Sequence[int],
    truth_found_at: np.ndarray,
) -> ScoredMatches:
    """The matches of one dataset: each result's score, whether it matched a part and its
    image; each labelled part's image and the score it was found at (-inf: never)."""
    slot = {image_id: i for i, image_id in enumerate(image_ids)}
    found: list[list[float]] = [[] for _ in image_ids]
    for image_id, score in zip(truth_images, truth_found_at, strict=True):
        found[slot[image_id]].append(float(score))
    worst_false = np.full(len(image_ids), -np.inf)
    for image_id, score, matched in zip(result_images, scores, hit, strict=True):
        if not matched:
            worst_false[slot[image_id]] = max(worst_false[slot[image_id]], float(score))
    return ScoredMatches(
        np.asarray(scores, dtype=np.float64),
        np.asarray(hit, dtype=bool),
        len(truth_images),
        tuple(np.asarray(f, dtype=np.float64) for f in found),
        worst_false,
    )


def figures_at(matches: ScoredMatches, threshold: float) -> PointFigures:
    """Recall, precision and the per-image shares with detections scoring >= ``threshold``."""
    kept = matches.scores >= threshold
    tp = int(np.count_nonzero(matches.true_positive & kept))
    n = int(np.count_nonzero(kept))
    images = matches.images
    all_found = sum(bool(np.all(f >= threshold)) for f in matches.found_at)
    no_false = int(np.count_nonzero(matches.worst_false < threshold))
    return PointFigures(
        threshold=float(threshold),
        recall=tp / matches.ground_truth if matches.ground_truth else 1.0,
        precision=tp / n if n else 1.0,
        images_all_found=all_found / images if images else 1.0,
        images_no_false=no_false / images if images else 1.0,
        images=images,
        found=tp,
        ground_truth=matches.ground_truth,
        detections=n,
    )


def too_few_parts(matches: ScoredMatches, minimum: int = MIN_VALIDATION_PARTS) -> str | None:
    """Why ``matches`` may not choose an operating point, in words; None when they may."""
    if matches.ground_truth >= minimum:
        return None
    return (
        f"no operating point recorded: the validation split has {matches.ground_truth} "
        f"labelled part(s), fewer than {minimum}; the detector runs at the configuration's "
        f"score threshold (else the default {DEFAULT_THRESHOLD:g})"
    )


def choose_operating_point(
    matches: ScoredMatches,
    split: str,
    target_precision: float | None = TARGET_PRECISION,
    default: float = DEFAULT_THRESHOLD,
) -> OperatingPoint:
    """The threshold of the highest recall whose precision is at least ``target_precision``;
    where no threshold reaches it (or ``target_precision`` is None), the one of the best F1.
    Only the detections' own scores are candidates. Without detections: ``default``."""
    if matches.scores.size == 0 or matches.ground_truth == 0:
        figures = figures_at(matches, default)
        return OperatingPoint(
            default,
            figures.precision,
            figures.recall,
            "no detections to choose on",
            split,
            target_precision,
        )
    order = np.argsort(-matches.scores, kind="stable")
    scores = matches.scores[order]
    tp = np.cumsum(matches.true_positive[order])
    # the figures at each distinct score: everything down to its last occurrence is kept
    last = np.r_[np.nonzero(np.diff(scores))[0], scores.size - 1]
    precision = tp[last] / (last + 1)
    recall = tp[last] / matches.ground_truth
    reaching = np.nonzero(precision >= target_precision)[0] if target_precision is not None else []
    if len(reaching):
        best = int(reaching[np.argmax(recall[reaching])])
        rule = f"precision >= {target_precision:g}, highest recall"
    else:
        total = precision + recall
        f1 = np.divide(2 * precision * recall, total, out=np.zeros_like(total), where=total > 0)
        best = int(np.argmax(f1))
        rule = "best F1" + (
            f" (no threshold reaches precision {target_precision:g})"
            if target_precision is not None
            else ""
        )
    return OperatingPoint(
        float(scores[last[best]]),
        float(precision[best]),
        float(recall[best]),
        rule,
        split,
        target_precision,
    )
