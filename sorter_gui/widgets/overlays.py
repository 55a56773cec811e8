"""Overlay layers of the live view, drawn in frame pixel coordinates.

Detections: box and part colour, direction arrow, a label with angle and score (placed so
that labels never overprint each other; details on hover). Plan (the paper's Fig. 9):
pick-order numbers and the dashed path start → pick → bin → next pick, bins as dashed boxes in
their part's colour where the calibration puts them, or, outside the image, as a tag at its
edge with an arrow pointing to them. Names and colours come from the cell's catalogue
(:meth:`set_catalogue`; the paper's parts until one is set).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from PySide6.QtCore import QLineF, QPointF, QRectF, Qt
from PySide6.QtGui import QBrush, QColor, QFont, QFontMetricsF, QPainter, QPainterPath, QPen
from PySide6.QtWidgets import QGraphicsItem, QStyleOptionGraphicsItem, QWidget

from sorter_gui.cell.job_events import PickOutcome, PlannedRound
from sorter_gui.cell.tasks import PickTask, direction_name
from sorter_gui.domain.catalogue import PAPER_CATALOGUE, Catalogue
from sorter_gui.domain.states import PickStatus
from sorter_gui.vision.detection import Detection
from sorter_gui.widgets.label_layout import place_labels
from sorter_gui.widgets.style import DONE_COLOR, PATH_COLOR, PLANNED, category_color


def _pen(color: QColor, width: float = 2.0, style: Qt.PenStyle = Qt.PenStyle.SolidLine) -> QPen:
    pen = QPen(color, width, style)
    pen.setCosmetic(True)  # width in screen pixels, whatever the zoom
    return pen


class _Layer(QGraphicsItem):
    """One overlay drawn by one ``paint``. Rendered once into a device-resolution cache and
    reused while new frames are drawn beneath it: it is only repainted when its content or the
    zoom changes (a full repaint per frame cost up to ~80 ms on a loaded 2-core machine)."""

    def __init__(self) -> None:
        super().__init__()
        self._frame = QRectF(0, 0, 1, 1)
        self._rect = QRectF(0, 0, 1, 1)
        self.catalogue: Catalogue = PAPER_CATALOGUE
        self.setCacheMode(QGraphicsItem.CacheMode.DeviceCoordinateCache)

    def set_catalogue(self, catalogue: Catalogue) -> None:
        """The parts ``Detection.category`` indexes, with their colours."""
        self.catalogue = catalogue
        self.update()

    def _update_bounds(self) -> None:
        margin = 0.08 * max(self._frame.width(), self._frame.height())  # labels, markers
        rect = QRectF(self._frame).adjusted(-margin, -margin, margin, margin)
        if rect != self._rect:
            self.prepareGeometryChange()
            self._rect = rect

    def set_frame_size(self, width: int, height: int) -> None:
        self._frame = QRectF(0, 0, width, height)
        self._update_bounds()

    def boundingRect(self) -> QRectF:
        return self._rect

    @staticmethod
    def _px(painter: QPainter) -> float:
        """Frame pixels per screen pixel at the current zoom (text and markers keep their
        on-screen size whatever the zoom)."""
        t = painter.worldTransform()
        scale = math.hypot(t.m11(), t.m12())
        return 1.0 / scale if scale > 0 else 1.0

    def _font(self, painter: QPainter, screen_px: float) -> QFont:
        font = QFont()
        font.setPixelSize(max(1, round(screen_px * self._px(painter))))
        font.setBold(True)
        return font


class _Group(QGraphicsItem):
    """A parent that draws nothing itself."""

    def __init__(self) -> None:
        super().__init__()
        self.setFlag(QGraphicsItem.GraphicsItemFlag.ItemHasNoContents, True)

    def boundingRect(self) -> QRectF:
        return QRectF()

    def paint(self, painter: QPainter, option: QStyleOptionGraphicsItem, widget=None) -> None:
        pass


class DetectionLabel(QGraphicsItem):
    """One detection's label: coloured text on a dark plate, a constant size on screen (the
    layer scales it with the zoom), the details as a tooltip."""

    FONT_PX = 11
    PAD = 2.0

    def __init__(self, parent: QGraphicsItem) -> None:
        super().__init__(parent)
        self.text = ""
        self.color = QColor()
        self._size = QRectF()
        self.setCacheMode(QGraphicsItem.CacheMode.DeviceCoordinateCache)

    @classmethod
    def font(cls) -> QFont:
        font = QFont()
        font.setPixelSize(cls.FONT_PX)
        font.setBold(True)
        return font

    def set_text(self, text: str, color: QColor, tooltip: str) -> None:
        if text != self.text or color != self.color:
            metrics = QFontMetricsF(self.font())
            self.prepareGeometryChange()
            self._size = QRectF(
                0, 0, metrics.horizontalAdvance(text) + 2 * self.PAD, metrics.height() + self.PAD
            )
            self.text, self.color = text, QColor(color)
            self.update()
        self.setToolTip(tooltip)

    def boundingRect(self) -> QRectF:
        return self._size

    def paint(
        self, painter: QPainter, option: QStyleOptionGraphicsItem, widget: QWidget | None = None
    ) -> None:
        painter.setPen(Qt.PenStyle.NoPen)
        painter.setBrush(QColor(0, 0, 0, 170))
        painter.drawRoundedRect(self._size, 3, 3)
        painter.setPen(self.color)
        painter.setFont(self.font())
        painter.drawText(self._size, Qt.AlignmentFlag.AlignCenter, self.text)


def part_name(catalogue: Catalogue, category: int) -> str:
    names = catalogue.names
    return names[category] if 0 <= category < len(names) else f"part{category}"


def detection_text(det: Detection, catalogue: Catalogue) -> tuple[str, str]:
    """A detection's label and its tooltip."""
    name = part_name(catalogue, det.category)
    x0, y0, x1, y1 = det.box_xyxy
    tooltip = (
        f"{name}, direction {direction_name(det.direction)}, angle {det.angle_deg:.1f}°"
        f" (confidence {det.angle_confidence:.2f}), score {det.score:.2f},"
        f" box {x0:.0f},{y0:.0f} – {x1:.0f},{y1:.0f} px"
    )
    return f"{name} {det.angle_deg:.0f}° {det.score:.2f}", tooltip


