"""COCO round-trip and validation errors of the dataset format."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from vision_helpers import make_dataset

from sorter_gui.vision.dataset import ANNOTATIONS_FILE, CocoDataset, DatasetError


def edit_json(root: Path, change) -> None:
    path = root / ANNOTATIONS_FILE
    data = json.loads(path.read_text())
    change(data)
    path.write_text(json.dumps(data))


def test_round_trip_keeps_every_field(tmp_path: Path) -> None:
    original = make_dataset(tmp_path / "a", images=3)
    loaded = CocoDataset.load(tmp_path / "a")
    assert loaded.images == original.images
    assert len(loaded.annotations) == len(original.annotations) == 2 + 3 + 4
    for a, b in zip(loaded.annotations, original.annotations, strict=True):
        assert (a.id, a.image_id, a.category_id, a.direction) == (
            b.id,
            b.image_id,
            b.category_id,
            b.direction,
        )
        assert np.allclose(a.bbox, b.bbox, atol=1e-3)
        assert a.angle == pytest.approx(b.angle, abs=1e-3)
    # saving elsewhere copies the images and gives the same document
    loaded.save(tmp_path / "b")
    again = CocoDataset.load(tmp_path / "b")
    assert again.to_dict() == loaded.to_dict()
    data = json.loads((tmp_path / "b" / ANNOTATIONS_FILE).read_text())
    assert [c["name"] for c in data["categories"]] == ["stabilivolt", "drcode", "inductance"]
    assert {"category_id", "bbox", "direction", "angle", "area", "iscrowd"} <= set(
        data["annotations"][0]
    )


def test_sample_arrays_for_training(tmp_path: Path) -> None:
    dataset = make_dataset(tmp_path, images=2)
    sample = dataset[1]
    assert sample.image.shape == (240, 256, 3) and sample.image.dtype == np.uint8
    assert sample.boxes_xyxy.shape == (3, 4) and sample.boxes_xyxy.dtype == np.float32
    assert sample.categories.tolist() == [0, 1, 2]
    assert sample.directions.tolist() == [0, 1, 2]
    assert not np.isnan(sample.angles).any()


@pytest.mark.parametrize(
    ("change", "expected"),
    [
        (lambda d: d["annotations"][0].update(category_id=7), "unknown category_id 7"),
        (lambda d: d["annotations"][0].update(direction=4), "bad direction 4"),
        (
            lambda d: d["annotations"][0].update(direction="up"),
            "'direction' must be an integer 0..3 or absent",
        ),
        (lambda d: d["annotations"][0].update(bbox=[200, 10, 80, 20]), "outside the 256x240"),
        (lambda d: d["annotations"][0].update(bbox=[1, 2, 3]), "'bbox' must be [x, y, w, h]"),
        (lambda d: d["annotations"][0].update(image_id=99), "no image with id 99"),
        (lambda d: d["annotations"][0].update(angle=90.0), "means direction 2"),
        (lambda d: d["images"][0].update(width=0), "'width' must be a positive integer"),
        (lambda d: d.pop("images"), "expected a list under 'images'"),
        (lambda d: d["categories"][0].update(id=5), "category ids must be 1..3 (got [2, 3, 5]"),
        (lambda d: d["categories"].append({"id": 4, "name": "drcode"}), "'drcode' used twice"),
        (lambda d: d["categories"].clear(), "expected a non-empty list under 'categories'"),
        (
            lambda d: d["annotations"][0].update(rbox=[1, 2, 0, 4, 5]),
            "'rbox' must be [cx, cy, w, h, angle]",
        ),
        (lambda d: d["annotations"][0].update(difficult=1), "'difficult' must be true or false"),
    ],
)
def test_validation_errors_name_the_problem(tmp_path: Path, change, expected: str) -> None:
    make_dataset(tmp_path, images=1)
    edit_json(tmp_path, change)
    with pytest.raises(DatasetError) as info:
        CocoDataset.load(tmp_path)
    assert expected in str(info.value)
    assert ANNOTATIONS_FILE in str(info.value)


def test_angle_rounded_onto_a_class_boundary_keeps_its_direction(tmp_path: Path) -> None:
    # 157.4996° is direction 3; the file keeps 157.5, which rounds to direction 0
    make_dataset(tmp_path, images=1)
    edit_json(tmp_path, lambda d: d["annotations"][0].update(angle=157.5, direction=3))
    assert CocoDataset.load(tmp_path).annotations[0].direction == 3
    edit_json(tmp_path, lambda d: d["annotations"][0].update(angle=157.6, direction=3))
    with pytest.raises(DatasetError, match=r"angle 157\.6° means direction 0"):
        CocoDataset.load(tmp_path)


def test_missing_image_and_malformed_json(tmp_path: Path) -> None:
    make_dataset(tmp_path, images=2)
    (tmp_path / "img_001.png").unlink()
    with pytest.raises(DatasetError, match=r"image id 2 \(img_001.png\): image file .* is missing"):
        CocoDataset.load(tmp_path)
    (tmp_path / ANNOTATIONS_FILE).write_text('{"images": [}')
    with pytest.raises(DatasetError, match=r"not valid JSON \(line 1, column 13"):
        CocoDataset.load(tmp_path)
    with pytest.raises(DatasetError, match="annotation file not found"):
        CocoDataset.load(tmp_path / "nowhere")


def test_every_problem_is_listed(tmp_path: Path) -> None:
    make_dataset(tmp_path, images=2)
    edit_json(tmp_path, lambda d: [a.update(direction=9) for a in d["annotations"]])
    with pytest.raises(DatasetError) as info:
        CocoDataset.load(tmp_path)
    assert len(info.value.problems) == 5
    assert "(and" not in str(info.value)


def test_lookups_follow_additions(tmp_path: Path) -> None:
    dataset = make_dataset(tmp_path, images=1)
    assert len(dataset.annotations_for(1)) == 2
    entry = dataset.add_image(
        "later.png", 256, 240, [{"category_id": 3, "bbox": [1, 2, 30, 10], "direction": 0}]
    )
    assert entry.id == 2 and dataset.image_by_id(2) == entry
    (ann,) = dataset.annotations_for(2)
    assert (ann.category, ann.direction, ann.angle, ann.box_xyxy) == (2, 0, None, (1, 2, 31, 12))
    with pytest.raises(KeyError):
        dataset.image_by_id(3)
    with pytest.raises(DatasetError, match=r"image id 2 \(later.png\): image file .* is missing"):
        dataset.validate()
