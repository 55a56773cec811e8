"""Colours shared by overlays, the plot and the tables."""

from __future__ import annotations

from PySide6.QtGui import QColor

CATEGORY_COLORS: dict[str, QColor] = {
    "stabilivolt": QColor(255, 140, 0),
    "drcode": QColor(0, 200, 255),
    "inductance": QColor(230, 60, 230),
}
FALLBACK = QColor(255, 255, 0)
PATH_COLOR = QColor(255, 255, 80)
DONE_COLOR = QColor(140, 140, 140)
STATUS_COLORS: dict[str, QColor] = {
    "planned": QColor(0, 0, 0, 0),
    "picking": QColor(255, 230, 120),
    "picked": QColor(200, 230, 255),
    "done": QColor(170, 230, 170),
    "missed": QColor(255, 200, 140),
    "failed": QColor(255, 150, 150),
}


def category_color(name: str) -> QColor:
    return CATEGORY_COLORS.get(name, FALLBACK)
