"""The teach catalogue: edits, refusals, its TOML file, and where it comes from."""

from __future__ import annotations

import pytest

from sorter_gui.domain.catalogue import CatalogueError
from sorter_gui.teach.catalogue import TeachCatalogue
from sorter_gui.teach.catalogue_source import ProjectCatalogue, catalogue_source


def test_edits_return_new_catalogues_and_refuse_clearly():
    cat = TeachCatalogue.of(["drcode"], {"drcode": (200.0, 0.0, -20.0)})
    assert cat.part("drcode").rgb == (0, 200, 255)  # the shared colour table's
    cat2 = cat.added("resistor").added("led", (1, 2, 3))
    assert cat.names == ("drcode",) and cat2.names == ("drcode", "resistor", "led")
    assert cat2.part("resistor").rgb not in {cat2.part("drcode").rgb, (1, 2, 3)}
    assert cat2.without_bin() == ["resistor", "led"]
    cat3 = (
        cat2.renamed("led", "diode").with_bin("diode", (150, 150)).with_colour("diode", (9, 9, 9))
    )
    assert cat3.part("diode").bin_mm == (150.0, 150.0, -20.0)
    assert cat3.part("diode").rgb == (9, 9, 9)
    assert cat3.removed("resistor").names == ("drcode", "diode")
    for bad, match in (
        (lambda: cat2.added("drcode"), "already"),
        (lambda: cat2.added("DrCode"), "already .*differ by more than case"),
        (lambda: cat2.added(" x"), "space"),
        (lambda: cat2.added(""), "non-blank"),
        (lambda: cat2.renamed("led", "drcode"), "already exists"),
        (lambda: cat2.removed("nothing"), "no part 'nothing'"),
        (lambda: cat2.with_bin("led", ("a", 1)), "millimetres"),
        (lambda: cat2.with_colour("led", (0, 0, 300)), "0..255"),
    ):
        with pytest.raises(CatalogueError, match=match):
            bad()


def test_toml_round_trip_and_bad_files(tmp_path):
    cat = TeachCatalogue.of(["a b", "c"], {"c": (180.0, -190.5, -25.0)})
    path = cat.save(tmp_path / "catalogue.toml")
    assert TeachCatalogue.load(path) == cat
    assert "[[parts]]" in path.read_text()
    for text, match in (
        ("parts = 3", "expected a list"),
        ('[[parts]]\nname = "x"\ncolour = "red"', "#rrggbb"),
        ('[[parts]]\nname = "x"\ncolour = "#ffffff"\nbin = [1]', r"parts\[0\].bin"),
        ('[[parts]]\nname = "x"\ncolour = "#ffffff"\nsize = 3', "unknown key"),
        (
            '[[parts]]\nname = "x"\ncolour = "#ffffff"\n[[parts]]\nname = "x"\ncolour = "#000000"',
            "twice",
        ),
        ("[[parts", "TOML"),
    ):
        path.write_text(text)
        with pytest.raises(CatalogueError, match=match) as info:
            TeachCatalogue.load(path)
        assert str(path) in str(info.value)


def test_the_project_catalogue_starts_from_the_cell_and_saves(tmp_path):
    source = catalogue_source(tmp_path / "catalogue.toml", {"drcode": (1.0, 2.0, 3.0)})
    assert isinstance(source, ProjectCatalogue)
    seeded = source.load()
    assert seeded.names == ("drcode",) and seeded.part("drcode").bin_mm == (1.0, 2.0, 3.0)
    assert not (tmp_path / "catalogue.toml").exists()  # written on the first save only
    source.save(seeded.added("led"))
    assert source.load().names == ("drcode", "led")
