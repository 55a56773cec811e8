"""The operating point belongs to the model: sorter-train chooses it on held-out data and stores
it in best.pt; the detector runs at it unless told otherwise; sorter-eval reports at it."""

from __future__ import annotations

import json
import logging
from pathlib import Path

import pytest
import torch
from helpers import bar_dataset, tiny_run_toml

from sorter_gui.config import AppConfig
from sorter_gui.vision import eval_cli
from sorter_gui.vision.dataset import CocoDataset
from sorter_gui.vision.diffddet import load_detector
from sorter_gui.vision.diffddet.backend import create
from sorter_gui.vision.diffddet.checkpoint import (
    PoisonedCheckpointError,
    operating_point_of,
    read_checkpoint,
    save_checkpoint,
)
from sorter_gui.vision.diffddet.model import DiffDDet
from sorter_gui.vision.diffddet.train_cli import main
from sorter_gui.vision.operating_point import DEFAULT_THRESHOLD, MIN_VALIDATION_PARTS
from sorter_gui.vision.results import detection_to_result, save_results

#: the [train] settings of these runs beyond the tiny defaults
HOLD_OUT = {"target_precision": 0.9, "holdout_fraction": 0.25}


@pytest.fixture(scope="module")
def held_out_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("op")
    # 3 photos of 4 parts held out: enough parts (MIN_VALIDATION_PARTS) to choose on
    bar_dataset(root / "bars", 12, 64, 64, parts=4, grid=(2, 2))
    (root / "cfg.toml").write_text(tiny_run_toml(**HOLD_OUT))
    out = root / "run"
    args = ["--data", str(root / "bars"), "--config", str(root / "cfg.toml"), "--out", str(out)]
    assert main([*args, "--no-progress"]) == 0
    return root / "bars", out


def test_without_val_a_seeded_part_is_held_out_and_chooses_the_operating_point(
    held_out_run: tuple[Path, Path],
) -> None:
    bars, out = held_out_run
    summary = json.loads((out / "summary.json").read_text())
    held = summary["held_out"]
    assert held["images"] == 3 and held["seed"] == 0 and held["fraction"] == 0.25
    assert "held out of --data (seed 0)" in summary["selected_on"]
    payload = read_checkpoint(out / "best.pt")
    point = operating_point_of(payload, out / "best.pt")
    assert point is not None and point.split == summary["selected_on"]
    assert summary["operating_point"] == point.to_dict()
    assert point.target_precision == 0.9 and 0.0 <= point.threshold <= 1.0
    assert payload["meta"]["selected_on"] == summary["selected_on"]
    # the held-out photo is not among those trained on: the seeded split is the CLI's own
    names = {e.file_name for e in CocoDataset.load(bars).images}
    assert set(held["files"]) < names
    row = json.loads((out / "val.jsonl").read_text().splitlines()[-1])
    assert {"threshold", "precision", "recall"} <= set(row)


