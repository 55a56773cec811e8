from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from sorter_gui.shipped import model_file
from sorter_gui.vision.detection import Detection, Detector
from sorter_gui.vision.diffddet import CheckpointError, load_detector
from sorter_gui.vision.diffddet.checkpoint import read_checkpoint, save_checkpoint
from sorter_gui.vision.diffddet.config import ModelConfig
from sorter_gui.vision.diffddet.model import DiffDDet


@pytest.fixture
def saved(tmp_path: Path, tiny_cfg: ModelConfig) -> tuple[Path, DiffDDet]:
    torch.manual_seed(0)
    model = DiffDDet(tiny_cfg)
    path = save_checkpoint(tmp_path / "model.pt", model, {"description": "test"})
    return path, model


def test_round_trip_gives_the_same_weights_and_detections(saved) -> None:
    path, model = saved
    detector = load_detector(path, score_threshold=0.0)
    assert isinstance(detector, Detector)
    for k, v in model.state_dict().items():
        assert torch.equal(v, detector.model.state_dict()[k]), k
    frame = np.random.default_rng(0).integers(0, 255, (64, 96, 3), dtype=np.uint8)
    first = detector.detect(frame)
    assert first == detector.detect(frame)  # seeded: the same frame, the same answer
    assert all(isinstance(d, Detection) for d in first)


def test_any_frame_size_is_scaled_back(saved) -> None:
    path, _ = saved
    detector = load_detector(path, score_threshold=0.0, steps=2)
    frame = np.random.default_rng(1).integers(0, 255, (512, 640, 3), dtype=np.uint8)
    dets = detector.detect(frame)
    assert dets
    for d in dets:
        x0, y0, x1, y1 = d.box_xyxy
        assert 0 <= x0 <= x1 <= 640 and 0 <= y0 <= y1 <= 512
        assert 0 <= d.category < 3 and 0 <= d.direction < 4
        # no angle head: the class angle, with no confidence in it
        assert d.angle_deg == 45.0 * d.direction and d.angle_confidence == 0.0
    assert max(d.box_xyxy[2] for d in dets) > 96  # in frame pixels, not network pixels


def test_bad_frames_are_clear_errors(saved) -> None:
    detector = load_detector(saved[0])
    with pytest.raises(ValueError, match=r"\(H, W, 3\)"):
        detector.detect(np.zeros((10, 10), np.uint8))
    with pytest.raises(ValueError, match="uint8"):
        detector.detect(np.zeros((10, 10, 3), np.float32))


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(CheckpointError, match="not found"):
        load_detector(tmp_path / "nope.pt")


def test_corrupt_file(tmp_path: Path, saved) -> None:
    bad = tmp_path / "corrupt.pt"
    bad.write_bytes(saved[0].read_bytes()[:1000])
    with pytest.raises(CheckpointError, match=r"corrupt\.pt.*expected a DiffDDet checkpoint"):
        load_detector(bad)
    garbage = tmp_path / "garbage.pt"
    garbage.write_text("hello")
    with pytest.raises(CheckpointError, match=r"garbage\.pt"):
        load_detector(garbage)


def test_foreign_checkpoint(tmp_path: Path) -> None:
    foreign = tmp_path / "resnet.pt"
    torch.save({"conv1.weight": torch.zeros(2, 2)}, foreign)
    with pytest.raises(CheckpointError, match=r"resnet\.pt: not a DiffDDet checkpoint"):
        load_detector(foreign)


def test_unsafe_pickle_is_refused(tmp_path: Path) -> None:
    evil = tmp_path / "evil.pt"
    torch.save({"format": "sorter_gui.diffddet", "obj": Path("x")}, evil)
    with pytest.raises(CheckpointError, match="safe") as info:
        load_detector(evil)
    assert "weights_only=False" not in str(info.value)  # never advise running the file's code


def test_mismatched_weights(tmp_path: Path, saved) -> None:
    payload = read_checkpoint(saved[0])
    payload["model_config"]["hidden_dim"] = 64  # the weights are for 32
    mismatched = tmp_path / "mismatched.pt"
    torch.save(payload, mismatched)
    with pytest.raises(CheckpointError, match="wrong shapes"):
        load_detector(mismatched)
    payload = read_checkpoint(saved[0])
    del payload["model"]["head.stages.0.bbox_deltas.bias"]
    torch.save(payload, mismatched)
    with pytest.raises(CheckpointError, match="missing 1"):
        load_detector(mismatched)


def test_invalid_config_and_version(tmp_path: Path, saved) -> None:
    payload = read_checkpoint(saved[0])
    payload["model_config"]["num_stages"] = 0
    path = tmp_path / "badcfg.pt"
    torch.save(payload, path)
    with pytest.raises(CheckpointError, match="num_stages"):
        load_detector(path)
    payload = read_checkpoint(saved[0])
    payload["version"] = 99
    torch.save(payload, path)
    with pytest.raises(CheckpointError, match="version 99"):
        load_detector(path)