class DetectionLayer(_Layer):
    """Boxes and direction arrows (one cached paint); the labels are child items placed so that
    no two overlap (:func:`sorter_gui.widgets.label_layout.place_labels`), with a leader line
    when one had to move away from its box."""

    def __init__(self) -> None:
        super().__init__()
        self.detections: tuple[Detection, ...] = ()
        self.labels: list[DetectionLabel] = []  # the first len(detections) are in use
        # the labels' parent, added to the scene above the plan layer (the path and the order
        # numbers never cross a label)
        self.labels_item = _Group()
        self.labels_item.setZValue(30)
        self._leaders: list[QLineF] = []
        self._view_scale = 1.0  # frame pixels per screen pixel
        self.setZValue(10)

    def on_job_detected(self, _round: int, _frame: object, tasks: Sequence[PickTask]) -> None:
        self.set_detections([t.detection for t in tasks])

    def set_detections(self, detections: Sequence[Detection]) -> None:
        self.detections = tuple(detections)
        self._place_labels()
        self.update()

    def set_catalogue(self, catalogue: Catalogue) -> None:
        super().set_catalogue(catalogue)
        self._place_labels()  # the labels name the parts

    def set_frame_size(self, width: int, height: int) -> None:
        super().set_frame_size(width, height)
        self._place_labels()

    def set_view_scale(self, frame_px_per_screen_px: float) -> None:
        """The zoom changed: labels keep their size on screen, so they are placed again."""
        if frame_px_per_screen_px > 0 and frame_px_per_screen_px != self._view_scale:
            self._view_scale = frame_px_per_screen_px
            self._place_labels()
            self.update()

    def visible_labels(self) -> list[DetectionLabel]:
        return self.labels[: len(self.detections)]

    def _place_labels(self) -> None:
        while len(self.labels) < len(self.detections):
            self.labels.append(DetectionLabel(self.labels_item))
        s = self._view_scale
        for label, det in zip(self.labels, self.detections, strict=False):
            text, tooltip = detection_text(det, self.catalogue)
            name = part_name(self.catalogue, det.category)
            label.set_text(text, category_color(name, self.catalogue), tooltip)
            label.setScale(s)
            label.setVisible(True)
        for label in self.labels[len(self.detections) :]:
            label.setVisible(False)
        used = self.visible_labels()
        boxes = [tuple(float(v) for v in d.box_xyxy) for d in self.detections]
        sizes = [(lab.boundingRect().width() * s, lab.boundingRect().height() * s) for lab in used]
        f = self._frame
        bounds = (f.left(), f.top(), f.right(), f.bottom())
        places = place_labels(boxes, sizes, bounds, gap=2.0 * s)  # type: ignore[arg-type]
        self._leaders = []
        for label, (x, y, adjacent), box, (w, h) in zip(used, places, boxes, sizes, strict=True):
            label.setPos(x, y)
            if not adjacent:
                cx, cy = min(max(x + w / 2, box[0]), box[2]), min(max(y + h / 2, box[1]), box[3])
                end = QPointF(min(max(cx, x), x + w), min(max(cy, y), y + h))
                self._leaders.append(QLineF(QPointF(cx, cy), end))

    def paint(
        self, painter: QPainter, option: QStyleOptionGraphicsItem, widget: QWidget | None = None
    ) -> None:
        for det in self.detections:
            color = category_color(part_name(self.catalogue, det.category), self.catalogue)
            x0, y0, x1, y1 = det.box_xyxy
            painter.setPen(_pen(color, 2.0))
            painter.setBrush(Qt.BrushStyle.NoBrush)
            painter.drawRect(QRectF(x0, y0, x1 - x0, y1 - y0))
            cu, cv = det.center
            a = math.radians(det.angle_deg)
            half = 0.45 * max(x1 - x0, y1 - y0)
            dx, dy = math.cos(a) * half, -math.sin(a) * half  # CCW on screen, v down
            tail, head = QPointF(cu - dx, cv - dy), QPointF(cu + dx, cv + dy)
            painter.drawLine(QLineF(tail, head))
            self._arrow_head(painter, tail, head, color)
        painter.setPen(_pen(QColor(230, 230, 230), 1.0))
        for line in self._leaders:
            painter.drawLine(line)

    def _arrow_head(self, painter: QPainter, tail: QPointF, head: QPointF, color: QColor) -> None:
        line = QLineF(head, tail)
        size = max(6.0, line.length() * 0.25)
        left, right = QLineF(line), QLineF(line)
        left.setLength(size)
        right.setLength(size)
        left.setAngle(line.angle() + 25)
        right.setAngle(line.angle() - 25)
        painter.drawLine(left)
        painter.drawLine(right)


