"""How unsure a detector is about one photo: the measure Teach ranks unlabelled captures by, so
the engineer labels next the photos the model would most likely get wrong.

A sorting cell errs in three ways, and each has its own sign in the detector's output:

- **a part near the score threshold** (a missed part just below it, a wrong pick just above):
  every candidate whose score lies within :data:`SCORE_BAND` of the threshold in use counts
  ``1 - |score - threshold| / SCORE_BAND`` (1 at the threshold, 0 at the band's edge);
- **an uncertain angle** (a grasp across the wrong axis): a kept detection whose
  ``angle_confidence`` is below the job's ``min_angle_confidence`` counts up to
  :data:`ANGLE_WEIGHT` (the job looks again at those, so they cost time, not parts);
- **two parts on one spot** (a part in the wrong bin): two candidates of different parts
  overlapping (IoU >= :data:`SAME_SPOT_IOU`), the weaker scoring at least half the stronger,
  count the weaker's share of the stronger's score.

A photo's uncertainty is the sum: one with three borderline parts teaches more than one with
one. The candidates come from the detector in use run down to :data:`CANDIDATE_FLOOR`
(:func:`candidate_detector`), so parts just below its threshold are seen too.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from sorter_gui.vision.detection import DIRECTION_DEGREES, Detection, Detector
from sorter_gui.vision.evaluate import box_iou
from sorter_gui.vision.operating_point import DEFAULT_THRESHOLD

#: how far from the threshold a candidate's score still counts as borderline
SCORE_BAND = 0.2
#: the lowest score a candidate is looked at with
CANDIDATE_FLOOR = 0.05
#: the most one uncertain angle adds
ANGLE_WEIGHT = 0.5
#: the angle confidence below which the job looks again (the config's default)
MIN_ANGLE_CONFIDENCE = 0.5
#: two candidates this much overlapping are one spot
SAME_SPOT_IOU = 0.5


@dataclass(frozen=True)
class Uncertainty:
    """One photo's uncertainty and where it comes from."""

    score: float
    borderline: int  # candidates within the band around the threshold
    uncertain_angles: int  # kept detections below the angle confidence
    part_conflicts: int  # spots claimed by two parts
    threshold: float
    kept: int  # detections at or above the threshold

    @property
    def reason(self) -> str:
        said = []
        if self.borderline:
            said.append(f"{self.borderline} near the threshold {self.threshold:.2f}")
        if self.uncertain_angles:
            said.append(f"{self.uncertain_angles} uncertain angle(s)")
        if self.part_conflicts:
            said.append(f"{self.part_conflicts} spot(s) claimed by two parts")
        if not said:
            return f"sure: {self.kept} part(s), none borderline"
        return ", ".join(said)


def threshold_in_use(detector: Detector) -> float:
    """The score threshold ``detector`` reports parts at (its operating point or the
    config's); :data:`DEFAULT_THRESHOLD` for a detector that does not say or keeps every score
    (the classical one: 0), as the job's obstacle test takes it."""
    value = getattr(detector, "score_threshold", None)
    return float(value) if isinstance(value, int | float) and value > 0 else DEFAULT_THRESHOLD


def candidate_detector(detector: Detector, floor: float = CANDIDATE_FLOOR) -> Detector:
    """``detector`` reporting down to ``floor`` (a shallow copy sharing its network; the
    detector itself is not changed). A detector without a ``score_threshold`` is returned as
    it is: its own detections are all there is to look at."""
    threshold = getattr(detector, "score_threshold", None)
    if not isinstance(threshold, int | float) or threshold <= floor:
        return detector
    probe = copy.copy(detector)
    probe.score_threshold = floor  # type: ignore[attr-defined]
    return probe


def _has_angle(d: Detection) -> bool:
    """False for a detection whose detector gives no angle (the direction's nominal angle with
    confidence 0)."""
    return not (d.angle_confidence == 0.0 and d.angle_deg == float(DIRECTION_DEGREES[d.direction]))


def photo_uncertainty(
    candidates: Sequence[Detection],
    threshold: float,
    min_angle_confidence: float = MIN_ANGLE_CONFIDENCE,
    band: float = SCORE_BAND,
) -> Uncertainty:
    """The uncertainty of one photo from its candidates (all scores, not only the kept ones)
    and the threshold in use."""
    if band <= 0:
        raise ValueError(f"band must be > 0, got {band}")
    scores = np.array([d.score for d in candidates], dtype=np.float64)
    closeness = np.clip(1.0 - np.abs(scores - threshold) / band, 0.0, None)
    total = float(closeness.sum())
    borderline = int(np.count_nonzero(closeness > 0))

    kept = [d for d in candidates if d.score >= threshold]
    uncertain_angles = 0
    if min_angle_confidence > 0:
        for d in kept:
            if _has_angle(d) and d.angle_confidence < min_angle_confidence:
                uncertain_angles += 1
                total += ANGLE_WEIGHT * (1.0 - d.angle_confidence / min_angle_confidence)

    conflicts = 0
    if len(candidates) > 1:
        xywh = np.array(
            [[b[0], b[1], b[2] - b[0], b[3] - b[1]] for b in (d.box_xyxy for d in candidates)]
        )
        iou = box_iou(xywh, xywh)
        categories = np.array([d.category for d in candidates])
        for i, j in zip(*np.nonzero(np.triu(iou >= SAME_SPOT_IOU, k=1)), strict=True):
            if categories[i] == categories[j]:
                continue
            weak, strong = sorted((scores[i], scores[j]))
            if strong >= threshold - band and weak >= 0.5 * strong:
                conflicts += 1
                total += float(weak / strong)
    return Uncertainty(total, borderline, uncertain_angles, conflicts, threshold, len(kept))


@dataclass(frozen=True)
class Ranked:
    name: str
    uncertainty: Uncertainty


def rank(scored: Sequence[tuple[str, Uncertainty]]) -> list[Ranked]:
    """Most uncertain first; equal scores by name (so a ranking is the same every time)."""
    ordered = sorted(scored, key=lambda item: (-item[1].score, item[0]))
    return [Ranked(name, u) for name, u in ordered]


def score_image(
    detector: Detector,
    image: np.ndarray,
    min_angle_confidence: float = MIN_ANGLE_CONFIDENCE,
) -> Uncertainty:
    """Run ``detector`` (down to :data:`CANDIDATE_FLOOR`) on ``image`` and measure it."""
    probe = candidate_detector(detector)
    return photo_uncertainty(probe.detect(image), threshold_in_use(detector), min_angle_confidence)
