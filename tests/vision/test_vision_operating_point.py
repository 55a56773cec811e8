"""The operating point: chosen from the matches by score, and the figures a threshold gives."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from sorter_gui.vision.dataset import CocoDataset
from sorter_gui.vision.evaluate import evaluate_report, format_report, scored_results
from sorter_gui.vision.operating_point import (
    MIN_VALIDATION_PARTS,
    OperatingPoint,
    OperatingPointError,
    ScoredMatches,
    choose_operating_point,
    figures_at,
    too_few_parts,
)

BOXES = ((10, 10, 40, 30), (60, 10, 90, 30), (10, 50, 40, 70))


def two_images(tmp_path: Path) -> CocoDataset:
    """Image 1: three parts of category 0; image 2: one part of category 1 (no directions)."""
    dataset = CocoDataset(root=tmp_path, categories=("bolt", "nut"))
    dataset.add_image(
        "a.png",
        100,
        80,
        [{"category": 0, "bbox": (x0, y0, x1 - x0, y1 - y0)} for x0, y0, x1, y1 in BOXES],
    )
    dataset.add_image("b.png", 100, 80, [{"category": 1, "bbox": (20.0, 20.0, 30.0, 20.0)}])
    return dataset


def result(image_id: int, category: int, box: tuple[float, ...], score: float) -> dict:
    x0, y0, x1, y1 = box
    return {
        "image_id": image_id,
        "category_id": category + 1,
        "bbox": [x0, y0, x1 - x0, y1 - y0],
        "score": score,
        "direction": 0,
    }


def predictions() -> list[dict]:
    return [
        result(1, 0, BOXES[0], 0.9),
        result(1, 0, BOXES[1], 0.6),
        result(1, 0, BOXES[2], 0.3),  # found only below 0.5
        result(1, 0, (70, 50, 95, 75), 0.4),  # a false detection
        result(2, 1, (20, 20, 50, 40), 0.8),
        result(2, 0, (20, 20, 50, 40), 0.7),  # the right box, the wrong part: false
    ]


def test_figures_at_a_threshold(tmp_path: Path) -> None:
    dataset = two_images(tmp_path)
    _, matches = scored_results(dataset, predictions())
    high = figures_at(matches, 0.5)
    assert (high.found, high.ground_truth, high.detections) == (3, 4, 4)
    assert high.recall == pytest.approx(0.75) and high.precision == pytest.approx(0.75)
    # image 1 misses a part at 0.5 (its false one, at 0.4, is cut); image 2 has its nut but
    # also a false bolt at 0.7
    assert high.images_all_found == 0.5 and high.images_no_false == 0.5
    low = figures_at(matches, 0.3)
    assert low.recall == 1.0 and low.precision == pytest.approx(4 / 6)
    assert low.images_all_found == 1.0 and low.images_no_false == 0.0
    top = figures_at(matches, 0.85)
    assert top.images_no_false == 1.0 and top.precision == 1.0 and top.recall == 0.25


def test_the_report_gives_the_figures_at_the_models_threshold(tmp_path: Path) -> None:
    dataset = two_images(tmp_path)
    report = evaluate_report(dataset, predictions(), score_threshold=0.5)
    point = report.metrics["operating_point"]
    assert point["recall"] == pytest.approx(0.75) and point["threshold"] == 0.5
    # the parts have no direction label, and they are counted as matched all the same
    assert report.matched == 4
    text = format_report(report)
    assert "at the score threshold 0.500: recall   75.0 %" in text
    assert "every part found   50.0 %" in text
    assert "operating_point" not in evaluate_report(dataset, predictions()).metrics


def test_choosing_for_a_precision_and_falling_back_to_the_best_f1(tmp_path: Path) -> None:
    dataset = two_images(tmp_path)
    _, matches = scored_results(dataset, predictions())
    # precision >= 0.98: only above the false bolt at 0.7, the highest recall there is 0.5
    point = choose_operating_point(matches, "validation: test data", 0.98)
    assert point.threshold == 0.8 and point.precision == 1.0 and point.recall == 0.5
    assert point.rule.startswith("precision >= 0.98") and point.split == "validation: test data"
    # precision >= 0.7 reaches recall 0.75 at 0.6
    loose = choose_operating_point(matches, "v", 0.7)
    assert loose.threshold == 0.6 and loose.recall == 0.75
    # no threshold reaches 1.01 (impossible): best F1
    f1 = choose_operating_point(matches, "v", None)
    assert f1.rule == "best F1"
    best = max(
        (figures_at(matches, t) for t in matches.scores),
        key=lambda f: 2 * f.precision * f.recall / (f.precision + f.recall),
    )
    assert f1.threshold == best.threshold


def test_without_detections_the_default_threshold(tmp_path: Path) -> None:
    dataset = two_images(tmp_path)
    _, matches = scored_results(dataset, [])
    point = choose_operating_point(matches, "v")
    assert point.threshold == 0.5 and point.recall == 0.0
    assert figures_at(matches, 0.5).images_all_found == 0.0


def test_fewer_validation_parts_than_the_minimum_choose_nothing() -> None:
    def parts(n: int) -> ScoredMatches:
        found = (np.full(n, 0.9),)
        return ScoredMatches(np.full(n, 0.9), np.ones(n, bool), n, found, np.full(1, -np.inf))

    assert too_few_parts(parts(MIN_VALIDATION_PARTS)) is None
    why = too_few_parts(parts(MIN_VALIDATION_PARTS - 1))
    assert why is not None and f"{MIN_VALIDATION_PARTS - 1} labelled part(s)" in why
    assert "score threshold (else the default 0.5)" in why


def test_a_recorded_operating_point_round_trips_and_bad_values_are_refused() -> None:
    point = OperatingPoint(0.42, 0.981, 0.9, "precision >= 0.98, highest recall", "validation: v")
    assert OperatingPoint.from_dict(point.to_dict(), "m.pt") == point
    assert "0.420" in point.describe() and "validation: v" in point.describe()
    for key, value in (("threshold", math.nan), ("recall", 1.5), ("precision", "high")):
        with pytest.raises(OperatingPointError, match=rf"m\.pt: operating_point\.{key}"):
            OperatingPoint.from_dict({**point.to_dict(), key: value}, "m.pt")
    with pytest.raises(OperatingPointError, match="not a table"):
        OperatingPoint.from_dict([0.5], "m.pt")


def test_matches_by_score_agree_with_a_cut_made_before_matching(tmp_path: Path) -> None:
    """Greedy matching by score: the figures at a threshold are those of the cut list."""
    dataset = two_images(tmp_path)
    rng = np.random.default_rng(3)
    preds = predictions()
    for p in preds:
        p["score"] = float(rng.uniform(0.05, 1.0))
    _, matches = scored_results(dataset, preds)
    for t in (0.1, 0.35, 0.5, 0.8):
        cut = [p for p in preds if p["score"] >= t]
        _, direct = scored_results(dataset, cut)
        assert figures_at(matches, t) == figures_at(direct, t)
