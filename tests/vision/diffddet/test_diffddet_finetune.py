"""Fine-tuning end to end: YOLO-OBB files → ``sorter-dataset import`` → ``sorter-train --init``
→ detect, with a 1-part and a 7-part catalogue; the time budget; refusals."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch
from helpers import bar_dataset, write_yolo_obb

from sorter_gui.vision import dataset_cli, detect_cli
from sorter_gui.vision.dataset import CocoDataset
from sorter_gui.vision.diffddet import load_detector, read_catalogue
from sorter_gui.vision.diffddet.checkpoint import read_checkpoint, save_checkpoint
from sorter_gui.vision.diffddet.config import ModelConfig
from sorter_gui.vision.diffddet.model import DiffDDet
from sorter_gui.vision.diffddet.train_cli import main as train

SEVEN = ("resistor", "drcode", "led", "ceramic", "dip_ic", "inductance", "fuse")
TRAIN_ONLY = """
[train]
iterations = {iterations}
batch_size = 2
warmup_iterations = 1
checkpoint_every = 2
val_every = {val_every}
val_images = 1
log_every = 1
threads = 1
"""


@pytest.fixture(scope="module")
def base_model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A small model of the paper's three parts, as a shipped file is (300 proposals at
    inference, trained with fewer)."""
    cfg = ModelConfig(
        input_width=96,
        input_height=64,
        widths=(8, 8, 16, 16),
        stem_width=8,
        layers=(1, 1, 1, 1),
        hidden_dim=16,
        num_heads=2,
        dim_feedforward=32,
        dim_dynamic=4,
        num_stages=2,
        num_proposals=30,
    )
    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("base") / "base.pt"
    return save_checkpoint(path, DiffDDet(cfg), {"trained_proposals": 8})


def _train_config(path: Path, iterations: int = 2, val_every: int = 2) -> Path:
    path.write_text(TRAIN_ONLY.format(iterations=iterations, val_every=val_every))
    return path


def _imported(tmp_path: Path, names: tuple[str, ...]) -> dict[str, Path]:
    source = write_yolo_obb(tmp_path / "labelled", names, {"train": 2, "val": 1})
    out = tmp_path / "imported"
    assert dataset_cli.main(["import", str(source), "--out", str(out)]) == 0
    return {split: out / split for split in ("train", "val")}


@pytest.mark.parametrize("names", [("resistor",), SEVEN], ids=["1-part", "7-part"])
def test_import_finetune_detect(tmp_path: Path, base_model: Path, names, capsys) -> None:
    sets = _imported(tmp_path, names)
    train_set = CocoDataset.load(sets["train"])
    assert train_set.categories == names
    assert (train_set.images[0].width, train_set.images[0].height) == (1280, 720)
    run = tmp_path / "run"
    args = ["--data", str(sets["train"]), "--val", str(sets["val"]), "--init", str(base_model)]
    cfg = _train_config(tmp_path / "train.toml")
    assert train([*args, "--config", str(cfg), "--out", str(run), "--no-progress"]) == 0
    assert f"parts {', '.join(names)}" in capsys.readouterr().out
    # the network is the checkpoint's, at the proposals it was trained with
    saved = (run / "config.toml").read_text()
    assert "hidden_dim = 16" in saved and "num_proposals = 8" in saved
    assert read_catalogue(run / "best.pt").parts == names
    assert [json.loads(r)["iteration"] for r in (run / "val.jsonl").read_text().splitlines()] == [2]
    detector = load_detector(run / "best.pt", score_threshold=0.0)
    assert detector.part_names == names
    assert detector.model.head.stages[0].class_logits.out_features == len(names)
    frame = train_set.read_image(train_set.images[0])
    dets = detector.detect(frame)
    assert dets and all(0 <= d.category < len(names) for d in dets)
    assert {detector.catalogue.name(d.category) for d in dets} <= set(names)
    # sorter-detect prints the model's part names
    capsys.readouterr()
    image = train_set.image_path(train_set.images[0])
    code = detect_cli.main([str(image), "--model", str(run / "best.pt"), "--score-threshold", "0"])
    assert code == 0
    out = capsys.readouterr().out
    labels = [line.split()[0] for line in out.splitlines()[1:-1]]
    assert labels and all(label[:-1] in names and label[-1] in "0123" for label in labels)
    # and the threshold it ran at, with where it came from (one validation photo is too few
    # parts to choose an operating point on: the model records none)
    assert "score threshold 0.000, set in the configuration (the model records no operating" in out


def test_init_without_config_uses_the_shipped_finetune_settings(
    tmp_path: Path, base_model: Path
) -> None:
    data = bar_dataset(tmp_path / "bars", 2, 64, 64, parts=2, grid=(2, 2))
    run = tmp_path / "run"
    args = ["--data", str(data.root), "--val", str(data.root), "--init", str(base_model)]
    assert train([*args, "--minutes", "0.02", "--out", str(run), "--no-progress"]) == 0
    saved = (run / "config.toml").read_text()
    assert "lr = 0.0002" in saved and "iterations = 3000" in saved  # finetune.toml
    assert "hidden_dim = 16" in saved  # the checkpoint's network
    summary = json.loads((run / "summary.json").read_text())
    assert summary["stopped"] == "budget" and summary["iterations"] < 3000
    load_detector(run / "best.pt")


