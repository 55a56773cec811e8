"""The live view's layer of what the job will not pick now: strangers (grey dashed outlines
labelled "obstacle": never picked) and deferred parts (orange dotted outlines labelled with why:
covered, blocked, stranger in the way, out of reach, missed), from the job's latest look."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from PySide6.QtCore import QPointF, Qt
from PySide6.QtGui import QColor, QPainter, QPolygonF
from PySide6.QtWidgets import QStyleOptionGraphicsItem, QWidget

from sorter_gui.cell.grasp_room import TableLook
from sorter_gui.widgets.overlays import _Layer, _pen

OBSTACLE_COLOR = QColor(190, 190, 190)
DEFERRED_COLOR = QColor(255, 160, 60)
OBSTACLE = "obstacle"


@dataclass(frozen=True)
class Marked:
    """One outline on the frame (pixels) and its label."""

    outline: tuple[tuple[float, float], ...]
    label: str
    obstacle: bool


def marks_of(look: TableLook) -> list[Marked]:
    """The strangers and the deferred parts of ``look``, as outlines with labels."""
    out = [Marked(_points(s.footprint_px), OBSTACLE, True) for s in look.strangers]
    out += [
        Marked(_points(p.footprint_px), f"{p.task.id}: {p.reason}", False) for p in look.deferred
    ]
    return out


def _points(poly: np.ndarray) -> tuple[tuple[float, float], ...]:
    return tuple((float(u), float(v)) for u, v in poly)


class RoomLayer(_Layer):
    """Draws :func:`marks_of` the job's latest look (one cached paint)."""

    def __init__(self) -> None:
        super().__init__()
        self.marks: list[Marked] = []
        self.setZValue(12)

    def on_job_looked(self, _round: int, _frame: object, look: TableLook) -> None:
        self.marks = marks_of(look)
        self.update()

    def paint(
        self, painter: QPainter, option: QStyleOptionGraphicsItem, widget: QWidget | None = None
    ) -> None:
        painter.setFont(self._font(painter, 11))
        for mark in self.marks:
            color = OBSTACLE_COLOR if mark.obstacle else DEFERRED_COLOR
            style = Qt.PenStyle.DashLine if mark.obstacle else Qt.PenStyle.DotLine
            painter.setPen(_pen(color, 2.0, style))
            painter.setBrush(Qt.BrushStyle.NoBrush)
            polygon = QPolygonF([QPointF(u, v) for u, v in mark.outline])
            painter.drawPolygon(polygon)
            top = min(mark.outline, key=lambda p: p[1])
            painter.drawText(QPointF(top[0], top[1] - 3 * self._px(painter)), mark.label)
