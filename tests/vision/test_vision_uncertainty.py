"""A photo's uncertainty (what Teach proposes to label next): borderline scores, uncertain
angles and spots claimed by two parts rank a photo above one the model is sure of."""

from __future__ import annotations

import numpy as np
import pytest

from sorter_gui.sim import synth
from sorter_gui.vision.classic import ClassicDetector
from sorter_gui.vision.detection import Detection, Detector
from sorter_gui.vision.operating_point import DEFAULT_THRESHOLD
from sorter_gui.vision.uncertainty import (
    ANGLE_WEIGHT,
    SCORE_BAND,
    candidate_detector,
    photo_uncertainty,
    rank,
    score_image,
    threshold_in_use,
)


def det(
    x: float,
    score: float,
    category: int = 0,
    angle: float | None = 10.0,
    confidence: float = 0.9,
) -> Detection:
    if angle is None:  # a detector without angles
        return Detection((x, 10.0, x + 40.0, 30.0), category, 0, score)
    return Detection((x, 10.0, x + 40.0, 30.0), category, 0, score, angle, confidence)


def test_a_photo_with_borderline_parts_ranks_above_one_the_model_is_sure_of() -> None:
    sure = [det(0, 0.97), det(100, 0.95), det(200, 0.93), det(300, 0.06)]
    borderline = [det(0, 0.96), det(100, 0.54), det(200, 0.45)]
    ranking = rank(
        [("sure", photo_uncertainty(sure, 0.5)), ("borderline", photo_uncertainty(borderline, 0.5))]
    )
    assert [r.name for r in ranking] == ["borderline", "sure"]
    top = ranking[0].uncertainty
    assert top.borderline == 2 and top.kept == 2
    assert top.score == pytest.approx((1 - 0.04 / SCORE_BAND) + (1 - 0.05 / SCORE_BAND))
    assert "2 near the threshold 0.50" in top.reason
    assert ranking[1].uncertainty.score == 0.0
    assert ranking[1].uncertainty.reason == "sure: 3 part(s), none borderline"


def test_closeness_to_the_threshold_counts_most_at_the_threshold() -> None:
    at = photo_uncertainty([det(0, 0.6)], 0.6).score
    half = photo_uncertainty([det(0, 0.6 + SCORE_BAND / 2)], 0.6).score
    edge = photo_uncertainty([det(0, 0.6 - SCORE_BAND)], 0.6).score
    assert at == pytest.approx(1.0) and half == pytest.approx(0.5) and edge == 0.0
    # more borderline parts, more to learn from the photo
    assert photo_uncertainty([det(0, 0.55), det(100, 0.62)], 0.6).score > at
    with pytest.raises(ValueError, match="band must be > 0"):
        photo_uncertainty([], 0.5, band=0.0)


def test_an_uncertain_angle_of_a_kept_part_counts_unless_the_detector_gives_no_angle() -> None:
    unsure = photo_uncertainty([det(0, 0.99, confidence=0.1)], 0.5, min_angle_confidence=0.5)
    assert unsure.uncertain_angles == 1
    assert unsure.score == pytest.approx(ANGLE_WEIGHT * (1 - 0.1 / 0.5))
    assert "1 uncertain angle(s)" in unsure.reason
    # below the threshold its angle does not matter; no angle at all is not an unsure one
    assert photo_uncertainty([det(0, 0.1, confidence=0.0)], 0.5).uncertain_angles == 0
    assert photo_uncertainty([det(0, 0.99, angle=None)], 0.5).uncertain_angles == 0
    assert photo_uncertainty([det(0, 0.99, confidence=0.1)], 0.5, 0.0).uncertain_angles == 0


def test_two_parts_claiming_one_spot_count_the_same_part_twice_does_not() -> None:
    two_parts = photo_uncertainty([det(0, 0.9, category=0), det(2, 0.8, category=1)], 0.5)
    assert two_parts.part_conflicts == 1
    assert two_parts.score == pytest.approx(0.8 / 0.9)
    assert "1 spot(s) claimed by two parts" in two_parts.reason
    twice = photo_uncertainty([det(0, 0.9, category=0), det(2, 0.8, category=0)], 0.5)
    assert twice.part_conflicts == 0 and twice.score == 0.0
    # a faint second guess (under half the first's score) is no real doubt
    faint = photo_uncertainty([det(0, 0.9, category=0), det(2, 0.3, category=1)], 0.5)
    assert faint.part_conflicts == 0


def test_ties_rank_by_name() -> None:
    same = photo_uncertainty([det(0, 0.5)], 0.5)
    assert [r.name for r in rank([("b", same), ("a", same)])] == ["a", "b"]


def test_candidates_reach_below_the_threshold_without_changing_the_detector() -> None:
    image, _ = synth.synth_sample(3, 640, 512, parts=6, touching=0.0, max_overlap=0.0)
    everything = ClassicDetector().detect(image)
    cut = sorted(d.score for d in everything)[len(everything) // 2]
    detector = ClassicDetector(score_threshold=cut)
    probe = candidate_detector(detector)
    assert probe is not detector and detector.score_threshold == cut
    candidates = probe.detect(image)
    kept = detector.detect(image)
    assert len(candidates) > len(kept) and set(kept) <= set(candidates)
    measured = score_image(detector, image)
    assert measured == photo_uncertainty(candidates, cut)
    assert measured.kept == len(kept) and measured.threshold == threshold_in_use(detector) == cut
    # the classical detector keeps every score: 0.5 is where it is half sure
    assert threshold_in_use(ClassicDetector()) == DEFAULT_THRESHOLD


class NoThreshold(Detector):
    def detect(self, image: np.ndarray) -> list[Detection]:
        return [det(0, 0.5)]


def test_a_detector_without_a_threshold_is_measured_on_its_own_detections() -> None:
    detector = NoThreshold()
    assert candidate_detector(detector) is detector
    assert threshold_in_use(detector) == DEFAULT_THRESHOLD
    assert score_image(detector, np.zeros((8, 8, 3), np.uint8)).borderline == 1