def test_minutes_stops_the_run_and_keeps_the_best_validation(
    tmp_path: Path, base_model: Path, capsys
) -> None:
    data = bar_dataset(tmp_path / "bars", 3, 64, 64, parts=2, grid=(2, 2))
    run = tmp_path / "run"
    cfg = _train_config(tmp_path / "train.toml", iterations=100_000, val_every=100_000)
    args = ["--data", str(data.root), "--val", str(data.root), "--init", str(base_model)]
    args += ["--config", str(cfg), "--minutes", "0.05", "--out", str(run), "--no-progress"]
    assert train(args) == 0
    assert "stopped at the 0.05-minute budget" in capsys.readouterr().out
    summary = json.loads((run / "summary.json").read_text())
    assert summary["stopped"] == "budget" and summary["finished"]
    assert 1 <= summary["iterations"] < 100_000
    # the closing validation scored the last weights: best.pt is the best validated one
    checks = [json.loads(r) for r in (run / "val.jsonl").read_text().splitlines()]
    assert checks[-1]["iteration"] == summary["iterations"]
    # stopped at the budget, then one closing validation at most (val_every is never reached)
    assert len(checks) == 1
    best = read_checkpoint(run / "best.pt")
    assert best["meta"]["val"]["score"] == max(c["score"] for c in checks)
    assert read_checkpoint(run / "last.pt")["iteration"] == summary["iterations"]


def _one_line_error(capsys, code: int) -> str:
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    assert err.startswith("sorter-train") and "\n" not in err and "Traceback" not in err
    return err


def test_bad_inputs_are_one_line_and_exit_2(tmp_path: Path, base_model: Path, capsys) -> None:
    two = bar_dataset(tmp_path / "two", 1, 64, 64, parts=2, grid=(2, 2))
    other = CocoDataset.load(two.root)
    other.categories = ("resistor", "led", "fuse")
    other.save(tmp_path / "other")
    cfg = _train_config(tmp_path / "train.toml")
    base = ["--config", str(cfg), "--no-progress"]

    def run(*args: str) -> str:
        return _one_line_error(capsys, train([*args, *base, "--out", str(tmp_path / "r")]))

    err = run("--data", str(two.root), "--val", str(tmp_path / "other"), "--init", str(base_model))
    assert "[resistor, led, fuse]" in err and "[stabilivolt, drcode, inductance]" in err
    assert not (tmp_path / "r" / "last.pt").exists()
    err = run("--data", str(two.root), "--init", str(tmp_path / "missing.pt"))
    assert "missing.pt" in err and "not found" in err
    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(b"not a checkpoint")
    err = run("--data", str(two.root), "--init", str(garbage))
    assert "garbage.pt" in err and "expected a DiffDDet checkpoint" in err
    foreign = tmp_path / "foreign.pt"
    torch.save({"conv.weight": torch.zeros(1)}, foreign)
    assert "not a DiffDDet checkpoint" in run("--data", str(two.root), "--init", str(foreign))
    # a declared catalogue that lacks a part of the data
    declared = tmp_path / "declared.toml"
    declared.write_text(cfg.read_text() + '\n[model]\nparts = ["drcode", "inductance"]\n')
    code = train(["--data", str(two.root), "--config", str(declared), "--out", str(tmp_path / "d")])
    err = _one_line_error(capsys, code)
    assert "stabilivolt" in err and "[drcode, inductance]" in err
    # neither a config nor a model to start from
    code = train(["--data", str(two.root), "--out", str(tmp_path / "n")])
    assert "--init" in _one_line_error(capsys, code)


def test_datasets_with_the_parts_in_another_order_train_together(
    tmp_path: Path, base_model: Path
) -> None:
    """Two sets of the same parts listed in different orders: labels follow the names."""
    a = bar_dataset(tmp_path / "a", 2, 64, 64, parts=2, grid=(2, 2))
    b = CocoDataset.load(a.root)
    order = (2, 0, 1)  # b lists inductance, stabilivolt, drcode
    b.categories = tuple(a.categories[i] for i in order)
    b.annotations = [replace(x, category_id=order.index(x.category) + 1) for x in b.annotations]
    b.save(tmp_path / "b")
    from sorter_gui.vision.diffddet.data import on_parts

    remapped = on_parts(CocoDataset.load(tmp_path / "b"), a.categories)
    assert [x.category_id for x in remapped.annotations] == [x.category_id for x in a.annotations]
    run = tmp_path / "run"
    args = ["--data", str(a.root), "--data", str(tmp_path / "b"), "--val", str(tmp_path / "b")]
    cfg = _train_config(tmp_path / "train.toml")
    assert train([*args, "--init", str(base_model), "--config", str(cfg), "--out", str(run)]) == 0
    assert read_catalogue(run / "best.pt").parts == a.categories
    assert np.isfinite(json.loads((run / "val.jsonl").read_text().splitlines()[0])["score"])


def test_ddp_ranks_stop_together_at_the_budget(tmp_path: Path, base_model: Path) -> None:
    """Two processes: the budget stop and its closing validation happen on both ranks."""
    import os
    import subprocess
    import sys

    data = bar_dataset(tmp_path / "bars", 2, 64, 64, parts=2, grid=(2, 2))
    out = tmp_path / "ddp"
    cfg = _train_config(tmp_path / "train.toml", iterations=100_000, val_every=100_000)
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.run(
        [
            sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node",
            "2", "-m", "sorter_gui.vision.diffddet.train_cli", "--data", str(data.root), "--val",
            str(data.root), "--init", str(base_model), "--config", str(cfg), "--minutes", "0.05",
            "--out", str(out), "--device", "cpu", "--no-progress",
        ],
        capture_output=True, text=True, timeout=240, env=env,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["stopped"] == "budget" and summary["world_size"] == 2
    checks = [json.loads(r) for r in (out / "val.jsonl").read_text().splitlines()]
    assert checks[-1]["iteration"] == summary["iterations"]
    load_detector(out / "best.pt")
