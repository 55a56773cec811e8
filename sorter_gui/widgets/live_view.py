"""The live camera view: a QGraphicsView (no OpenGL) with zoom, pan and overlay layers.

Previews arrive by signal and only the newest is kept; a repaint timer shows it, so frames that
come faster than the screen can take are dropped here, never queued.
"""

from __future__ import annotations

from collections.abc import Sequence

from PySide6.QtCore import QRectF, Qt, QTimer, Slot
from PySide6.QtGui import QImage, QPainter, QPixmap, QPixmapCache, QWheelEvent
from PySide6.QtWidgets import QGraphicsPixmapItem, QGraphicsScene, QGraphicsView, QWidget

from sorter_gui.cell.frames import Preview, RateMeter
from sorter_gui.cell.job_events import PickOutcome, PlannedRound
from sorter_gui.cell.tasks import PickTask
from sorter_gui.vision.detection import Detection
from sorter_gui.widgets.overlays import DetectionLayer, PlanLayer
from sorter_gui.widgets.room_overlay import RoomLayer


class LiveView(QGraphicsView):
    def __init__(self, parent: QWidget | None = None, repaint_interval_ms: int = 15) -> None:
        super().__init__(parent)
        self.setScene(QGraphicsScene(self))
        self.setRenderHint(QPainter.RenderHint.SmoothPixmapTransform, False)
        self.setDragMode(QGraphicsView.DragMode.ScrollHandDrag)
        self.setTransformationAnchor(QGraphicsView.ViewportAnchor.AnchorUnderMouse)
        self.setViewportUpdateMode(QGraphicsView.ViewportUpdateMode.MinimalViewportUpdate)
        self.setBackgroundBrush(Qt.GlobalColor.darkGray)
        self.pixmap_item = QGraphicsPixmapItem()
        self.pixmap_item.setTransformationMode(Qt.TransformationMode.FastTransformation)
        self.scene().addItem(self.pixmap_item)
        self.detection_layer = DetectionLayer()
        self.plan_layer = PlanLayer()
        self.room_layer = RoomLayer()
        self.scene().addItem(self.room_layer)
        self.scene().addItem(self.detection_layer)
        self.scene().addItem(self.detection_layer.labels_item)
        self.scene().addItem(self.plan_layer)
        self._reserve_layer_caches()
        self._pending: Preview | None = None
        self._frame_size: tuple[int, int] | None = None
        self._user_zoomed = False
        self.frames_shown = 0
        self.live_detections_shown = 0  # live detection results handed to the overlay
        self.last_frame_id = -1
        self.meter = RateMeter()
        self._timer = QTimer(self)
        self._timer.setTimerType(Qt.TimerType.PreciseTimer)
        self._timer.timeout.connect(self._show_pending)
        self._timer.start(repaint_interval_ms)

    @Slot(object)
    def set_preview(self, preview: Preview) -> None:
        """Keep only the newest preview; the repaint timer shows it."""
        self._pending = preview

    def stop(self) -> None:
        self._timer.stop()

    def show_live_detections(self, detections: Sequence[Detection]) -> None:
        """The live detector's latest result onto the overlay (repainted with the view)."""
        self.detection_layer.set_detections(detections)
        self.live_detections_shown += 1

    # the job's events (slots of this QObject, so Qt queues them to the GUI thread)

    @Slot(int, object, object)
    def on_job_detected(self, round: int, frame: object, tasks: Sequence[PickTask]) -> None:
        self.detection_layer.on_job_detected(round, frame, tasks)

    @Slot(int, object, object)
    def on_job_looked(self, round: int, frame: object, look: object) -> None:
        self.room_layer.on_job_looked(round, frame, look)  # type: ignore[arg-type]

    @Slot(object)
    def on_job_planned(self, plan: PlannedRound) -> None:
        self.plan_layer.show_plan(plan)

    @Slot(object)
    def on_pick(self, outcome: PickOutcome) -> None:
        self.plan_layer.on_pick(outcome)

    @Slot()
    def _show_pending(self) -> None:
        preview, self._pending = self._pending, None
        if preview is None:
            return
        img = preview.image
        h, w = img.shape[:2]
        qimage = QImage(img.data, w, h, img.strides[0], QImage.Format.Format_BGR888)
        self.pixmap_item.setPixmap(QPixmap.fromImage(qimage))  # copies: img may go
        self.pixmap_item.setScale(1.0 / preview.scale)
        size = (preview.frame_width, preview.frame_height)
        if size != self._frame_size:
            self._frame_size = size
            self.detection_layer.set_frame_size(*size)
            self.plan_layer.set_frame_size(*size)
            self.room_layer.set_frame_size(*size)
            self.fit()
        self.frames_shown += 1
        self.last_frame_id = preview.frame_id
        self.meter.tick()

    @property
    def display_fps(self) -> float:
        return self.meter.rate()

    @property
    def frame_size(self) -> tuple[int, int] | None:
        """(width, height) of the camera frames shown, in frame pixels; None before the first."""
        return self._frame_size

    def fit(self) -> None:
        """Fit the camera image into the view (undoes zoom and pan). Bins outside the image
        are drawn at its edge, so they never shrink the image."""
        if self._frame_size is None:
            return
        w, h = self._frame_size
        rect = QRectF(0, 0, w, h)
        self.setSceneRect(rect)
        self.fitInView(rect, Qt.AspectRatioMode.KeepAspectRatio)
        self._user_zoomed = False
        self._scale_changed()

    def zoom(self, factor: float) -> None:
        self.scale(factor, factor)
        self._user_zoomed = True
        self._scale_changed()

    def _scale_changed(self) -> None:
        scale = self.transform().m11()
        if scale > 0:
            self.detection_layer.set_view_scale(1.0 / scale)

    def wheelEvent(self, event: QWheelEvent) -> None:
        steps = event.angleDelta().y() / 120.0
        if steps:
            self.zoom(1.25**steps)
        event.accept()

    def mouseDoubleClickEvent(self, event) -> None:
        self.fit()

    def resizeEvent(self, event) -> None:
        super().resizeEvent(event)
        self._reserve_layer_caches()
        if not self._user_zoomed:
            self.fit()

    def _reserve_layer_caches(self) -> None:
        """Make Qt's pixmap cache (10 MB by default, shared by the application) hold twice
        what the overlay layers' device caches take at the viewport's size (the rest: the
        labels' caches and the window's other pixmaps). Too small, the layers evict each other
        and all of them are painted again with every frame: three layers at 1000x800 px are
        9.4 MB, and the window spent ~40 % of its GUI thread repainting them during a job
        (benchmarks/gui.py, hostile table)."""
        layers = (self.detection_layer, self.plan_layer, self.room_layer)
        size = self.viewport().size()
        needed = 2 * len(layers) * (size.width() * size.height() * 4 // 1024)
        if QPixmapCache.cacheLimit() < needed:
            QPixmapCache.setCacheLimit(needed)
