"""The exported network on ONNX Runtime: the same detections as eager PyTorch, used only when
its export is there and current, and the shipped model's export agrees on a real frame."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
from helpers import bar_image

from sorter_gui import shipped
from sorter_gui.vision.angle_refiner import AngleRefiner, RefinerConfig
from sorter_gui.vision.angle_refiner_train import save_refiner
from sorter_gui.vision.detection import Detection
from sorter_gui.vision.diffddet import load_detector
from sorter_gui.vision.diffddet.checkpoint import save_checkpoint
from sorter_gui.vision.diffddet.config import ModelConfig
from sorter_gui.vision.diffddet.export import export_checkpoint
from sorter_gui.vision.diffddet.model import DiffDDet
from sorter_gui.vision.diffddet.onnx_export import sidecar_path
from sorter_gui.vision.diffddet.train_cli import main as train_main

pytest.importorskip("onnxruntime", reason="the fast extra (onnxruntime) is not installed")
pytest.importorskip("onnx", reason="the export extra (onnx) is not installed")


def assert_same(eager: list[Detection], fast: list[Detection]) -> None:
    """Every detection has its twin: same category and direction, box within 1 px."""
    assert len(eager) == len(fast)
    left = list(fast)
    for d in eager:
        twins = [
            f
            for f in left
            if f.category == d.category
            and f.direction == d.direction
            and max(abs(a - b) for a, b in zip(d.box_xyxy, f.box_xyxy, strict=True)) <= 1.0
        ]
        assert twins, f"no exported-path twin for {d}"
        best = min(twins, key=lambda f: abs(f.score - d.score))
        assert best.score == pytest.approx(d.score, abs=1e-3)
        assert best.angle_deg == pytest.approx(d.angle_deg, abs=0.5)
        left.remove(best)


@pytest.fixture
def tiny_model(tmp_path: Path, tiny_cfg: ModelConfig) -> Path:
    torch.manual_seed(0)
    cfg = tiny_cfg.model_copy(update={"angle_head": True})
    refiner = AngleRefiner(RefinerConfig(widths=(8, 8, 8, 8), hidden=8))
    refiner_file = save_refiner(tmp_path / "refiner.pt", refiner, {"summary": {"val": None}})
    trained = save_checkpoint(tmp_path / "best.pt", DiffDDet(cfg), {})
    return export_checkpoint(trained, tmp_path / "ship.pt", refiner=refiner_file)


def frames() -> list[np.ndarray]:
    a, _ = bar_image(96, 64, [(0, 0, 30, 30), (1, 2, 66, 34)])
    b, _ = bar_image(160, 90, [(2, 1, 50, 40), (0, 3, 110, 50), (1, 0, 80, 70)])
    c = np.random.default_rng(1).integers(0, 255, (120, 150, 3), dtype=np.uint8)
    return [a, b, c]


def test_export_cli_writes_the_graphs_and_the_exported_path_agrees(
    tiny_model: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert load_detector(tiny_model).runtime == "torch"  # nothing exported yet
    assert train_main(["export", "--format", "onnx", str(tiny_model)]) == 0
    assert "wrote" in capsys.readouterr().out
    sidecar = json.loads(sidecar_path(tiny_model).read_text(encoding="utf-8"))
    assert set(sidecar["files"]) == {"backbone", "head", "refiner"}
    assert sidecar["catalogue"]["parts"] == list(DiffDDet(ModelConfig()).cfg.catalogue)
    eager = load_detector(tiny_model, score_threshold=0.0, runtime="torch")
    fast = load_detector(tiny_model, score_threshold=0.0)
    assert (eager.runtime, fast.runtime) == ("torch", "onnxruntime")
    for frame in frames():
        found = eager.detect(frame)
        assert found
        assert_same(found, fast.detect(frame))
    for steps in (2,):  # several steps: the head runs again on renewed boxes
        e = load_detector(tiny_model, steps=steps, score_threshold=0.0, runtime="torch")
        f = load_detector(tiny_model, steps=steps, score_threshold=0.0)
        assert_same(e.detect(frames()[1]), f.detect(frames()[1]))
    assert set(fast.last_timings) >= {"backbone", "head", "letterbox"}


def test_the_exported_head_pools_as_eager_with_one_sample_per_bin(
    tmp_path: Path, tiny_cfg: ModelConfig
) -> None:
    torch.manual_seed(1)
    cfg = tiny_cfg.model_copy(update={"angle_head": True, "pooler_sampling_ratio": 1})
    model = save_checkpoint(tmp_path / "centre.pt", DiffDDet(cfg), {})
    assert train_main(["export", "--format", "onnx", str(model)]) == 0
    eager = load_detector(model, score_threshold=0.0, runtime="torch")
    fast = load_detector(model, score_threshold=0.0, runtime="onnxruntime")
    assert fast.model.head.pooler.sampling_ratio == 1
    for frame in frames():
        assert_same(eager.detect(frame), fast.detect(frame))


def test_a_stale_or_missing_export_falls_back_to_eager(tiny_model: Path, tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="no export beside it"):
        load_detector(tiny_model, runtime="onnxruntime")
    assert train_main(["export", str(tiny_model)]) == 0
    # the checkpoint changes after its export: the export is not used
    other = save_checkpoint(tmp_path / "other.pt", DiffDDet(ModelConfig(num_proposals=5)), {})
    shutil.copyfile(other, tiny_model)
    assert load_detector(tiny_model).runtime == "torch"
    with pytest.raises(ValueError, match="exported from another version"):
        load_detector(tiny_model, runtime="onnxruntime")
    with pytest.raises(ValueError, match="runtime must be one of"):
        load_detector(tiny_model, runtime="tensorrt")


def test_export_of_a_bad_file_is_one_line(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    assert train_main(["export", "--format", "onnx", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "bad.pt" in err


def test_the_shipped_model_runs_exported_with_the_same_detections() -> None:
    model = shipped.model_file()
    if not sidecar_path(model).is_file():
        pytest.skip("the shipped model has no export beside it")
    from sorter_gui.sim.synth import synth_sample

    frame, _ = synth_sample(910_001, 640, 512)
    fast = load_detector(model)
    assert fast.runtime == "onnxruntime"
    found = load_detector(model, runtime="torch").detect(frame)
    assert len(found) >= 3
    assert_same(found, fast.detect(frame))
