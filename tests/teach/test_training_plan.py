"""A fine-tuning run's folder and command line, and reading its progress as it is written."""

from __future__ import annotations

import tomllib

import pytest
from teach_data import PARTS, project_with_frames

from sorter_gui import shipped
from sorter_gui.teach import training
from sorter_gui.teach.build import build_datasets
from sorter_gui.teach.models import read_run_record
from sorter_gui.teach.training import (
    JsonlTail,
    TrainSettings,
    eta_from_rows,
    parse_bar,
    prepare_run,
)


def test_prepare_run_writes_the_config_and_the_record(tmp_path):
    _, folder, store = project_with_frames(tmp_path / "p", n=3)
    run = tmp_path / "runs" / "r1"
    built = build_datasets(folder, store, list(PARTS), run / "data")
    settings = TrainSettings(iterations=7, minutes=3.5, batch_size=1, lr=2e-5, val_every=7)
    plan = prepare_run(run, built, shipped.model_file(), settings, "cpu")
    args = list(plan.arguments)
    assert args[:2] == ["-m", training.TRAIN_MODULE]
    assert args[args.index("--init") + 1] == str(shipped.model_file())
    assert args[args.index("--device") + 1] == "cpu" and args[args.index("--out") + 1] == str(run)
    assert plan.iterations == 7 and plan.best == run / "best.pt" and plan.minutes == 3.5
    assert args[args.index("--minutes") + 1] == "3.5"
    config = tomllib.loads((run / "train.toml").read_text())
    assert args[args.index("--config") + 1] == str(run / "train.toml")
    assert config["train"]["iterations"] == 7 and config["train"]["lr"] == 2e-5
    assert "model" not in config  # sorter-train --init takes the network from the model
    record = read_run_record(run)
    # of 3 photos: one to train on, one to choose the model, one kept apart to test it
    assert record["parts"] == list(PARTS) and record["train_images"] == 1
    assert record["val_images"] == 1 and record["test_images"] == 1
    assert "--val" in args and str(built.test) not in args  # training never sees the test split


def test_without_minutes_the_network_goes_into_the_config(tmp_path, monkeypatch):
    _, folder, store = project_with_frames(tmp_path / "p", n=3)
    built = build_datasets(folder, store, list(PARTS), tmp_path / "run" / "data")
    monkeypatch.setattr(training, "HAS_MINUTES", False)
    args = training.train_arguments(
        built, shipped.model_file(), tmp_path / "run", TrainSettings(minutes=12.5), "cuda"
    )
    assert "--minutes" not in args
    config = tomllib.loads((tmp_path / "run" / "train.toml").read_text())
    assert config["model"]["widths"] == [16, 24, 48, 96]  # the init model's network
    assert config["model"]["num_proposals"] == 50  # as it was trained, not exported
    assert "parts" not in config["model"]  # the run's parts come from its data


def test_progress_bar_and_jsonl_tail(tmp_path):
    text = (
        "sorter-train:   0%|   | 0/40 [00:00<?, ?it/s]\r"
        "sorter-train:  25%|##| 10/40 [00:05<00:15,  2.00it/s, total=1.2]"
    )
    bar = parse_bar(text)
    assert (bar.iteration, bar.total, bar.elapsed_s, bar.eta_s) == (10, 40, 5.0, 15.0)
    assert parse_bar("sorter-train: 1/9 [1:02:03<?, ?it/s]").eta_s is None
    assert parse_bar("no bar here") is None
    path = tmp_path / "losses.jsonl"
    tail = JsonlTail(path)
    assert tail.read() == []
    path.write_text('{"iteration": 1, "s_per_it": 0.5}\n{"iteration": 2, "s_')
    assert tail.read() == [{"iteration": 1, "s_per_it": 0.5}]
    with path.open("a") as fh:
        fh.write('per_it": 0.25}\n')
    rows = tail.read()
    assert rows == [{"iteration": 2, "s_per_it": 0.25}]
    assert eta_from_rows(rows, 10) == pytest.approx(2.0)
    assert eta_from_rows([], 10) is None