def test_the_holding_out_is_logged(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    bar_dataset(tmp_path / "bars", 3, 64, 64, parts=2, grid=(2, 2))
    (tmp_path / "cfg.toml").write_text(tiny_run_toml(iterations=1, **HOLD_OUT))
    args = ["--data", str(tmp_path / "bars"), "--config", str(tmp_path / "cfg.toml")]
    with caplog.at_level(logging.INFO, logger="sorter_gui.vision.diffddet.train_cli"):
        assert main([*args, "--out", str(tmp_path / "r"), "--no-progress"]) == 0
    assert "no --val: holding out 1 of the 3 training images (seed 0" in caplog.text
    bar_dataset(tmp_path / "one", 1, 64, 64, parts=2, grid=(2, 2))
    code = main(["--data", str(tmp_path / "one"), "--config", str(tmp_path / "cfg.toml")])
    assert code == 2


def test_too_few_validation_parts_record_no_operating_point(
    tmp_path: Path, caplog: pytest.LogCaptureFixture, capsys: pytest.CaptureFixture[str]
) -> None:
    # one held-out photo of 2 parts: a threshold chosen there would be noise
    bar_dataset(tmp_path / "bars", 4, 64, 64, parts=2, grid=(2, 2))
    (tmp_path / "cfg.toml").write_text(tiny_run_toml(**HOLD_OUT))
    out = tmp_path / "run"
    args = ["--data", str(tmp_path / "bars"), "--config", str(tmp_path / "cfg.toml")]
    with caplog.at_level(logging.WARNING, logger="sorter_gui.vision.diffddet.train"):
        assert main([*args, "--out", str(out), "--no-progress"]) == 0
    said = f"2 labelled part(s), fewer than {MIN_VALIDATION_PARTS}"
    assert said in caplog.text and said in capsys.readouterr().out
    payload = read_checkpoint(out / "best.pt")
    assert operating_point_of(payload, out / "best.pt") is None
    assert any(said in note for note in payload["meta"]["notes"])
    summary = json.loads((out / "summary.json").read_text())
    assert summary["operating_point"] is None and said in summary["operating_point_note"]
    detector = load_detector(out / "best.pt")
    assert detector.score_threshold == DEFAULT_THRESHOLD
    assert "records no operating point" in detector.threshold_source()


def test_the_detector_runs_at_the_models_operating_point_unless_overridden(
    held_out_run: tuple[Path, Path], tmp_path: Path
) -> None:
    _, out = held_out_run
    best = out / "best.pt"
    point = operating_point_of(read_checkpoint(best), best)
    detector = load_detector(best)
    assert detector.score_threshold == point.threshold and detector.operating_point == point
    assert "the model's operating point" in detector.threshold_source()
    assert load_detector(best, score_threshold=0.3).score_threshold == 0.3
    # the cell's detector: the config's unset threshold is the model's, a number overrides it
    config = AppConfig.model_validate({"detector": {"model": str(best)}})
    assert create(config).score_threshold == point.threshold
    config = AppConfig.model_validate({"detector": {"model": str(best), "score_threshold": 0.2}})
    assert create(config).score_threshold == 0.2
    # a checkpoint written before models carried an operating point: the old default
    model = DiffDDet(load_detector(best).model.cfg)
    old = save_checkpoint(tmp_path / "old.pt", model, {})
    assert load_detector(old).score_threshold == DEFAULT_THRESHOLD
    assert "records no operating point" in load_detector(old).threshold_source()


def test_a_poisoned_operating_point_is_refused(
    held_out_run: tuple[Path, Path], tmp_path: Path
) -> None:
    _, out = held_out_run
    payload = read_checkpoint(out / "best.pt")
    payload["operating_point"] = {**payload["operating_point"], "threshold": float("nan")}
    bad = tmp_path / "bad.pt"
    torch.save(payload, bad)
    with pytest.raises(PoisonedCheckpointError, match=r"bad\.pt: operating_point\.threshold"):
        load_detector(bad)


def test_sorter_eval_reports_at_the_models_operating_point(
    held_out_run: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    bars, out = held_out_run
    best = out / "best.pt"
    dataset = CocoDataset.load(bars)
    detector = load_detector(best, score_threshold=0.0)
    results = [
        detection_to_result(e.id, d)
        for e in dataset.images
        for d in detector.detect(dataset.read_image(e))
    ]
    save_results(tmp_path / "pred.json", results)
    args = ["--data", str(bars), "--predictions", str(tmp_path / "pred.json")]
    metrics = tmp_path / "m.json"
    assert eval_cli.main([*args, "--model", str(best), "--json", str(metrics)]) == 0
    text = capsys.readouterr().out
    threshold = operating_point_of(read_checkpoint(best), best).threshold
    assert f"at the score threshold {threshold:.3f}: recall" in text
    assert f"score threshold {threshold:.3f}: the operating point of {best}" in text
    assert json.loads(metrics.read_text())["operating_point"]["threshold"] == threshold
    assert eval_cli.main([*args, "--score-threshold", "0.25"]) == 0
    assert "at the score threshold 0.250" in capsys.readouterr().out
