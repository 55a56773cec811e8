"""The oriented-box editor's canvas: the frame at full resolution, its boxes, mouse and keys.

Mouse: drag on empty image draws a box; drag inside a box moves it; drag a selected box's
corner resizes it, its round handle rotates it; middle or right drag pans; the wheel zooms.
Keys: 1-9 the part (of the selected box, else of the next box drawn); ``[`` / ``]`` rotate by
5° (``{`` / ``}`` by 1°), R by 90°; arrows move by 1 px (Shift 10); Delete removes; Enter
accepts a pre-label; Tab selects the next box; F fits the image.

The view never changes the labels itself: it proposes each edit (``edit`` signal, the boxes
changed and a description) and the editor turns it into an undoable command.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import ClassVar

import numpy as np
from PySide6.QtCore import QEvent, QPoint, QPointF, QRectF, Qt, Signal
from PySide6.QtGui import QColor, QImage, QKeyEvent, QMouseEvent, QPainter, QPen, QPixmap
from PySide6.QtWidgets import (
    QGraphicsItem,
    QGraphicsPixmapItem,
    QGraphicsRectItem,
    QGraphicsScene,
    QGraphicsView,
    QWidget,
)

from sorter_gui.teach import box_geometry as geo
from sorter_gui.teach.labels import ImageLabels, LabelBox
from sorter_gui.vision.formats.rbox import RBox
from sorter_gui.widgets.style import FALLBACK
from sorter_gui.widgets.teach.box_item import BoxItem
from sorter_gui.widgets.teach.box_layer import BoxLayer

MIN_DRAW_SCREEN_PX = 4.0


@dataclass
class _Drag:
    kind: str  # "move", "rotate", "corner0".."corner3", "draw"
    start: QPointF
    box_id: int | None = None
    original: RBox | None = None


def image_pixmap(image: np.ndarray) -> QPixmap:
    h, w = image.shape[:2]
    data = np.ascontiguousarray(image)
    return QPixmap.fromImage(QImage(data.data, w, h, data.strides[0], QImage.Format.Format_BGR888))


class LabelView(QGraphicsView):
    edit = Signal(object, str)  # {box id: LabelBox or None}, what was done
    part_chosen = Signal(str)  # a number key with no box selected: the part of the next box
    selection_changed = Signal(object)  # box id or None
    message = Signal(str)
    page_key = Signal(str)  # "next", "previous", "complete", "accept all": the page's keys

    PAGE_KEYS: ClassVar[dict[Qt.Key, str]] = {
        Qt.Key.Key_PageDown: "next",
        Qt.Key.Key_PageUp: "previous",
        Qt.Key.Key_C: "complete",
        Qt.Key.Key_A: "accept all",
    }

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.setScene(QGraphicsScene(self))
        self.setTransformationAnchor(QGraphicsView.ViewportAnchor.AnchorUnderMouse)
        self.setViewportUpdateMode(QGraphicsView.ViewportUpdateMode.SmartViewportUpdate)
        self.setRenderHint(QPainter.RenderHint.SmoothPixmapTransform, False)
        self.setBackgroundBrush(Qt.GlobalColor.darkGray)
        self.setFocusPolicy(Qt.FocusPolicy.StrongFocus)
        self.setMouseTracking(True)
        # panned with the middle or right button: no scroll bars to change the fit as they come
        self.setHorizontalScrollBarPolicy(Qt.ScrollBarPolicy.ScrollBarAlwaysOff)
        self.setVerticalScrollBarPolicy(Qt.ScrollBarPolicy.ScrollBarAlwaysOff)
        self.pixmap_item = QGraphicsPixmapItem()
        # the frame drawn once at screen size, not scaled down from full size at every repaint
        self.pixmap_item.setCacheMode(QGraphicsItem.CacheMode.DeviceCoordinateCache)
        self.scene().addItem(self.pixmap_item)
        self.rubber = QGraphicsRectItem()
        pen = QPen(Qt.GlobalColor.white, 1, Qt.PenStyle.DashLine)
        pen.setCosmetic(True)
        self.rubber.setPen(pen)
        self.rubber.setZValue(5)
        self.rubber.hide()
        self.scene().addItem(self.rubber)
        self.layer = BoxLayer(self.scene())
        self.active: BoxItem | None = None  # the selected box, drawn on top with its handles
        self.boxes: dict[int, LabelBox] = {}
        self.labels: ImageLabels | None = None
        self.parts: list[str] = []
        self.colors: dict[str, QColor] = {}
        self.new_part: str | None = None
        self.selected: int | None = None
        self._drag: _Drag | None = None
        self._pan: QPoint | None = None
        self._size = (0, 0)
        self._user_zoomed = False

    # --- content ------------------------------------------------------------------------
    def set_parts(self, parts: list[str], colors: dict[str, QColor]) -> None:
        self.parts, self.colors = list(parts), dict(colors)
        if self.new_part not in self.parts:
            self.new_part = self.parts[0] if self.parts else None
        for box in self.boxes.values():
            self.layer.put(box, self._color(box.part))
        self.layer.flush()
        if self.active is not None:
            self.active.set_box(self.active.box, self._color(self.active.box.part))

    def _color(self, part: str) -> QColor:
        return self.colors.get(part, FALLBACK)

    def set_image(self, pixmap: QPixmap, labels: ImageLabels) -> None:
        self.pixmap_item.setPixmap(pixmap)
        w, h = pixmap.width(), pixmap.height()
        self._size = (w, h)
        self.scene().setSceneRect(QRectF(-200, -200, w + 400, h + 400))
        self.select(None)
        self.layer.clear()
        self.boxes = {}
        self.labels = None
        self.show_labels(labels)
        self.fit()

    def show_labels(self, labels: ImageLabels) -> None:
        """Bring the scene to ``labels``, touching only the boxes that changed."""
        self.labels = labels
        old, self.boxes = self.boxes, {b.id: b for b in labels.boxes}
        for box in labels.boxes:
            if old.get(box.id) != box:
                self.layer.put(box, self._color(box.part))
                if box.id == self.selected and self.active is not None:
                    self.active.set_box(box, self._color(box.part))
        for box_id in old.keys() - self.boxes.keys():
            self.layer.remove(box_id)
        if self.selected is not None and self.selected not in self.boxes:
            self.select(None)
        self.layer.flush()

    @property
    def px(self) -> float:
        scale = self.transform().m11()
        return 1.0 / scale if scale > 0 else 1.0

    def select(self, box_id: int | None) -> None:
        if self.active is not None:
            self.active.remove()
            self.active = None
        self.selected = box_id if box_id in self.boxes else None
        self.layer.hide_box(self.selected)
        self.layer.flush()
        if self.selected is not None:
            box = self.boxes[self.selected]
            self.active = BoxItem(self.scene(), box, self._color(box.part), self.px)
        self.selection_changed.emit(self.selected)

    def selected_box(self) -> LabelBox | None:
        return None if self.selected is None else self.boxes[self.selected]

    # --- zoom -----------------------------------------------------------------------------
    def fit(self) -> None:
        w, h = self._size
        if w and h:
            self.fitInView(QRectF(0, 0, w, h), Qt.AspectRatioMode.KeepAspectRatio)
            self._user_zoomed = False
            self._rescaled()

    def zoom(self, factor: float) -> None:
        self.scale(factor, factor)
        self._user_zoomed = True
        self._rescaled()

    def resizeEvent(self, event) -> None:
        super().resizeEvent(event)
        if not self._user_zoomed:
            self.fit()

    def _rescaled(self) -> None:
        self.layer.set_px(self.px)
        if self.active is not None:
            self.active.set_px(self.px)

    def wheelEvent(self, event) -> None:
        steps = event.angleDelta().y() / 120.0
        if steps:
            self.zoom(1.25**steps)
        event.accept()

    # --- proposing edits --------------------------------------------------------------------
    def _propose(self, box: LabelBox, rbox: RBox, what: str) -> None:
        w, h = self._size
        rbox = geo.moved(rbox, 0.0, 0.0, w, h)  # the centre stays on the image
        if rbox != box.rbox:
            self.edit.emit({box.id: replace(box, rbox=rbox, accepted=True)}, what)

    def _box_at(self, p: QPointF) -> int | None:
        hits = [
            (box.rbox.w * box.rbox.h, box_id)
            for box_id, box in self.boxes.items()
            if geo.contains(box.rbox, p.x(), p.y(), 2 * self.px)
        ]
        return min(hits)[1] if hits else None

    def mousePressEvent(self, event: QMouseEvent) -> None:
        if self.labels is None:
            return
        if event.button() in (Qt.MouseButton.MiddleButton, Qt.MouseButton.RightButton):
            self._pan = event.position().toPoint()
            return
        if event.button() != Qt.MouseButton.LeftButton:
            return
        self.setFocus()
        p = self.mapToScene(event.position().toPoint())
        if self.active is not None:
            handle = self.active.handle_at(p)
            if handle is not None:
                self._drag = _Drag(handle, p, self.selected, self.active.box.rbox)
                return
        hit = self._box_at(p)
        if hit is not None:
            if hit != self.selected:
                self.select(hit)
            self._drag = _Drag("move", p, hit, self.boxes[hit].rbox)
            return
        self.select(None)
        self._drag = _Drag("draw", p)
        self.rubber.setRect(QRectF(p, p))
        self.rubber.show()

    def mouseMoveEvent(self, event: QMouseEvent) -> None:
        if self._pan is not None:
            now = event.position().toPoint()
            delta = now - self._pan
            self._pan = now
            self.horizontalScrollBar().setValue(self.horizontalScrollBar().value() - delta.x())
            self.verticalScrollBar().setValue(self.verticalScrollBar().value() - delta.y())
            return
        drag = self._drag
        if drag is None:
            return
        p = self.mapToScene(event.position().toPoint())
        if drag.kind == "draw":
            self.rubber.setRect(QRectF(drag.start, p).normalized())
            return
        if self.active is not None:
            self.active.show_rbox(self._dragged(drag, p))

    def _dragged(self, drag: _Drag, p: QPointF) -> RBox:
        rbox = drag.original
        assert rbox is not None
        if drag.kind == "move":
            d = p - drag.start
            return geo.moved(rbox, d.x(), d.y(), *self._size)
        if drag.kind == "rotate":
            return geo.rotated_towards(rbox, p.x(), p.y())
        return geo.resized(rbox, int(drag.kind[-1]), p.x(), p.y())

    def mouseReleaseEvent(self, event: QMouseEvent) -> None:
        if self._pan is not None:
            self._pan = None
            return
        drag, self._drag = self._drag, None
        if drag is None or self.labels is None:
            return
        p = self.mapToScene(event.position().toPoint())
        if drag.kind == "draw":
            self.rubber.hide()
            self._finish_draw(drag.start, p)
            return
        box = self.boxes.get(drag.box_id)  # type: ignore[arg-type]
        if box is None or self.active is None:
            return
        rbox = self._dragged(drag, p)
        self.active.show_rbox(box.rbox)
        if rbox != drag.original:
            what = "move" if drag.kind == "move" else drag.kind.rstrip("0123")
            self._propose(box, rbox, f"{what} {box.part}")

    def _finish_draw(self, a: QPointF, b: QPointF) -> None:
        screen = abs(b.x() - a.x()) / self.px, abs(b.y() - a.y()) / self.px
        if min(screen) < MIN_DRAW_SCREEN_PX:
            return
        if self.new_part is None:
            self.message.emit("add a part to the catalogue first")
            return
        w, h = self._size
        x0, x1 = sorted((min(max(a.x(), 0), w), min(max(b.x(), 0), w)))
        y0, y1 = sorted((min(max(a.y(), 0), h), min(max(b.y(), 0), h)))
        box = LabelBox(self.labels.next_id, self.new_part, geo.drawn(x0, y0, x1, y1))  # type: ignore[union-attr]
        self.edit.emit({box.id: box}, f"draw {box.part}")

    # --- keys -------------------------------------------------------------------------------
    def event(self, event: QEvent) -> bool:
        # Tab selects the next box here instead of moving the keyboard focus
        if event.type() == QEvent.Type.KeyPress and event.key() in (  # type: ignore[attr-defined]
            Qt.Key.Key_Tab,
            Qt.Key.Key_Backtab,
        ):
            self.keyPressEvent(event)  # type: ignore[arg-type]
            return True
        return super().event(event)

    def keyPressEvent(self, event: QKeyEvent) -> None:
        key, mods = event.key(), event.modifiers()
        box = self.selected_box()
        shift = bool(mods & Qt.KeyboardModifier.ShiftModifier)
        if Qt.Key.Key_1 <= key <= Qt.Key.Key_9 and not mods & Qt.KeyboardModifier.ControlModifier:
            index = key - Qt.Key.Key_1
            if index < len(self.parts):
                part = self.parts[index]
                if box is not None and (box.part != part or box.pending):
                    self.edit.emit({box.id: replace(box, part=part, accepted=True)}, f"part {part}")
                self.new_part = part
                self.part_chosen.emit(part)
            return
        if key in (Qt.Key.Key_Tab, Qt.Key.Key_Backtab):
            self._cycle(-1 if key == Qt.Key.Key_Backtab or shift else 1)
            return
        if key == Qt.Key.Key_F:
            self.fit()
            return
        if key in self.PAGE_KEYS and not mods & Qt.KeyboardModifier.ControlModifier:
            self.page_key.emit(self.PAGE_KEYS[key])
            return
        if key in (Qt.Key.Key_Plus, Qt.Key.Key_Equal, Qt.Key.Key_Minus):
            self.zoom(0.8 if key == Qt.Key.Key_Minus else 1.25)
            return
        if box is None:
            super().keyPressEvent(event)
            return
        turns = {
            Qt.Key.Key_BracketLeft: 5.0,
            Qt.Key.Key_BracketRight: -5.0,
            Qt.Key.Key_BraceLeft: 1.0,
            Qt.Key.Key_BraceRight: -1.0,
            Qt.Key.Key_R: 90.0,
        }
        step = 10.0 if shift else 1.0
        moves = {
            Qt.Key.Key_Left: (-step, 0.0),
            Qt.Key.Key_Right: (step, 0.0),
            Qt.Key.Key_Up: (0.0, -step),
            Qt.Key.Key_Down: (0.0, step),
        }
        if key in turns:
            self._propose(box, geo.rotated_by(box.rbox, turns[key]), f"rotate {box.part}")
        elif key in moves:
            self._propose(box, geo.moved(box.rbox, *moves[key], *self._size), f"nudge {box.part}")
        elif key in (Qt.Key.Key_Delete, Qt.Key.Key_Backspace):
            self.edit.emit({box.id: None}, f"delete {box.part}")
        elif key in (Qt.Key.Key_Return, Qt.Key.Key_Enter):
            if box.pending:
                self.edit.emit({box.id: replace(box, accepted=True)}, f"accept {box.part}")
            self._cycle(1)
        else:
            super().keyPressEvent(event)

    def _cycle(self, step: int) -> None:
        ids = [b.id for b in self.labels.boxes] if self.labels else []
        if not ids:
            return
        at = ids.index(self.selected) if self.selected in ids else -1 if step > 0 else 0
        self.select(ids[(at + step) % len(ids)])
        if self.active is not None:
            self.ensureVisible(self.active.boundingRect(), 40, 40)
