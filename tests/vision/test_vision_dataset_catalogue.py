"""A dataset's own parts (1..N), labels without a direction, oriented boxes, and how the
evaluation and augmentations treat them."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from vision_helpers import draw_part

from sorter_gui.vision import augment, dataset_cli
from sorter_gui.vision.dataset import ANNOTATIONS_FILE, CocoDataset, DatasetError, write_image
from sorter_gui.vision.evaluate import evaluate_report, format_report
from sorter_gui.vision.formats.rbox import RBox

SEVEN = ("resistor", "capacitor", "led", "diode", "ic", "fuse", "coil")


def make(root: Path, names: tuple[str, ...], *, directed: bool = True) -> CocoDataset:
    """Two images, one part of each category (positions on a grid), drawn; every other part
    without a direction (an axis-aligned label) unless ``directed``."""
    dataset = CocoDataset(root=root, categories=names)
    for index in range(2):
        image = np.full((480, 640, 3), 90, np.uint8)
        labels = []
        for k in range(len(names)):
            angle = (20.0 * k + 50.0 * index) % 180.0
            center = (80.0 + 160.0 * (k % 4), 80.0 + 160.0 * (k // 4) + 40 * index)
            bbox = draw_part(image, center, 90.0, 24.0, angle)
            label: dict = {"category": k, "bbox": bbox}
            if directed or k % 2 == 0:
                label["rbox"] = RBox.make(*center, 90.0, 24.0, angle)
            labels.append(label)
        write_image(root / f"img_{index}.png", image)
        dataset.add_image(f"img_{index}.png", 640, 480, labels)
    dataset.save(root)
    return dataset


@pytest.mark.parametrize("names", [("resistor",), SEVEN])
def test_any_number_of_parts_round_trips(tmp_path: Path, names, capsys) -> None:
    original = make(tmp_path, names)
    loaded = CocoDataset.load(tmp_path)
    assert loaded.categories == names
    for a, b in zip(original.annotations, loaded.annotations, strict=True):
        assert (a.category_id, a.direction) == (b.category_id, b.direction)
        assert a.rbox.isclose(b.rbox) and np.allclose(a.bbox, b.bbox, atol=1e-3)
    loaded.save(tmp_path / "copy")
    assert CocoDataset.load(tmp_path / "copy").to_dict() == loaded.to_dict()
    part = loaded.select(loaded.images[1:])
    assert part.categories == names and len(part) == 1 and part.root == loaded.root
    assert {a.image_id for a in part.annotations} == {loaded.images[1].id}
    doc = json.loads((tmp_path / ANNOTATIONS_FILE).read_text())
    assert [c["name"] for c in doc["categories"]] == list(names)
    assert loaded[0].categories.tolist() == list(range(len(names)))
    capsys.readouterr()
    assert dataset_cli.main(["check", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert f"{names[-1]} 2" in out and "oriented boxes" in out
    assert dataset_cli.main(["show", str(tmp_path), "--out", str(tmp_path / "s.png")]) == 0
    doc["annotations"][0]["category_id"] = len(names) + 1
    (tmp_path / ANNOTATIONS_FILE).write_text(json.dumps(doc))
    with pytest.raises(DatasetError, match=rf"unknown category_id {len(names) + 1} \(expected 1"):
        CocoDataset.load(tmp_path)


def test_a_dataset_without_categories_has_the_papers_three(tmp_path: Path) -> None:
    make(tmp_path, ("a", "b", "c"))
    doc = json.loads((tmp_path / ANNOTATIONS_FILE).read_text())
    del doc["categories"]
    (tmp_path / ANNOTATIONS_FILE).write_text(json.dumps(doc))
    assert CocoDataset.load(tmp_path).categories == ("stabilivolt", "drcode", "inductance")


def test_direction_angle_and_rbox_are_optional_and_imply_each_other(tmp_path: Path) -> None:
    make(tmp_path, SEVEN, directed=False)
    doc = json.loads((tmp_path / ANNOTATIONS_FILE).read_text())
    plain, oriented = doc["annotations"][1], doc["annotations"][0]
    assert {"direction", "angle", "rbox"}.isdisjoint(plain)  # written only where known
    assert {"direction", "angle", "rbox"} <= set(oriented)
    del oriented["direction"], oriented["angle"]  # the oriented box alone says both
    doc["annotations"][2] = {k: v for k, v in doc["annotations"][2].items() if k != "rbox"}
    doc["annotations"][2].pop("direction")  # the angle alone says the direction
    (tmp_path / ANNOTATIONS_FILE).write_text(json.dumps(doc))
    loaded = CocoDataset.load(tmp_path)
    a0, a1, a2 = loaded.annotations[:3]
    assert (a0.direction, a0.angle) == (0, pytest.approx(0.0))
    assert a1.direction is None and a1.angle is None and a1.rbox is None and not a1.oriented
    assert a2.direction == 1 and a2.angle == pytest.approx(40.0) and a2.rbox is None
    sample = loaded[0]
    assert sample.directions.tolist() == [0, -1, 1, -1, 2, -1, 3]
    assert np.isnan(sample.angles[1::2]).all() and not np.isnan(sample.angles[0::2]).any()


@pytest.mark.parametrize(
    ("change", "expected"),
    [
        (lambda a: a.update(angle=50.0, direction=1), "angle 50° but the rbox lies at 0°"),
        (lambda a: a["rbox"].__setitem__(0, 700.0), "rbox centre (700, 80) lies outside"),
        (lambda a: a.update(direction=5), "bad direction 5 (expected 0, 1, 2 or 3, or none)"),
    ],
)
def test_oriented_box_problems(tmp_path: Path, change, expected: str) -> None:
    make(tmp_path, SEVEN)
    doc = json.loads((tmp_path / ANNOTATIONS_FILE).read_text())
    change(doc["annotations"][0])
    (tmp_path / ANNOTATIONS_FILE).write_text(json.dumps(doc))
    with pytest.raises(DatasetError, match=expected.replace("(", r"\(").replace(")", r"\)")):
        CocoDataset.load(tmp_path)


def test_augmentations_keep_unknown_directions_unknown(tmp_path: Path) -> None:
    sample = make(tmp_path, SEVEN, directed=False)[0]
    known = sample.directions >= 0
    for transform in (augment.hflip, augment.vflip, augment.rot90, augment.transpose):
        out = transform(sample)
        assert (out.directions[~known] == -1).all(), transform.__name__
        assert (out.directions[known] >= 0).all() and np.isnan(out.angles[~known]).all()


def results_for(dataset: CocoDataset, *, wrong_unknown: bool = False) -> list[dict]:
    """Perfect boxes; direction right where labelled, and (``wrong_unknown``) any guess on
    the parts whose direction is not labelled."""
    out = []
    for a in dataset.annotations:
        direction = a.direction if a.direction is not None else (3 if wrong_unknown else 0)
        out.append(
            {
                "image_id": a.image_id,
                "category_id": a.category_id,
                "bbox": list(a.bbox),
                "score": 0.9,
                "direction": direction,
            }
        )
    return out


def test_evaluation_counts_direction_only_where_labelled(tmp_path: Path) -> None:
    dataset = make(tmp_path, SEVEN, directed=False)
    report = evaluate_report(dataset, results_for(dataset, wrong_unknown=True))
    m = report.metrics
    assert m["category"]["map50"] == pytest.approx(1.0)
    # the detections of parts without a labelled direction are neither right nor wrong
    assert m["category_direction"]["map50"] == pytest.approx(1.0)
    # every part is matched, with a direction label or without (14); direction counts 8
    assert m["direction_accuracy"] == 1.0 and report.matched == 14
    assert int(report.direction_confusion.sum()) == 8
    assert report.direction_labelled == 8 and report.ground_truth == 14
    assert set(m["per_class"]) >= {"coil", "coil0", "resistor3"}
    text = format_report(report)
    assert "direction labelled on 8 of 14 parts" in text
    assert "(a) category (7 classes)" in text and "(b) category x direction (28)" in text
    # a wrong direction where it is labelled still counts against (b) and (c)
    wrong = results_for(dataset)
    wrong[0]["direction"] = (wrong[0]["direction"] + 1) % 4
    m = evaluate_report(dataset, wrong).metrics
    assert m["direction_accuracy"] == pytest.approx(7 / 8)
    assert m["category_direction"]["map50"] < 1.0 and m["category"]["map50"] == pytest.approx(1.0)


def test_evaluation_without_any_direction(tmp_path: Path) -> None:
    dataset = make(tmp_path, ("resistor",))
    dataset.annotations = [
        replace(a, direction=None, angle=None, rbox=None) for a in dataset.annotations
    ]
    report = evaluate_report(dataset, results_for(dataset))
    assert report.metrics["category"]["map50"] == pytest.approx(1.0)
    # parts without a direction label are matched and counted all the same
    assert report.matched == report.ground_truth == 2
    assert "matched (IoU>=0.5, same category) 2" in format_report(report)
    assert report.metrics["direction_accuracy"] is None
    assert report.metrics["category_direction"]["map50"] is None
    assert "direction labelled on 0 of 2 parts" in format_report(report)
