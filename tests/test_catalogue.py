"""The parts catalogue at the bottom floor: names in order, colours, labels, checks."""

from __future__ import annotations

import pytest

from sorter_gui.domain.catalogue import (
    CATEGORY_RGB,
    PALETTE_RGB,
    PAPER_CATALOGUE,
    PAPER_PARTS,
    Catalogue,
    CatalogueError,
    check_catalogue,
    check_part_names,
)
from sorter_gui.vision.detection import CATEGORIES, Detection, Detector


def test_the_papers_catalogue_is_the_default() -> None:
    assert PAPER_PARTS == CATEGORIES == PAPER_CATALOGUE.names
    for name in PAPER_PARTS:
        assert PAPER_CATALOGUE.rgb(name) == CATEGORY_RGB[name]


def test_names_indices_labels_and_colours() -> None:
    cat = Catalogue.of(["resistor", "drcode", "led", "fuse"], colours={"fuse": (1, 2, 3)})
    assert cat.names == ("resistor", "drcode", "led", "fuse") and len(cat) == 4
    assert cat.index("led") == 2 and cat.name(0) == "resistor" and "led" in cat
    assert cat.label(2, 3) == "led3" and cat.label(0, None) == "resistor"
    assert cat.rgb("drcode") == CATEGORY_RGB["drcode"]  # the paper's part keeps its colour
    assert cat.rgb(3) == (1, 2, 3) and cat.bgr(3) == (3, 2, 1)
    assert cat.rgb(0) == PALETTE_RGB[0] and cat.rgb(2) == PALETTE_RGB[1]
    seven = Catalogue.of([f"p{i}" for i in range(7)])
    assert len({p.rgb for p in seven}) == 7  # distinct colours
    with pytest.raises(CatalogueError, match=r"'capacitor' is not in the catalogue \[resistor"):
        cat.index("capacitor")
    with pytest.raises(CatalogueError, match=r"index 4 is outside .* \(expected 0..3\)"):
        cat.name(4)


@pytest.mark.parametrize(
    ("names", "message"),
    [
        ((), "no parts"),
        (("a", "b", "a"), "a listed twice"),
        (("a", " b"), "surrounding spaces"),
        (("a", ""), "non-blank"),
        (("Nut", "nut"), "Nut, nut listed twice .*differ by more than case"),
        (("a", "b\tc"), "tabs"),
    ],
)
def test_bad_part_lists(names, message: str) -> None:
    with pytest.raises(CatalogueError, match=message):
        check_part_names(names)
    with pytest.raises(CatalogueError, match=message):
        Catalogue.of(names)


def test_check_catalogue_names_both_lists() -> None:
    assert check_catalogue(("a", "b", "c"), ("a", "b", "c")) == (0, 1, 2)
    assert check_catalogue(("a", "b", "c"), ("c", "a", "b")) == (1, 2, 0)
    with pytest.raises(CatalogueError) as info:
        check_catalogue(PAPER_PARTS, ("resistor", "drcode"), config="cell.toml [parts]")
    text = str(info.value)
    assert "[stabilivolt, drcode, inductance]" in text and "[resistor, drcode]" in text
    assert "the model lacks resistor" in text and "cell.toml [parts] lacks stabilivolt" in text


def test_a_detector_names_its_detections() -> None:
    class Fixed(Detector):
        part_names = ("resistor", "led")

        def detect(self, image):
            return [Detection((0, 0, 1, 1), 1, 2, 0.9)]

    det = Fixed()
    found = det.detect(None)[0]
    assert det.catalogue.label(found.category, found.direction) == "led2"
    assert found.label == "drcode2"  # Detection.label alone speaks the paper's catalogue
