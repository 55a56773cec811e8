"""The score below which the job takes a detection for an obstacle: the config's where set,
else the detector's own threshold (a model's operating point), else 0.5."""

from __future__ import annotations

from sorter_gui.cell.backends import operating_score
from sorter_gui.config import AppConfig, DetectorConfig
from sorter_gui.vision.classic import ClassicDetector


def test_the_obstacle_score_follows_the_detector_unless_the_config_sets_one():
    unset = AppConfig()
    assert unset.detector.score_threshold is None
    assert operating_score(unset, ClassicDetector(score_threshold=0.66)) == 0.66
    assert operating_score(unset, ClassicDetector()) == 0.5  # keeps every score: 0.5
    assert operating_score(unset, None) == 0.5
    set_ = AppConfig(detector=DetectorConfig(score_threshold=0.3))
    assert operating_score(set_, ClassicDetector(score_threshold=0.66)) == 0.3
