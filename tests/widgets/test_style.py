"""One colour per part category, the same in the window and in the CLI's overlay images."""

from __future__ import annotations

from sorter_gui.domain.catalogue import CATEGORY_RGB
from sorter_gui.vision import draw
from sorter_gui.vision.detection import CATEGORIES
from sorter_gui.widgets import style


def test_the_window_and_the_overlay_images_agree_on_every_category_colour() -> None:
    assert set(CATEGORY_RGB) == set(CATEGORIES)
    for index, name in enumerate(CATEGORIES):
        gui = style.category_color(name).getRgb()[:3]
        b, g, r = draw.category_color(index)
        assert gui == (r, g, b) == CATEGORY_RGB[name], name


def test_categories_have_distinct_colours() -> None:
    assert len(set(CATEGORY_RGB.values())) == len(CATEGORY_RGB)


def test_colours_and_names_come_from_the_cells_catalogue(qapp):
    from PySide6.QtGui import QColor

    from sorter_gui.domain.catalogue import Catalogue
    from sorter_gui.widgets.overlays import DetectionLayer

    cat = Catalogue.of(["led", "drcode"], {"led": (1, 2, 3)})
    assert style.category_color("led", cat) == QColor(1, 2, 3)
    assert style.category_color("drcode", cat) == style.category_color("drcode")
    from sorter_gui.widgets.overlays import part_name

    layer = DetectionLayer()
    assert part_name(layer.catalogue, 0) == "stabilivolt"  # the paper's until the cell's are set
    layer.set_catalogue(cat)
    assert part_name(layer.catalogue, 0) == "led" and part_name(layer.catalogue, 5) == "part5"
