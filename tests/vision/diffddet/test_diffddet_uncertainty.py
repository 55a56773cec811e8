"""Teach's uncertainty on a DiffDDet detector: its candidates reach below its threshold, the
detector itself keeps its threshold."""

from __future__ import annotations

import numpy as np
import torch

from sorter_gui.vision.diffddet.config import ModelConfig
from sorter_gui.vision.diffddet.detector import DiffDDetDetector
from sorter_gui.vision.diffddet.model import DiffDDet
from sorter_gui.vision.uncertainty import (
    CANDIDATE_FLOOR,
    candidate_detector,
    photo_uncertainty,
    score_image,
)


def test_candidates_of_a_diffddet_detector(tiny_cfg: ModelConfig) -> None:
    torch.manual_seed(0)
    detector = DiffDDetDetector(DiffDDet(tiny_cfg), score_threshold=0.5)
    image = np.random.default_rng(0).integers(0, 255, (64, 96, 3), dtype=np.uint8)
    probe = candidate_detector(detector, floor=0.0)
    candidates = probe.detect(image)
    assert detector.score_threshold == 0.5 and probe.model is detector.model
    # an untrained model: every candidate scores low, none is kept at 0.5
    assert candidates and detector.detect(image) == []
    median = float(np.median([d.score for d in candidates]))
    detector.score_threshold = median
    kept = detector.detect(image)
    assert 0 < len(kept) < len(candidates)
    assert kept == [d for d in candidates if d.score >= median]
    # a threshold already below the floor: its own detections are the candidates
    assert median < CANDIDATE_FLOOR and candidate_detector(detector) is detector
    assert score_image(detector, image) == photo_uncertainty(kept, median)
