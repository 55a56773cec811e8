"""The synthetic datasets (angles, no oriented boxes) leave and come back."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from format_helpers import assert_same_labels, import_ok

from sorter_gui.domain.angles import axial_difference
from sorter_gui.sim.synth_dataset import write_synth_dataset
from sorter_gui.vision import dataset_cli
from sorter_gui.vision.dataset import CocoDataset


@pytest.fixture(scope="module")
def synth(tmp_path_factory: pytest.TempPathFactory) -> CocoDataset:
    out = tmp_path_factory.mktemp("synth") / "data"
    return write_synth_dataset(out, 6, seed=11, width=640, height=512, workers=1)


def test_synthetic_angles_survive_yolo_obb(synth: CocoDataset, tmp_path: Path) -> None:
    args = ["export", str(synth.root), "--format", "yolo-obb", "--out", str(tmp_path / "e")]
    assert dataset_cli.main(args) == 0
    back = import_ok(tmp_path / "e", tmp_path / "b", "--format", "yolo-obb")["train"]
    assert back.categories == synth.categories
    assert [Path(e.file_name).name for e in back.images] == [e.file_name for e in synth.images]
    errors, shifts = [], []
    for old_entry, new_entry in zip(synth.images, back.images, strict=True):
        old, new = synth.annotations_for(old_entry.id), back.annotations_for(new_entry.id)
        assert len(old) == len(new) and old
        for a, b in zip(old, new, strict=True):
            assert (a.category, a.direction) == (b.category, b.direction)
            errors.append(axial_difference(a.angle, b.angle))
            shifts.append(np.abs(np.subtract(a.box_xyxy, b.box_xyxy)).max())
    assert max(errors) < 0.5
    # the rectangle written for a part is the one whose extent is its box (or fits inside)
    assert np.median(shifts) < 1.0


def test_synthetic_round_trips_through_coco(synth: CocoDataset, tmp_path: Path) -> None:
    args = ["export", str(synth.root), "--format", "coco", "--out", str(tmp_path / "e")]
    assert dataset_cli.main(args) == 0
    (back,) = import_ok(tmp_path / "e", tmp_path / "b").values()
    assert_same_labels(synth, back)
