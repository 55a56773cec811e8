"""What a model knows: the parts its checkpoint records, its recorded validation."""

from __future__ import annotations

import pytest
import torch

from sorter_gui import shipped
from sorter_gui.domain.catalogue import PAPER_PARTS
from sorter_gui.domain.part_rules import PartRule
from sorter_gui.teach.models import detector_parts, model_parts, recorded_validation
from sorter_gui.vision.classic import ClassicDetector
from sorter_gui.vision.diffddet import CheckpointError, load_detector
from sorter_gui.vision.diffddet.checkpoint import save_checkpoint
from sorter_gui.vision.diffddet.config import ModelConfig
from sorter_gui.vision.diffddet.model import DiffDDet


def test_the_parts_a_checkpoint_records(tmp_path):
    # the shipped model predates recorded catalogues: the paper's parts
    assert model_parts(shipped.model_file()) == PAPER_PARTS
    assert 0.5 < recorded_validation(shipped.model_file()) < 1.0
    torch.manual_seed(0)
    cfg = ModelConfig(input_width=64, input_height=64, parts=("led", "resistor"))
    path = save_checkpoint(tmp_path / "m.pt", DiffDDet(cfg), {})
    assert model_parts(path) == ("led", "resistor")
    assert recorded_validation(path) is None
    assert tuple(detector_parts(load_detector(path))) == ("led", "resistor")
    (tmp_path / "junk.pt").write_bytes(b"junk")
    with pytest.raises(CheckpointError):
        model_parts(tmp_path / "junk.pt")


def test_a_detectors_parts_are_its_own():
    assert tuple(detector_parts(ClassicDetector())) == PAPER_PARTS
    rules = [PartRule("resistor", min_width_px=10.0), PartRule("led")]
    assert tuple(detector_parts(ClassicDetector(rules=rules))) == ("resistor", "led")
