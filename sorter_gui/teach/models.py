"""What a model knows: its parts (in class order) and its recorded validation score.

:func:`model_parts` reads the catalogue a checkpoint records (``read_catalogue``; a version-1
file, written before checkpoints carried their catalogue, is the paper's three parts);
:func:`detector_parts` is the same for a loaded detector (``Detector.part_names``).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from sorter_gui.vision.detection import Detector

RUN_RECORD = "run.json"


def read_run_record(folder: Path) -> dict[str, Any]:
    """The teach run's own record (``run.json``: parts, images, settings, command)."""
    try:
        return json.loads((folder / RUN_RECORD).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}


def scoring_split(run: Path) -> Path:
    """The dataset a teach run is scored on: its test split (never trained or selected on);
    a run made before runs kept one has only its validation split."""
    test = run / "data" / "test"
    return test if (test / "annotations.json").is_file() else run / "data" / "val"


def recorded_operating_point(path: Path) -> str | None:
    """The operating point the checkpoint records, in words (None: it records none)."""
    from sorter_gui.vision.diffddet.checkpoint import (  # deferred: imports torch
        operating_point_of,
        read_checkpoint,
    )

    point = operating_point_of(read_checkpoint(path), path)
    return None if point is None else point.describe()


def model_parts(path: Path) -> tuple[str, ...]:
    """The parts of the checkpoint at ``path``, in class order (``CheckpointError``, a
    ``ValueError``, for a file that is not a checkpoint)."""
    from sorter_gui.vision.diffddet.checkpoint import read_catalogue  # deferred: imports torch

    return read_catalogue(path).parts


def recorded_validation(path: Path) -> float | None:
    """The validation mAP50 (category x direction) the checkpoint records, if any."""
    from sorter_gui.vision.diffddet.checkpoint import read_checkpoint  # deferred: imports torch

    val = read_checkpoint(path).get("meta", {}).get("val", {})
    value = val.get("category_direction_map50") if isinstance(val, dict) else None
    return None if value is None else float(value)


def detector_parts(detector: Detector) -> Sequence[str]:
    """The parts a loaded detector names, in class order (``Detection.category`` indexes them)."""
    return tuple(detector.part_names)
