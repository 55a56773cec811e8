"""Every label box of the image but the selected one, drawn by Qt's own items.

The outlines of all boxes that share a colour and a line style are one ``QGraphicsPathItem``;
each name is a ``QGraphicsSimpleTextItem`` kept at a fixed size on screen. No item here is a
Python subclass, so painting and measuring them never calls into Python: such a call waits for
the interpreter lock, which the camera's thread holds much of the time, and with hundreds of
boxes that waiting, not the drawing, would make the editor lag.
"""

from __future__ import annotations

import math

from PySide6.QtCore import QLineF, QPointF, Qt
from PySide6.QtGui import QBrush, QColor, QPainterPath, QPen, QPolygonF, QTransform
from PySide6.QtWidgets import (
    QGraphicsItem,
    QGraphicsPathItem,
    QGraphicsScene,
    QGraphicsSimpleTextItem,
)

from sorter_gui.domain.angles import direction_of_angle
from sorter_gui.teach.labels import LabelBox
from sorter_gui.vision.formats.rbox import RBox

#: a box's name and angle are written beside it once it is this long on screen
TEXT_MIN_SCREEN_PX = 70.0


def polygon(r: RBox) -> QPolygonF:
    """The corners in ``RBox.corners()`` order, closed."""
    a = math.radians(r.angle)
    ux, uy = math.cos(a), -math.sin(a)  # along the long side (image v points down)
    vx, vy = -uy, ux
    hw, hh = r.w / 2, r.h / 2
    return QPolygonF(
        [
            QPointF(r.cx + sx * hw * ux + sy * hh * vx, r.cy + sx * hw * uy + sy * hh * vy)
            for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1), (-1, -1))
        ]
    )


def axis(r: RBox, poly: QPolygonF) -> QLineF:
    return QLineF(QPointF(r.cx, r.cy), (poly[1] + poly[2]) / 2)


def caption(box: LabelBox, r: RBox) -> str:
    turn = "?" if not box.oriented else f"{r.angle:.0f}° d{direction_of_angle(r.angle)}"
    return f"{box.part} {turn}" + (" (pre-label)" if box.pending else "")


def outline_pen(box: LabelBox, color: QColor, width: float) -> QPen:
    pen = QPen(color, width)
    pen.setCosmetic(True)
    if box.pending or not box.oriented:
        pen.setStyle(Qt.PenStyle.DashLine)
    return pen


def caption_item(scene: QGraphicsScene, z: float) -> QGraphicsSimpleTextItem:
    item = QGraphicsSimpleTextItem()
    item.setFlag(QGraphicsItem.GraphicsItemFlag.ItemIgnoresTransformations)
    item.setTransform(QTransform.fromTranslate(0, -18))  # screen px above the box
    item.setZValue(z)
    scene.addItem(item)
    return item


class BoxLayer:
    def __init__(self, scene: QGraphicsScene) -> None:
        self.scene = scene
        self.boxes: dict[int, tuple[LabelBox, QColor]] = {}
        self.texts: dict[int, QGraphicsSimpleTextItem] = {}
        self.paths: dict[tuple[str, bool], QGraphicsPathItem] = {}
        self.hidden: int | None = None
        self._dirty: set[tuple[str, bool]] = set()
        self._px = 1.0

    @staticmethod
    def _group(box: LabelBox, color: QColor) -> tuple[str, bool]:
        return (color.name(), box.pending or not box.oriented)

    def put(self, box: LabelBox, color: QColor) -> None:
        if box.id in self.boxes:
            self._dirty.add(self._group(*self.boxes[box.id]))
        self.boxes[box.id] = (box, QColor(color))
        self._dirty.add(self._group(box, color))
        text = self.texts.get(box.id)
        if text is None:
            text = self.texts[box.id] = caption_item(self.scene, 1)
        text.setText(caption(box, box.rbox))
        text.setBrush(QBrush(color))
        text.setPos(polygon(box.rbox).boundingRect().topLeft())
        self._show_text(box.id)

    def remove(self, box_id: int) -> None:
        entry = self.boxes.pop(box_id, None)
        if entry is not None:
            self._dirty.add(self._group(*entry))
            self.scene.removeItem(self.texts.pop(box_id))

    def clear(self) -> None:
        for box_id in list(self.boxes):
            self.remove(box_id)
        self.hidden = None
        self.flush()

    def hide_box(self, box_id: int | None) -> None:
        for i in (self.hidden, box_id):
            if i in self.boxes:
                self._dirty.add(self._group(*self.boxes[i]))
        old, self.hidden = self.hidden, box_id
        for i in (old, box_id):
            if i in self.boxes:
                self._show_text(i)

    def set_px(self, px: float) -> None:
        """Scene units per screen pixel: which boxes are long enough on screen for a name."""
        self._px = px
        for box_id in self.boxes:
            self._show_text(box_id)

    def _show_text(self, box_id: int) -> None:
        box = self.boxes[box_id][0]
        on = box_id != self.hidden and box.rbox.w >= TEXT_MIN_SCREEN_PX * self._px
        self.texts[box_id].setVisible(on)

    def flush(self) -> None:
        """Redraw the outlines of the groups that changed."""
        for key in self._dirty:
            members = [
                b
                for i, (b, c) in self.boxes.items()
                if i != self.hidden and self._group(b, c) == key
            ]
            item = self.paths.get(key)
            if not members:
                if item is not None:
                    self.scene.removeItem(self.paths.pop(key))
                continue
            path = QPainterPath()
            for b in members:
                poly = polygon(b.rbox)
                path.addPolygon(poly)
                if b.oriented:
                    line = axis(b.rbox, poly)
                    path.moveTo(line.p1())
                    path.lineTo(line.p2())
            if item is None:
                item = self.paths[key] = QGraphicsPathItem()
                pen = QPen(QColor(key[0]), 2)
                pen.setCosmetic(True)
                if key[1]:
                    pen.setStyle(Qt.PenStyle.DashLine)
                item.setPen(pen)
                item.setZValue(1)
                self.scene.addItem(item)
            item.setPath(path)
        self._dirty.clear()