@dataclass(frozen=True)
class PlannedPick:
    """One pick of the plan in frame pixels: where the part is, the bin it goes to."""

    order: int
    part: str
    category: str
    pixel: tuple[float, float]
    bin_pixel: tuple[float, float]
    status: str = PLANNED


class PlanLayer(_Layer):
    """Bins, the path and the pick-order numbers. A bin (or the start) outside the image is
    drawn at the image's edge: a tag with an arrow pointing to where it really is, so the view
    can fit the image rather than the whole cell."""

    def __init__(self) -> None:
        super().__init__()
        self.picks: list[PlannedPick] = []
        self.start_pixel: tuple[float, float] | None = None
        self.bins: dict[str, tuple[float, float]] = {}  # where the calibration puts them
        self.bin_half_px = 40.0
        self.setZValue(20)

    def set_bins(self, bins: dict[str, tuple[float, float]], half_size_px: float) -> None:
        self.bins = dict(bins)
        self.bin_half_px = half_size_px
        self.update()

    def set_plan(self, start: tuple[float, float] | None, picks: Sequence[PlannedPick]) -> None:
        self.start_pixel = start
        self.picks = list(picks)
        self.update()

    def show_plan(self, plan: PlannedRound) -> None:
        """The job's plan, with the pixels it computed (no millimetres converted back here)."""
        picks = [
            PlannedPick(i + 1, t.id, t.category_name, t.pixel, bin_px)
            for i, (t, bin_px) in enumerate(zip(plan.ordered, plan.ordered_drops_px, strict=True))
        ]
        self.set_plan(plan.start_px, picks)

    def on_pick(self, outcome: PickOutcome) -> None:
        self.set_status(outcome.task.id, outcome.status)

    def set_status(self, part: str, status: str) -> None:
        for i, pick in enumerate(self.picks):
            if pick.part == part:
                self.picks[i] = PlannedPick(
                    pick.order, pick.part, pick.category, pick.pixel, pick.bin_pixel, status
                )
                self.update()
                return

    def outside(self, point: tuple[float, float]) -> bool:
        return not self._frame.contains(QPointF(*point))

    def edge_point(self, point: tuple[float, float], inset: float) -> tuple[float, float]:
        """``point``, or where it is drawn when outside the image: moved onto the image's
        border (``inset`` inside it) along the line from the image's centre."""
        if not self.outside(point):
            return point
        f = self._frame.adjusted(inset, inset, -inset, -inset)
        c = f.center()
        dx, dy = point[0] - c.x(), point[1] - c.y()
        t = min(
            (f.width() / 2) / abs(dx) if dx else math.inf,
            (f.height() / 2) / abs(dy) if dy else math.inf,
        )
        return (c.x() + t * dx, c.y() + t * dy)

    def paint(
        self, painter: QPainter, option: QStyleOptionGraphicsItem, widget: QWidget | None = None
    ) -> None:
        painter.setRenderHint(QPainter.RenderHint.Antialiasing, True)
        px = self._px(painter)
        font = self._font(painter, 13)
        painter.setFont(font)
        inset = 4 * px

        def anchor(point: tuple[float, float]) -> tuple[float, float]:
            return self.edge_point(point, inset)

        if self.picks:
            path = QPainterPath()
            path.moveTo(*anchor(self.start_pixel or self.picks[0].pixel))
            for pick in self.picks:
                path.lineTo(*pick.pixel)
                path.lineTo(*anchor(pick.bin_pixel))
            painter.setPen(_pen(PATH_COLOR, 1.5, Qt.PenStyle.DashLine))
            painter.setBrush(Qt.BrushStyle.NoBrush)
            painter.drawPath(path)
        h = self.bin_half_px
        for name, (u, v) in self.bins.items():
            color = category_color(name, self.catalogue)
            if self.outside((u, v)):
                self._edge_tag(painter, (u, v), anchor((u, v)), f"bin {name}", color, px)
                continue
            painter.setPen(_pen(color, 2.5, Qt.PenStyle.DashLine))
            painter.setBrush(Qt.BrushStyle.NoBrush)
            painter.drawRect(QRectF(u - h, v - h, 2 * h, 2 * h))
            painter.drawText(QPointF(u - h, v - h - 6 * px), f"bin {name}")
        if self.start_pixel is not None and self.picks and self.outside(self.start_pixel):
            self._edge_tag(
                painter, self.start_pixel, anchor(self.start_pixel), "start", PATH_COLOR, px
            )
        r = 10 * px
        for pick in self.picks:
            finished = pick.status in (PickStatus.DONE, PickStatus.PICKED)
            color = DONE_COLOR if finished else category_color(pick.category, self.catalogue)
            u, v = pick.pixel
            painter.setPen(_pen(QColor(0, 0, 0), 1.0))
            painter.setBrush(QBrush(color))
            painter.drawEllipse(QPointF(u, v), r, r)
            painter.drawText(
                QRectF(u - r, v - r, 2 * r, 2 * r), Qt.AlignmentFlag.AlignCenter, str(pick.order)
            )

    def _edge_tag(
        self,
        painter: QPainter,
        true: tuple[float, float],
        at: tuple[float, float],
        text: str,
        color: QColor,
        px: float,
    ) -> None:
        """An arrow at the image's edge pointing to ``true`` (outside), and a tag behind it."""
        dx, dy = true[0] - at[0], true[1] - at[1]
        norm = math.hypot(dx, dy) or 1.0
        ux, uy = dx / norm, dy / norm
        tip = QPointF(*at)
        length = 22 * px
        tail = QPointF(at[0] - ux * length, at[1] - uy * length)
        painter.setPen(_pen(color, 3.0))
        painter.drawLine(QLineF(tail, tip))
        wing = 8 * px
        for side in (1, -1):
            a = math.atan2(uy, ux) + math.pi + side * math.radians(30)
            painter.drawLine(
                QLineF(tip, QPointF(at[0] + wing * math.cos(a), at[1] + wing * math.sin(a)))
            )
        metrics = QFontMetricsF(painter.font())
        w = metrics.horizontalAdvance(text) + 8 * px
        hgt = metrics.height() + 4 * px
        cx = tail.x() - ux * (w / 2 + 2 * px)
        cy = tail.y() - uy * (hgt / 2 + 2 * px)
        f = self._frame
        cx = min(max(cx, f.left() + w / 2), f.right() - w / 2)
        cy = min(max(cy, f.top() + hgt / 2), f.bottom() - hgt / 2)
        rect = QRectF(cx - w / 2, cy - hgt / 2, w, hgt)
        painter.setPen(_pen(color, 2.0))
        painter.setBrush(QColor(0, 0, 0, 170))
        painter.drawRoundedRect(rect, 3 * px, 3 * px)
        painter.setPen(_pen(color, 1.0))
        painter.drawText(rect, Qt.AlignmentFlag.AlignCenter, text)
