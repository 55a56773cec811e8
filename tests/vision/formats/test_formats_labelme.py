"""labelme JSON: rectangles, polygons, rotated rectangles, embedded images, bad files."""

from __future__ import annotations

import base64
import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest
from format_helpers import (
    PARTS,
    assert_same_labels,
    corners,
    extent,
    import_fails,
    import_ok,
    write_photo,
)

from sorter_gui.domain.angles import axial_difference
from sorter_gui.vision import dataset_cli
from sorter_gui.vision.formats.detect import detect_format

LEAD = 30.0  # how far the leads of the outlined part reach past its body


def outline_with_leads(cx, cy, length, width, angle) -> np.ndarray:
    """A body outline plus the tips of its two leads along the axis (a hexagon)."""
    a = math.radians(angle)
    u = np.array([math.cos(a), -math.sin(a)])
    body = corners(cx, cy, length, width, angle)
    tips = [np.array([cx, cy]) + s * (length / 2 + LEAD) * u for s in (-1, 1)]
    return np.array([body[0], body[1], tips[1], body[2], body[3], tips[0]])


def shape(label: str, kind: str, points) -> dict:
    return {"label": label, "points": np.asarray(points).tolist(), "shape_type": kind, "flags": {}}


def labelme_doc(image_path: str, shapes: list, size=(1280, 720), data: str | None = None) -> str:
    doc = {
        "version": "5.4.1",
        "flags": {},
        "shapes": shapes,
        "imagePath": image_path,
        "imageData": data,
        "imageWidth": size[0],
        "imageHeight": size[1],
    }
    return json.dumps(doc, indent=2)


def write_labelme(root: Path) -> Path:
    write_photo(root / "images" / "scene.jpg")
    r0 = corners(*PARTS[0][1:])
    shapes = [
        shape("resistor", "rectangle", [r0.max(axis=0), r0.min(axis=0)]),  # corners reversed
        shape("capacitor", "polygon", corners(*PARTS[1][1:])[[3, 2, 1, 0]]),
        shape("resistor", "rotation", corners(*PARTS[2][1:])),
        shape("capacitor", "polygon", outline_with_leads(*PARTS[3][1:])),
        shape("resistor", "point", [[10, 10]]),
    ]
    (root / "labels").mkdir(parents=True)
    # written on Windows: a relative path with backslashes
    (root / "labels" / "scene.json").write_text(labelme_doc("..\\images\\scene.jpg", shapes))
    # a second image only embedded in its JSON
    small = ("resistor", 300.0, 200.0, 220.0, 45.0, 170.0)
    image = write_photo(root / "tmp" / "embedded.png", parts=[small], size=(640, 480))
    data = base64.b64encode(image.read_bytes()).decode()
    image.unlink()
    doc = labelme_doc(
        "embedded.png", [shape("resistor", "polygon", corners(*small[1:]))], (640, 480), data
    )
    (root / "labels" / "embedded.json").write_text(doc)
    return root