def test_bad_arguments(saved) -> None:
    with pytest.raises(ValueError, match="steps"):
        load_detector(saved[0], steps=0)
    with pytest.raises(ValueError, match="torch device"):
        load_detector(saved[0], device="toaster")


def test_export_keeps_weights_and_sets_inference_proposals(tmp_path: Path, saved) -> None:
    from sorter_gui.vision.diffddet.export import main as export_main

    path, model = saved
    dst = tmp_path / "shipped.pt"
    assert export_main([str(path), str(dst), "--proposals", "30", "--description", "x"]) == 0
    detector = load_detector(dst, score_threshold=0.0)
    assert detector.model.cfg.num_proposals == 30
    assert read_checkpoint(dst)["meta"]["trained_proposals"] == model.cfg.num_proposals
    for k, v in model.state_dict().items():
        assert torch.equal(v, detector.model.state_dict()[k]), k
    frame = np.zeros((64, 96, 3), np.uint8)
    assert len(detector.detect(frame)) <= 30
    assert export_main([str(tmp_path / "missing.pt"), str(dst)]) == 2


def test_export_sets_the_inference_input_and_a_fine_tune_trains_at_the_trained_one(
    tmp_path: Path, saved
) -> None:
    from sorter_gui.vision.diffddet.export import main as export_main
    from sorter_gui.vision.diffddet.finetune import finetune_model_config

    path, model = saved
    trained = [model.cfg.input_width, model.cfg.input_height]
    dst = tmp_path / "larger.pt"
    assert export_main([str(path), str(dst), "--input", "128x80"]) == 0
    detector = load_detector(dst, score_threshold=0.0)
    assert (detector.model.cfg.input_width, detector.model.cfg.input_height) == (128, 80)
    assert read_checkpoint(dst)["meta"]["trained_input"] == trained
    assert read_checkpoint(dst)["catalogue"]["input_size"] == [128, 80]
    detector.detect(np.zeros((64, 96, 3), np.uint8))  # runs at the new size
    cfg = finetune_model_config(dst)
    assert [cfg.input_width, cfg.input_height] == trained
    # exported again, the file still says what it was trained at and from
    again = tmp_path / "again.pt"
    assert export_main([str(dst), str(again), "--proposals", "7", "--input", "96x64"]) == 0
    meta = read_checkpoint(again)["meta"]
    assert meta["trained_input"] == trained and meta["exported_from"] == str(path)
    assert meta["trained_proposals"] == model.cfg.num_proposals
    # RoIAlign's sampling is an inference setting too: a fine-tune trains as it was trained
    centre = tmp_path / "centre.pt"
    assert export_main([str(path), str(centre), "--sampling-ratio", "1"]) == 0
    detector = load_detector(centre, score_threshold=0.0)
    assert detector.model.head.pooler.sampling_ratio == 1
    assert read_checkpoint(centre)["meta"]["trained_sampling_ratio"] == 2
    assert finetune_model_config(centre).pooler_sampling_ratio == 2
    assert export_main([str(path), str(centre), "--sampling-ratio", "0"]) == 2
    for bad in ("128", "128x", "axb", "16x80", "128x99999"):
        with pytest.raises(SystemExit):
            export_main([str(path), str(dst), "--input", bad])


def test_the_shipped_model_loads_and_detects() -> None:
    shipped = model_file()
    assert shipped.stat().st_size < 30 * 1024 * 1024
    detector = load_detector(shipped)
    assert detector.model.cfg.has_direction_head
    frame = np.full((512, 640, 3), 60, np.uint8)  # an empty dark table
    assert detector.detect(frame) == []  # no part at the product's threshold


def test_the_shipped_model_finds_most_parts_with_their_direction() -> None:
    """At the product's threshold, on rendered tables it was not trained on: a floor well
    under the benchmarked recall, so that only a broken or swapped model fails it."""
    from torchvision.ops import box_iou

    from sorter_gui.sim.synth import synth_sample

    shipped = model_file()
    detector = load_detector(shipped, score_threshold=0.5)
    found = total = 0
    for seed in (910_001, 910_002, 910_003, 910_004):
        image, labels = synth_sample(seed, 640, 512)
        dets = detector.detect(image)
        total += len(labels)
        if not dets:
            continue
        truth = torch.tensor([[x, y, x + w, y + h] for x, y, w, h in (p.bbox_xywh for p in labels)])
        iou = box_iou(truth, torch.tensor([d.box_xyxy for d in dets]))
        for i, part in enumerate(labels):
            found += any(
                iou[i, j] >= 0.5 and d.category == part.category and d.direction == part.direction
                for j, d in enumerate(dets)
            )
    assert found >= 0.7 * total, f"found {found} of {total} parts"
