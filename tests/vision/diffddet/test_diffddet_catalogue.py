"""A checkpoint carries its catalogue; version-1 files are the paper's parts; a class tower
resized to another catalogue keeps the rows of the parts it keeps, by name."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import torch

from sorter_gui.domain.catalogue import PAPER_PARTS, CatalogueError, check_catalogue
from sorter_gui.shipped import model_file
from sorter_gui.vision.diffddet import CheckpointError, load_detector, read_catalogue
from sorter_gui.vision.diffddet.checkpoint import read_checkpoint, save_checkpoint
from sorter_gui.vision.diffddet.config import ModelConfig
from sorter_gui.vision.diffddet.finetune import class_rows, finetune_model_config
from sorter_gui.vision.diffddet.model import DiffDDet
from sorter_gui.vision.diffddet.train import init_from

SEVEN = ("resistor", "drcode", "led", "diode", "ic", "inductance", "fuse")
STAGE_KEYS = [
    f"head.stages.{i}.class_logits.{p}" for i in range(2) for p in ("weight", "bias")
]  # the tiny config has two stages


def _saved(path: Path, cfg: ModelConfig, seed: int = 0) -> tuple[Path, DiffDDet]:
    torch.manual_seed(seed)
    model = DiffDDet(cfg)
    with torch.no_grad():  # weights no fresh network has: rows are traceable
        for p in model.parameters():
            p.add_(torch.randn_like(p) * 0.1)
    return save_checkpoint(path, model, {"description": "test"}), model


def test_the_catalogue_round_trips(tmp_path: Path, tiny_cfg: ModelConfig) -> None:
    cfg = tiny_cfg.model_copy(update={"parts": SEVEN})
    path, _ = _saved(tmp_path / "seven.pt", cfg)
    stored = read_catalogue(path)
    assert stored.parts == SEVEN and stored.directions == 4
    assert (stored.input_width, stored.input_height) == (96, 64)
    payload = read_checkpoint(path)
    assert payload["version"] == 2
    assert payload["catalogue"] == {"parts": list(SEVEN), "directions": 4, "input_size": [96, 64]}
    detector = load_detector(path, score_threshold=0.0)
    assert detector.part_names == SEVEN and detector.catalogue.names == SEVEN
    assert detector.model.cfg.num_categories == 7
    assert detector.model.head.stages[0].class_logits.out_features == 7
    frame = np.random.default_rng(0).integers(0, 255, (64, 96, 3), dtype=np.uint8)
    for det in detector.detect(frame):
        assert 0 <= det.category < 7
        name = detector.catalogue.label(det.category, det.direction)
        assert name[:-1] in SEVEN and name[-1] == str(det.direction)


def test_combined_labels_have_four_rows_per_part(tmp_path: Path, tiny_cfg: ModelConfig) -> None:
    cfg = tiny_cfg.model_copy(update={"parts": ("a", "b"), "label_mode": "combined"})
    path, _ = _saved(tmp_path / "combined.pt", cfg)
    model = load_detector(path).model
    assert model.cfg.num_classes == 8 and model.head.stages[0].class_logits.out_features == 8


def _as_version_1(src: Path, dst: Path) -> Path:
    """The file as the code before catalogues wrote it: version 1, no catalogue, no parts."""
    payload = read_checkpoint(src)
    payload["version"] = 1
    del payload["catalogue"]
    del payload["model_config"]["parts"]
    torch.save(payload, dst)
    return dst


def test_a_version_1_file_is_the_papers_three_parts(tmp_path: Path, tiny_cfg: ModelConfig) -> None:
    path, model = _saved(tmp_path / "new.pt", tiny_cfg)
    old = _as_version_1(path, tmp_path / "old.pt")
    assert read_catalogue(old).parts == PAPER_PARTS
    detector = load_detector(old)
    assert detector.part_names == PAPER_PARTS
    for k, v in model.state_dict().items():
        assert torch.equal(v, detector.model.state_dict()[k]), k
    # the shipped file of the previous release is a version-1 file
    if read_checkpoint(model_file())["version"] == 1:
        assert load_detector(model_file()).part_names == PAPER_PARTS


def test_bad_catalogue_tables_are_refused(tmp_path: Path, tiny_cfg: ModelConfig) -> None:
    path, _ = _saved(tmp_path / "m.pt", tiny_cfg.model_copy(update={"parts": ("a", "b", "c")}))
    cases = {
        "no 'catalogue' table": lambda p: p.pop("catalogue"),
        "8 direction classes": lambda p: p["catalogue"].update(directions=8),
        "input size": lambda p: p["catalogue"].update(input_size=[320, 256]),
        "listed twice": lambda p: p["catalogue"].update(parts=["a", "a", "c"]),
        "lists the parts": lambda p: p["model_config"].update(parts=["c", "b", "a"]),
    }
    for expected, spoil in cases.items():
        payload = read_checkpoint(path)
        spoil(payload)
        bad = tmp_path / "bad.pt"
        torch.save(payload, bad)
        with pytest.raises(CheckpointError, match=expected) as info:
            load_detector(bad)
        assert "bad.pt" in str(info.value)


def test_a_model_of_other_parts_than_the_config_is_refused(
    tmp_path: Path, tiny_cfg: ModelConfig
) -> None:
    path, _ = _saved(tmp_path / "m.pt", tiny_cfg.model_copy(update={"parts": SEVEN}))
    detector = load_detector(path)
    config = ("resistor", "led", "capacitor")
    with pytest.raises(CatalogueError) as info:
        check_catalogue(detector.part_names, config)
    message = str(info.value)
    assert "[resistor, drcode, led, diode, ic, inductance, fuse]" in message
    assert "[resistor, led, capacitor]" in message and "\n" not in message
    # the same parts in another order are accepted: each model index gets the config's index
    assert check_catalogue(detector.part_names, tuple(reversed(SEVEN))) == (6, 5, 4, 3, 2, 1, 0)


@pytest.mark.parametrize("label_mode", ["directional", "combined"])
def test_resizing_keeps_the_rows_of_parts_kept_by_name(
    tmp_path: Path, tiny_cfg: ModelConfig, label_mode: str
) -> None:
    old_parts = ("stabilivolt", "drcode", "inductance")
    new_parts = ("inductance", "resistor", "stabilivolt", "led")
    base = tiny_cfg.model_copy(update={"parts": old_parts, "label_mode": label_mode})
    path, old = _saved(tmp_path / "base.pt", base)
    torch.manual_seed(5)
    model = DiffDDet(base.model_copy(update={"parts": new_parts}))
    fresh = {k: v.clone() for k, v in model.state_dict().items()}
    init_from(model, path)
    state, old_state = model.state_dict(), old.state_dict()
    per = 4 if label_mode == "combined" else 1
    rows = class_rows(old_parts, new_parts, label_mode)  # type: ignore[arg-type]
    assert len(rows) == 2 * per
    prior = -math.log((1 - base.prior_prob) / base.prior_prob)
    for key in STAGE_KEYS:
        assert state[key].shape[0] == 4 * per
        for k, name in enumerate(new_parts):
            for d in range(per):
                row = state[key][k * per + d]
                if name in old_parts:  # the checkpoint's own row, exactly
                    j = old_parts.index(name)
                    assert torch.equal(row, old_state[key][j * per + d]), (key, name)
                else:  # a new part: the fresh network's row, the focal prior on the bias
                    assert torch.equal(row, fresh[key][k * per + d]), (key, name)
                    if key.endswith("bias"):
                        assert torch.allclose(row, torch.tensor(prior)), (key, name)
    # everything else is the checkpoint's
    for key, value in old_state.items():
        if "class_logits" not in key:
            assert torch.equal(state[key], value), key


def test_a_reordered_catalogue_permutes_the_rows(tmp_path: Path, tiny_cfg: ModelConfig) -> None:
    path, old = _saved(tmp_path / "base.pt", tiny_cfg)
    model = DiffDDet(tiny_cfg.model_copy(update={"parts": tuple(reversed(PAPER_PARTS))}))
    init_from(model, path)
    for key in STAGE_KEYS:
        assert torch.equal(model.state_dict()[key], old.state_dict()[key].flip(0)), key


def test_finetune_config_is_the_checkpoints_network(tmp_path: Path, tiny_cfg: ModelConfig) -> None:
    path, _ = _saved(tmp_path / "m.pt", tiny_cfg.model_copy(update={"parts": SEVEN}))
    payload = read_checkpoint(path)
    payload["meta"]["trained_proposals"] = 5  # as export writes it
    torch.save(payload, path)
    cfg = finetune_model_config(path)
    assert cfg.parts is None  # the run takes its parts from its data
    assert cfg.num_proposals == 5
    assert cfg.model_copy(update={"parts": SEVEN, "num_proposals": 12}) == tiny_cfg.model_copy(
        update={"parts": SEVEN}
    )