def test_labelme_shapes(tmp_path: Path, capsys) -> None:
    root = write_labelme(tmp_path / "lm")
    assert detect_format(root) == "labelme"
    (dataset,) = import_ok(root, tmp_path / "out").values()
    assert "skipped shapes that are not boxes or outlines: 1 point" in capsys.readouterr().err
    assert dataset.categories == ("capacitor", "resistor")
    scene = next(e for e in dataset.images if "scene" in e.file_name)
    anns = sorted(dataset.annotations_for(scene.id), key=lambda a: a.bbox[0])
    by_name = {
        round(a.bbox[0]): a for a in anns
    }  # x of each part's box: 110 (0), ~380 (1), 875 (2), ~200 (3)
    rect = anns[0]
    assert rect.bbox == pytest.approx(extent(corners(*PARTS[0][1:])), abs=0.01)
    assert rect.direction is None and rect.rbox is None  # a rectangle carries no direction
    for part, kind in ((PARTS[1], "polygon"), (PARTS[2], "rotation")):
        a = min(anns, key=lambda a, p=part: abs(a.rbox.cx - p[1]) if a.rbox else 1e9)
        assert a.rbox.isclose(type(a.rbox).make(*part[1:]), px=0.01, deg=0.01), kind
        assert a.bbox == pytest.approx(extent(corners(*part[1:])), abs=0.01)
    outlined = min(anns, key=lambda a: abs(a.rbox.cx - PARTS[3][1]) if a.rbox else 1e9)
    # the minimum-area rectangle runs along the part, leads included; the box is the outline's
    assert axial_difference(outlined.angle, PARTS[3][5]) < 0.01 and outlined.direction == 3
    assert outlined.rbox.w == pytest.approx(PARTS[3][3] + 2 * LEAD, abs=0.01)
    assert outlined.bbox == pytest.approx(extent(outline_with_leads(*PARTS[3][1:])), abs=0.01)
    assert len(by_name) == 4
    embedded = next(e for e in dataset.images if "embedded" in e.file_name)
    assert (embedded.width, embedded.height) == (640, 480)
    assert dataset.read_image(embedded).shape == (480, 640, 3)


def test_labelme_round_trips_through_coco_and_yolo_obb(tmp_path: Path) -> None:
    (first,) = import_ok(write_labelme(tmp_path / "lm"), tmp_path / "a").values()
    args = ["export", str(tmp_path / "a"), "--format", "coco", "--out", str(tmp_path / "c")]
    assert dataset_cli.main(args) == 0
    (second,) = import_ok(tmp_path / "c", tmp_path / "b").values()
    assert_same_labels(first, second)
    args = ["export", str(tmp_path / "a"), "--format", "yolo-obb", "--out", str(tmp_path / "y")]
    assert dataset_cli.main(args) == 0
    # one dataset becomes the train split (val points at it too: Ultralytics needs a val)
    third = import_ok(tmp_path / "y", tmp_path / "t")["train"]
    for a, b in zip(first.annotations, third.annotations, strict=True):
        if a.rbox is not None:  # the oriented box itself survives
            assert a.rbox.isclose(b.rbox, px=0.01, deg=0.01)
            assert a.direction == b.direction


def test_bad_labelme_files(tmp_path: Path, capsys) -> None:
    root = tmp_path / "lm"
    write_photo(root / "a.jpg")
    good = shape("resistor", "polygon", corners(*PARTS[1][1:]))
    (root / "broken.json").write_text('{\n  "shapes": [\n    {"label": "x",}\n  ]\n}\n')
    (root / "short.json").write_text(
        labelme_doc("a.jpg", [good, shape("resistor", "polygon", [[1, 1], [5, 5]])])
    )
    (root / "size.json").write_text(labelme_doc("a.jpg", [good], size=(1920, 1080)))
    (root / "gone.json").write_text(labelme_doc("missing.jpg", [good]))
    (root / "out.json").write_text(
        labelme_doc("a.jpg", [shape("resistor", "rectangle", [[1200, 600], [1300, 700]])])
    )
    problems = import_fails(capsys, root, tmp_path / "out", "--format", "labelme")
    text = "\n".join(problems)
    assert f"{root / 'broken.json'}:3: not valid JSON" in text
    # the short polygon is the second shape: its line in the file
    lines = (root / "short.json").read_text().splitlines()
    line = [i for i, s in enumerate(lines, 1) if s.strip() == "{"][2]
    assert f"{root / 'short.json'}:{line}: shapes[1] (polygon) needs 'points'" in text
    assert f"{root / 'size.json'}:1: imageWidth x imageHeight 1920x1080 but the image is" in text
    assert f"{root / 'gone.json'}:1: missing image missing.jpg" in text
    line = (root / "out.json").read_text().splitlines().index("    {") + 1
    assert f"{root / 'out.json'}:{line}: label outside the 1280x720 image" in text
    assert len(problems) == 5
    assert cv2.imread(str(root / "a.jpg")) is not None  # the source is untouched
