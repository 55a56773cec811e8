"""Colours shared by overlays, the plot and the tables. A part's colour comes from the cell's
catalogue (``[parts.<name>] colour`` or its default) where one is given."""

from __future__ import annotations

from PySide6.QtGui import QColor

from sorter_gui.domain.catalogue import CATEGORY_RGB, FALLBACK_RGB, Catalogue
from sorter_gui.domain.states import PickStatus

CATEGORY_COLORS: dict[str, QColor] = {name: QColor(*rgb) for name, rgb in CATEGORY_RGB.items()}
FALLBACK = QColor(*FALLBACK_RGB)
PATH_COLOR = QColor(255, 255, 80)
DONE_COLOR = QColor(140, 140, 140)
PLANNED = "planned"  # a pick not tried yet (shown in the tables; not a recorded status)
STATUS_COLORS: dict[str, QColor] = {
    PLANNED: QColor(0, 0, 0, 0),
    PickStatus.PICKING: QColor(255, 230, 120),
    PickStatus.PICKED: QColor(200, 230, 255),
    PickStatus.DONE: QColor(170, 230, 170),
    PickStatus.MISSED: QColor(255, 200, 140),
    PickStatus.FAILED: QColor(255, 150, 150),
    PickStatus.INTERRUPTED: QColor(220, 190, 255),
    PickStatus.ABORTED: QColor(210, 210, 210),
}


def category_color(name: str, catalogue: Catalogue | None = None) -> QColor:
    """The part's colour in ``catalogue`` when it holds the part, else the paper's parts' table,
    else the fallback."""
    if catalogue is not None and name in catalogue:
        return QColor(*catalogue.rgb(name))
    return CATEGORY_COLORS.get(name, FALLBACK)
