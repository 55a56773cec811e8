"""A fine-tuning run of the Teach workspace: its folder, the ``sorter-train`` command line,
and reading its progress as it goes (no Qt; the process itself runs under
``sorter_gui.cell.teach_training``).

The run's budget is ``--minutes M`` (``sorter-train`` stops there, keeping the best validated
weights); ``RUN/train.toml`` (``--config``) holds the page's ``[train]`` settings (the iteration
count is an upper bound) and no ``[model]``: the network is the ``--init`` model's, its class
tower refitted to the run's parts. :data:`HAS_MINUTES` off gives the iteration budget alone,
with the network written into ``train.toml``.
"""

from __future__ import annotations

import datetime as dt
import json
import re
import sys
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import tomli_w

from sorter_gui.fileio import atomic_write_json, atomic_write_text
from sorter_gui.teach.build import BuiltData
from sorter_gui.teach.models import RUN_RECORD

#: ``sorter-train`` stops at a time budget (``--minutes``) and takes the network from ``--init``
#: when its ``--config`` has no ``[model]`` (issue 15's fine-tuning).
HAS_MINUTES = True
TRAIN_MODULE = "sorter_gui.vision.diffddet.train_cli"


@dataclass(frozen=True)
class TrainSettings:
    iterations: int = 300
    minutes: float = 10.0  # the time budget (HAS_MINUTES)
    batch_size: int = 2
    lr: float = 5e-5
    val_every: int = 50
    val_images: int = 30
    log_every: int = 5
    threads: int = 0
    seed: int = 0
    val_fraction: float = 0.2


@dataclass(frozen=True)
class TrainPlan:
    program: str
    arguments: tuple[str, ...]
    run_dir: Path
    iterations: int
    device: str
    minutes: float | None = None  # the time budget, where the run has one

    @property
    def best(self) -> Path:
        return self.run_dir / "best.pt"

    def command_line(self) -> str:
        return " ".join([self.program, *self.arguments])


def pick_device() -> str:
    """The GPU when there is one."""
    import torch

    return "cuda" if torch.cuda.is_available() else "cpu"


def new_run_dir(runs: Path) -> Path:
    stamp = dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    run = runs / stamp
    n = 1
    while run.exists():
        n += 1
        run = runs / f"{stamp}-{n}"
    return run


def run_config(init: Path, settings: TrainSettings, with_model: bool = True) -> dict[str, Any]:
    """The fine-tuning schedule (a constant, small learning rate, validation along the way)
    and, ``with_model``, the network of ``init`` (trained with its training-time proposal
    count); without it ``sorter-train --init`` takes the network from the checkpoint and fits
    its class tower to the run's parts."""
    train = {
        "iterations": settings.iterations,
        "batch_size": settings.batch_size,
        "lr": settings.lr,
        "warmup_iterations": 0,
        "lr_drop_at": [],
        "checkpoint_every": max(settings.val_every, 10),
        "val_every": settings.val_every,
        "val_images": settings.val_images,
        "log_every": settings.log_every,
        "seed": settings.seed,
        "threads": settings.threads,
    }
    if not with_model:
        return {"train": train}
    from sorter_gui.vision.diffddet.checkpoint import read_checkpoint  # deferred: imports torch

    payload = read_checkpoint(init)
    model = dict(payload["model_config"])
    trained = payload.get("meta", {}).get("trained_proposals")
    if isinstance(trained, int) and trained > 0:
        model["num_proposals"] = trained
    model.pop("parts", None)  # the run's parts come from its data
    return {"model": model, "train": train}


def train_arguments(
    built: BuiltData, init: Path, run: Path, settings: TrainSettings, device: str
) -> list[str]:
    args = ["-m", TRAIN_MODULE, "--data", str(built.train), "--val", str(built.val)]
    args += ["--init", str(init), "--out", str(run), "--device", device]
    config = run / "train.toml"
    atomic_write_text(config, tomli_w.dumps(run_config(init, settings, with_model=not HAS_MINUTES)))
    args += ["--config", str(config)]
    if HAS_MINUTES:
        args += ["--minutes", f"{settings.minutes:g}"]
    return args


def prepare_run(
    run: Path, built: BuiltData, init: Path, settings: TrainSettings, device: str
) -> TrainPlan:
    """Write the run's record and config; the plan to start it with."""
    args = train_arguments(built, init, run, settings, device)
    record = {
        "started": dt.datetime.now().isoformat(timespec="seconds"),
        "init": str(init),
        "parts": list(built.parts),
        "train_images": built.train_images,
        "val_images": built.val_images,
        "test_images": built.test_images,
        "boxes": built.boxes,
        "device": device,
        "settings": asdict(settings),
        "command": [sys.executable, *args],
    }
    atomic_write_json(run / RUN_RECORD, record)
    minutes = settings.minutes if HAS_MINUTES else None
    return TrainPlan(sys.executable, tuple(args), run, settings.iterations, device, minutes)


# --- reading progress ----------------------------------------------------------------------

_BAR = re.compile(r"(\d+)/(\d+) \[([\d:]+)<([\d:]+|\?)")


@dataclass(frozen=True)
class BarState:
    iteration: int
    total: int
    elapsed_s: float
    eta_s: float | None


def _seconds(text: str) -> float:
    value = 0.0
    for part in text.split(":"):
        value = value * 60 + float(part)
    return value


def parse_bar(text: str) -> BarState | None:
    """The last progress-bar state (tqdm's ``n/total [elapsed<remaining``) in ``text``."""
    found = None
    for m in _BAR.finditer(text):
        found = m
    if found is None:
        return None
    eta = None if found.group(4) == "?" else _seconds(found.group(4))
    return BarState(int(found.group(1)), int(found.group(2)), _seconds(found.group(3)), eta)


class JsonlTail:
    """New whole lines of a JSON-lines file that another process appends to."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._offset = 0

    def read(self) -> list[dict[str, Any]]:
        try:
            with self.path.open("rb") as fh:
                fh.seek(self._offset)
                chunk = fh.read()
        except FileNotFoundError:
            return []
        end = chunk.rfind(b"\n")
        if end < 0:
            return []
        self._offset += end + 1
        rows = []
        for line in chunk[: end + 1].splitlines():
            try:
                row = json.loads(line)
            except ValueError:
                continue
            if isinstance(row, dict):
                rows.append(row)
        return rows


def eta_from_rows(rows: Sequence[dict[str, Any]], total: int) -> float | None:
    """Remaining seconds from the last logged seconds-per-iteration."""
    if not rows:
        return None
    last = rows[-1]
    spi = last.get("s_per_it")
    if not isinstance(spi, int | float):
        return None
    return max(0.0, (total - int(last.get("iteration", 0))) * float(spi))
