"""Hand-made label sources for the format tests: photos of drawn parts and what is on them.

Each source is written by the test with the tool's own conventions, worked out independently of
the reader (normalised YOLO corners, CVAT's clockwise rotation about the centre, Label Studio's
clockwise rotation about the top-left corner in percent...), from the one ground truth below.
"""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from sorter_gui.domain.angles import axial_difference, direction_of_angle
from sorter_gui.vision import dataset_cli
from sorter_gui.vision.dataset import CocoDataset

PHOTO_W, PHOTO_H = 1280, 720

#: (part, cx, cy, length, width, angle CCW on screen) on a 1280x720 photo
PARTS: tuple[tuple[str, float, float, float, float, float], ...] = (
    ("resistor", 200.0, 150.0, 180.0, 40.0, 0.0),
    ("capacitor", 520.0, 300.0, 150.0, 60.0, 30.0),
    ("resistor", 900.0, 200.0, 200.0, 50.0, 90.0),
    ("capacitor", 300.0, 520.0, 160.0, 55.0, 135.0),
    ("resistor", 1000.0, 550.0, 220.0, 45.0, 170.0),
)
NAMES = ("resistor", "capacitor")


def corners(cx: float, cy: float, length: float, width: float, angle: float) -> np.ndarray:
    """(4, 2) corners, computed here on their own: long axis (cos a, -sin a) in image
    coordinates (v points down)."""
    a = math.radians(angle)
    ux, uy = math.cos(a), -math.sin(a)
    vx, vy = math.sin(a), math.cos(a)
    return np.array(
        [
            (
                cx + sx * length / 2 * ux + sy * width / 2 * vx,
                cy + sx * length / 2 * uy + sy * width / 2 * vy,
            )
            for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))
        ]
    )


def extent(pts: np.ndarray) -> tuple[float, float, float, float]:
    x0, y0 = pts.min(axis=0)
    x1, y1 = pts.max(axis=0)
    return (float(x0), float(y0), float(x1 - x0), float(y1 - y0))


def write_photo(path: Path, parts=PARTS, size: tuple[int, int] = (PHOTO_W, PHOTO_H)) -> Path:
    """A photo-like image (noise on a grey table) with the parts filled in."""
    w, h = size
    rng = np.random.default_rng(len(str(path)))
    image = rng.integers(90, 130, size=(h, w, 3), dtype=np.uint8)
    for name, *geometry in parts:
        color = (40, 160, 230) if name == "resistor" else (200, 90, 40)
        cv2.fillPoly(image, [np.round(corners(*geometry)).astype(np.int32)], color)
    path.parent.mkdir(parents=True, exist_ok=True)
    assert cv2.imwrite(str(path), image)
    return path


def import_ok(source: Path, out: Path, *args: str) -> dict[str | None, CocoDataset]:
    """Run ``sorter-dataset import`` and ``check``; the datasets written (by split)."""
    code = dataset_cli.main(["import", str(source), "--out", str(out), *args])
    assert code == 0
    assert dataset_cli.main(["check", str(out)]) == 0
    if (out / "annotations.json").is_file():
        return {None: CocoDataset.load(out)}
    return {p.name: CocoDataset.load(p) for p in sorted(out.iterdir()) if p.is_dir()}


def import_fails(
    capsys: pytest.CaptureFixture[str], source: Path, out: Path, *args: str
) -> list[str]:
    """Run an import that must fail: exit 2, one line per problem, nothing written."""
    capsys.readouterr()
    assert dataset_cli.main(["import", str(source), "--out", str(out), *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("sorter-dataset: error: ") and "nothing written" in err[-1]
    assert "Traceback" not in "\n".join(err)
    assert not out.exists()
    assert not [p for p in out.parent.iterdir() if p.name.startswith(f".{out.name}.")]
    return err[:-1]


def labels_by_stem(dataset: CocoDataset) -> dict[str, list[dict]]:
    """Per image (by file stem), its labels as plain values, sorted by position."""
    out: dict[str, list[dict]] = {}
    by_image = dataset.annotations_by_image()
    for entry in dataset.images:
        items = []
        for a in by_image[entry.id]:
            items.append(
                {
                    "name": dataset.categories[a.category],
                    "bbox": np.array(a.bbox),
                    "direction": a.direction,
                    "angle": a.angle,
                    "rbox": a.rbox,
                    "difficult": a.difficult,
                }
            )
        items.sort(key=lambda d: (round(d["bbox"][0]), round(d["bbox"][1])))
        out[Path(entry.file_name).stem] = items
    return out


def assert_same_labels(
    a: CocoDataset, b: CocoDataset, *, px: float = 0.01, difficult: bool = True
) -> None:
    """The same images, parts, boxes, angles, directions and oriented boxes (and difficulty
    flags, unless ``difficult`` is False)."""
    assert a.categories == b.categories
    la, lb = labels_by_stem(a), labels_by_stem(b)
    assert la.keys() == lb.keys()
    for stem in la:
        assert len(la[stem]) == len(lb[stem]), stem
        for x, y in zip(la[stem], lb[stem], strict=True):
            assert x["name"] == y["name"]
            assert np.allclose(x["bbox"], y["bbox"], atol=px), (stem, x["bbox"], y["bbox"])
            assert x["direction"] == y["direction"]
            assert x["difficult"] == y["difficult"] or not difficult
            assert (x["angle"] is None) == (y["angle"] is None)
            if x["angle"] is not None:
                assert axial_difference(x["angle"], y["angle"]) < 0.01
            assert (x["rbox"] is None) == (y["rbox"] is None)
            if x["rbox"] is not None:
                assert x["rbox"].isclose(y["rbox"], px=px, deg=0.01), (x["rbox"], y["rbox"])


def assert_matches_truth(
    dataset: CocoDataset, parts=PARTS, *, oriented: bool = True, image: int = 0
) -> None:
    """Image ``image``'s labels are ``parts``: oriented boxes and directions, or (``oriented``
    False) their axis-aligned extents with no direction."""
    stem = Path(dataset.images[image].file_name).stem
    labels = labels_by_stem(dataset)[stem]

    def position(part: tuple) -> tuple[int, int]:
        x, y, _, _ = extent(corners(*part[1:]))
        return (round(x), round(y))

    truth = sorted(parts, key=position)
    assert len(labels) == len(truth), stem
    for got, (name, cx, cy, length, width, angle) in zip(labels, truth, strict=True):
        assert got["name"] == name
        assert np.allclose(got["bbox"], extent(corners(cx, cy, length, width, angle)), atol=0.01)
        if not oriented:
            assert got["direction"] is None and got["angle"] is None and got["rbox"] is None
            continue
        r = got["rbox"]
        assert r is not None
        assert (r.cx, r.cy) == pytest.approx((cx, cy), abs=0.01)
        assert (r.w, r.h) == pytest.approx((length, width), abs=0.01)
        assert axial_difference(r.angle, angle) < 0.01
        assert got["direction"] == direction_of_angle(angle)
