"""Colours shared by overlays, the plot and the tables. A part's colour comes from the cell's
catalogue (``[parts.<name>] colour`` or its default) where one is given."""

from __future__ import annotations

from PySide6.QtGui import QColor

from sorter_gui.domain.catalogue import CATEGORY_RGB, FALLBACK_RGB, Catalogue

CATEGORY_COLORS: dict[str, QColor] = {name: QColor(*rgb) for name, rgb in CATEGORY_RGB.items()}
FALLBACK = QColor(*FALLBACK_RGB)
PATH_COLOR = QColor(255, 255, 80)
DONE_COLOR = QColor(140, 140, 140)
STATUS_COLORS: dict[str, QColor] = {
    "planned": QColor(0, 0, 0, 0),
    "picking": QColor(255, 230, 120),
    "picked": QColor(200, 230, 255),
    "done": QColor(170, 230, 170),
    "missed": QColor(255, 200, 140),
    "failed": QColor(255, 150, 150),
    "interrupted": QColor(220, 190, 255),
    "aborted": QColor(210, 210, 210),
}


def category_color(name: str, catalogue: Catalogue | None = None) -> QColor:
    """The part's colour in ``catalogue`` when it holds the part, else the paper's parts' table,
    else the fallback."""
    if catalogue is not None and name in catalogue:
        return QColor(*catalogue.rgb(name))
    return CATEGORY_COLORS.get(name, FALLBACK)
