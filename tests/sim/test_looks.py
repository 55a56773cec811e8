"""The renderer's parts by name: every look draws at its size, catalogues of any of them render
with labels that index the catalogue, distractors are drawn but never labelled."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sorter_gui.domain.catalogue import CatalogueError
from sorter_gui.sim.looks import (
    check_renderable,
    random_look,
    renderable_parts,
    sample_size,
    size_range_mm,
)
from sorter_gui.sim.render import image_axis_matrix, make_sprite, part_affine
from sorter_gui.sim.synth import synth_sample
from sorter_gui.sim.synth_dataset import write_synth_dataset
from sorter_gui.vision import dataset_cli
from sorter_gui.vision.dataset import CocoDataset
from sorter_gui.vision.detection import CATEGORIES

CLEAN = {"shadows": False, "blur": 0.0, "noise": 0.0, "max_overlap": 0.0, "touching": 0.0}
NEW = tuple(n for n in renderable_parts() if n not in CATEGORIES)


def test_the_renderer_knows_the_papers_parts_and_seven_more() -> None:
    assert renderable_parts()[:3] == CATEGORIES
    assert len(NEW) >= 7 and len(set(renderable_parts())) == len(renderable_parts())
    assert {"resistor", "led", "dip_ic", "to92_transistor"} <= set(NEW)


@pytest.mark.parametrize("name", renderable_parts())
def test_each_look_draws_at_its_size(name: str) -> None:
    (lmin, lmax), (wmin, wmax) = size_range_mm(name)
    assert wmin < lmax  # the long axis is the length
    for seed in range(3):
        rng = np.random.default_rng(seed)
        length, width = sample_size(name, rng)
        assert lmin - 1e-9 <= length <= lmax + 1e-9 and wmin - 1e-9 <= width <= wmax + 1e-9
        look = random_look(name, rng, length, width)
        assert look.kind == name and look.length_mm > look.width_mm
        scale = 8.0
        sprite = make_sprite(look, part_affine((200.0, 150.0), image_axis_matrix(0.0, scale)), None)
        x0, y0, x1, y1 = sprite.bbox_xyxy()
        # the drawn part spans its length and width (less the anti-aliased rim)
        assert look.length_mm * scale - 3 <= x1 - x0 <= look.length_mm * scale + 2, name
        assert look.width_mm * scale - 3 <= y1 - y0 <= look.width_mm * scale + 2, name
        centre = ((x0 + x1) / 2, (y0 + y1) / 2)
        assert abs(centre[0] - 200.5) <= 1.5 and abs(centre[1] - 150.5) <= 1.5, name


def test_unknown_looks_are_refused_naming_what_can_be_drawn() -> None:
    with pytest.raises(CatalogueError, match=r"cannot draw toaster; it draws the parts \[stab"):
        check_renderable(["resistor", "toaster"])
    with pytest.raises(CatalogueError):
        random_look("toaster", np.random.default_rng(0))
    with pytest.raises(ValueError, match="unknown part category 99"):
        random_look(99, np.random.default_rng(0))
    assert check_renderable(["led", "fuse"]) == ("led", "fuse")


def _diff_box(a: np.ndarray, b: np.ndarray) -> tuple[int, int, int, int]:
    ys, xs = np.nonzero(np.abs(a.astype(int) - b.astype(int)).max(axis=2) > 12)
    return (xs.min(), ys.min(), xs.max() + 1, ys.max() + 1)


@pytest.mark.parametrize("name", NEW)
def test_a_new_parts_label_is_where_it_was_drawn(name: str) -> None:
    for seed in (1, 2):
        img, labels = synth_sample(seed, 640, 512, parts=1, catalogue=(name,), **CLEAN)
        empty, _ = synth_sample(seed, 640, 512, parts=0, catalogue=(name,), **CLEAN)
        assert len(labels) == 1 and labels[0].category == 0
        x0, y0, x1, y1 = _diff_box(img, empty)
        bx, by, bw, bh = labels[0].bbox_xywh
        assert abs(bx - x0) <= 2 and abs(by - y0) <= 2, name
        assert abs(bx + bw - x1) <= 2 and abs(by + bh - y1) <= 2, name


def test_labels_index_the_catalogue() -> None:
    names = ("led", "resistor", "drcode")
    seen = set()
    for seed in range(4):
        _, labels = synth_sample(seed, 640, 512, catalogue=names)
        seen |= {lab.category for lab in labels}
    assert seen == {0, 1, 2}
    _, labels = synth_sample(0, 640, 512, catalogue=names, categories=(1,))
    assert labels and {lab.category for lab in labels} == {1}
    # the default is the paper's catalogue, drawn exactly as when it is named
    a, la = synth_sample(3, 640, 512)
    b, lb = synth_sample(3, 640, 512, catalogue=CATEGORIES)
    assert np.array_equal(a, b) and la == lb
    with pytest.raises(ValueError, match=r"indices 0..2 of the catalogue \[led, resistor"):
        synth_sample(0, catalogue=names, categories=(3,))


def test_distractors_are_drawn_but_never_labelled() -> None:
    clutter = ("dip_ic", "fuse", "stabilivolt")
    img, labels = synth_sample(4, 640, 512, parts=0, distractors=clutter, distractor_count=3,
                               catalogue=("resistor",), **CLEAN)  # fmt: skip
    empty, _ = synth_sample(4, 640, 512, parts=0, catalogue=("resistor",), **CLEAN)
    assert labels == []
    assert (np.abs(img.astype(int) - empty.astype(int)).max(axis=2) > 12).sum() > 500
    _, labels = synth_sample(4, 640, 512, parts=5, distractors=clutter, catalogue=("resistor",))
    assert labels and all(lab.category == 0 for lab in labels)
    with pytest.raises(CatalogueError, match="distractors resistor are parts of the catalogue"):
        synth_sample(0, catalogue=("resistor", "led"), distractors=("resistor",))
    with pytest.raises(CatalogueError, match="cannot draw gremlin"):
        synth_sample(0, distractors=("gremlin",))


def test_a_synthetic_dataset_records_its_parts(tmp_path, capsys) -> None:
    names = ("resistor", "ceramic_capacitor", "led")
    ds = write_synth_dataset(tmp_path / "a", 2, 3, 320, 256, workers=1, catalogue=names,
                             distractors=("fuse",))  # fmt: skip
    loaded = CocoDataset.load(tmp_path / "a")
    assert ds.categories == loaded.categories == names
    assert loaded.info["options"]["distractors"] == ["fuse"]
    assert {a.category for a in loaded.annotations} <= {0, 1, 2}
    out = tmp_path / "b"
    args = ["synth", "--images", "2", "--out", str(out), "--width", "320", "--height", "256"]
    assert dataset_cli.main([*args, "--workers", "1", "--parts", *names]) == 0
    doc = json.loads((out / "annotations.json").read_text())
    assert [c["name"] for c in doc["categories"]] == list(names)
    capsys.readouterr()
    bad = tmp_path / "c"
    assert dataset_cli.main(["synth", "--images", "1", "--out", str(bad), "--parts", "gizmo"]) == 2
    err = capsys.readouterr().err.strip()
    assert "cannot draw gizmo" in err and "\n" not in err
    assert not (bad / "annotations.json").exists()
