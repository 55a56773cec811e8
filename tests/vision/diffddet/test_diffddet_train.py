"""sorter-train end to end on a tiny model: outputs, resume, errors, and a 2-process DDP run."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from helpers import bar_dataset, tiny_run_toml

from sorter_gui.vision.diffddet import load_detector
from sorter_gui.vision.diffddet.train_cli import main


def _config(path: Path, iterations: int) -> Path:
    path.write_text(tiny_run_toml(iterations, val_every=3, val_images=2))
    return path


@pytest.fixture(scope="module")
def bars(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("bars")
    bar_dataset(folder, 3, 64, 64, parts=2, grid=(2, 2))
    return folder


def _rows(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()]


def test_train_writes_outputs_and_resumes(tmp_path: Path, bars: Path, capsys) -> None:
    out = tmp_path / "run"
    cfg = _config(tmp_path / "cfg.toml", 3)
    args = ["--data", str(bars), "--val", str(bars), "--config", str(cfg), "--out", str(out)]
    assert main([*args, "--no-progress"]) == 0
    for name in ("last.pt", "best.pt", "loss_plot.png", "losses.jsonl", "val.jsonl", "config.toml"):
        assert (out / name).is_file(), name
    rows = _rows(out / "losses.jsonl")
    assert [r["iteration"] for r in rows] == [1, 2, 3]
    assert {"total", "box", "label", "direction"} <= set(rows[0])
    assert _rows(out / "val.jsonl")[0]["iteration"] == 3
    load_detector(out / "best.pt")

    # an existing run is not overwritten by accident
    assert main([*args, "--no-progress"]) == 2
    assert "--resume" in capsys.readouterr().err

    _config(cfg, 5)
    assert main([*args, "--no-progress", "--resume"]) == 0
    assert [r["iteration"] for r in _rows(out / "losses.jsonl")] == [1, 2, 3, 4, 5]
    assert json.loads((out / "summary.json").read_text())["iterations"] == 5


def test_seed_overrides_the_config_and_changes_the_run(tmp_path: Path, bars: Path) -> None:
    cfg = _config(tmp_path / "cfg.toml", 2)

    def run(name: str, *extra: str) -> list[float]:
        out = tmp_path / name
        args = ["--data", str(bars), "--config", str(cfg), "--out", str(out), "--no-progress"]
        assert main([*args, *extra]) == 0
        assert ("seed = 7" in (out / "config.toml").read_text()) == ("7" in extra)
        return [r["total"] for r in _rows(out / "losses.jsonl")]

    assert run("a", "--seed", "7") == run("b", "--seed", "7")
    assert run("c", "--seed", "7") != run("d")


def test_bad_config_is_a_one_line_error(tmp_path: Path, bars: Path, capsys) -> None:
    cfg = tmp_path / "bad.toml"
    cfg.write_text("[model]\nnum_stages = 0\n")
    code = main(["--data", str(bars), "--config", str(cfg), "--out", str(tmp_path / "r")])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert "bad.toml" in err and "num_stages" in err and "\n" not in err


def test_missing_dataset_is_an_error(tmp_path: Path, capsys) -> None:
    cfg = _config(tmp_path / "cfg.toml", 1)
    code = main(["--data", str(tmp_path / "none"), "--config", str(cfg), "--out", str(tmp_path)])
    assert code == 2
    assert "annotation file not found" in capsys.readouterr().err


def test_ddp_two_processes_gloo(tmp_path: Path, bars: Path) -> None:
    out = tmp_path / "ddp"
    cfg = _config(tmp_path / "cfg.toml", 2)
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.run(
        [
            sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node",
            "2", "-m", "sorter_gui.vision.diffddet.train_cli", "--data", str(bars), "--config",
            str(cfg), "--out", str(out), "--device", "cpu", "--no-progress",
        ],
        capture_output=True, text=True, timeout=240, env=env,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["iterations"] == 2 and summary["world_size"] == 2
    load_detector(out / "last.pt")
