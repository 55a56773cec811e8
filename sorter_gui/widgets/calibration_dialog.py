"""The camera-to-arm calibration dialog.

    CalibrationDialog(session_or_services, parent=None)

``session_or_services`` is a :class:`~sorter_gui.cell.calibration_session.CalibrationSession`,
or the running cell's ``CellServices`` (the dialog then makes the session with
``calibration_apply.session_for_cell`` and closes it when the dialog closes). Non-modal;
``open()`` it.

Workflow: jog the arm (or press "Visit grid" to let it visit a 3 x 3 grid) and, for each place,
press "Capture marker" (the marker at the tool tip is found automatically) or click the tool tip
in the live view. Residuals show per point in the table and as arrows on the image (scaled up
so that a fraction of a pixel is visible). In test mode a click moves the arm above the clicked
pixel through the current fit, and the camera measures how far off it ended. Save/Load write
and read the calibration file; "Use for sorting" hands the mapping to the sorting job.
"""

from __future__ import annotations

import contextlib
import math
from pathlib import Path

from PySide6.QtCore import QLineF, QPointF, QRectF, Qt, Signal, Slot
from PySide6.QtGui import QColor, QFont, QMouseEvent, QPainter, QPen
from PySide6.QtWidgets import (
    QAbstractItemView,
    QButtonGroup,
    QComboBox,
    QDialog,
    QDoubleSpinBox,
    QFileDialog,
    QFormLayout,
    QGraphicsItem,
    QGridLayout,
    QGroupBox,
    QHBoxLayout,
    QHeaderView,
    QLabel,
    QPushButton,
    QRadioButton,
    QSplitter,
    QStyleOptionGraphicsItem,
    QTableWidget,
    QTableWidgetItem,
    QVBoxLayout,
    QWidget,
)

from sorter_gui import paths
from sorter_gui.calibration.fit import MODELS, PlanarFit
from sorter_gui.calibration.marker import MarkerHit
from sorter_gui.cell.calibration_apply import session_for_cell
from sorter_gui.cell.calibration_session import CalibrationSession
from sorter_gui.cell.calibration_steps import MoveCheck
from sorter_gui.widgets.live_view import LiveView

ARROW_GAIN = 20.0  # residual arrows are drawn this many times longer than the residual
MAX_ARROW_PX = 150.0  # longer arrows are cut to this (frame pixels)
CLICK_SLOP_PX = 4  # a press and release closer than this (screen px) is a click, not a drag
COLUMNS = ("#", "from", "u px", "v px", "x mm", "y mm", "residual mm", "held-out mm", "")


def _pen(color: QColor | Qt.GlobalColor, width: float = 2.0) -> QPen:
    pen = QPen(QColor(color), width)
    pen.setCosmetic(True)
    return pen


class CalibrationLayer(QGraphicsItem):
    """Points, residual arrows, the detected marker and the last test, in frame pixels."""

    def __init__(self) -> None:
        super().__init__()
        self.setZValue(30)
        self._rect = QRectF(0, 0, 1, 1)
        self.points: list[tuple[float, float]] = []
        self.arrows: list[tuple[QPointF, QPointF, bool]] = []  # clicked, gained tip, outlier
        self.marker: MarkerHit | None = None
        self.test: MoveCheck | None = None
        self.selected = -1

    def set_frame_size(self, width: int, height: int) -> None:
        self.prepareGeometryChange()
        self._rect = QRectF(-width, -height, 3 * width, 3 * height)

    def boundingRect(self) -> QRectF:
        return self._rect

    def set_state(
        self, points: list[tuple[float, float]], fit: PlanarFit | None, selected: int = -1
    ) -> None:
        self.points = points
        self.selected = selected
        self.arrows = []
        if fit is not None and len(fit.pixels) == len(points):
            predicted = fit.mapping.table_to_pixel(fit.arm)
            for (u, v), (pu, pv), out in zip(points, predicted, fit.outliers, strict=True):
                # Outliers are far off already: drawn to scale, the others magnified.
                gain = 1.0 if out else ARROW_GAIN
                du, dv = gain * (pu - u), gain * (pv - v)
                length = math.hypot(du, dv)
                if length > MAX_ARROW_PX:
                    du, dv = du * MAX_ARROW_PX / length, dv * MAX_ARROW_PX / length
                self.arrows.append((QPointF(u, v), QPointF(u + du, v + dv), bool(out)))
        self.update()

    def paint(
        self, painter: QPainter, option: QStyleOptionGraphicsItem, widget: QWidget | None = None
    ) -> None:
        painter.setRenderHint(QPainter.RenderHint.Antialiasing, True)
        font = QFont()
        font.setPixelSize(18)
        font.setBold(True)
        painter.setFont(font)
        for start, tip, outlier in self.arrows:
            painter.setPen(_pen(QColor(230, 40, 40) if outlier else QColor(255, 170, 0), 2.0))
            painter.drawLine(QLineF(start, tip))
            line = QLineF(tip, start)
            if line.length() > 1e-6:
                for turn in (25.0, -25.0):
                    head = QLineF(tip, start)
                    head.setLength(min(12.0, line.length() / 2))
                    head.setAngle(line.angle() + turn)
                    painter.drawLine(head)
        for i, (u, v) in enumerate(self.points):
            color = QColor(0, 200, 255) if i != self.selected else QColor(255, 0, 255)
            painter.setPen(_pen(color, 2.0))
            painter.setBrush(Qt.BrushStyle.NoBrush)
            painter.drawEllipse(QPointF(u, v), 8.0, 8.0)
            painter.drawText(QPointF(u + 10, v - 10), str(i + 1))
        if self.marker is not None:
            m = self.marker
            painter.setPen(_pen(QColor(0, 255, 0), 2.0))
            r = m.radius_px * 1.3
            painter.drawLine(QLineF(m.u - r, m.v, m.u + r, m.v))
            painter.drawLine(QLineF(m.u, m.v - r, m.u, m.v + r))
        if self.test is not None:
            u, v = self.test.pixel
            painter.setPen(_pen(QColor(255, 255, 255), 2.0))
            painter.drawEllipse(QPointF(u, v), 14.0, 14.0)
            if self.test.seen is not None:
                su, sv = self.test.seen
                painter.setPen(_pen(QColor(0, 255, 0), 2.0))
                painter.drawLine(QLineF(u, v, su, sv))


class CalibrationView(LiveView):
    """The live view with the calibration layer; a click (not a drag) emits its frame pixel."""

    pixel_clicked = Signal(float, float)

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.calibration_layer = CalibrationLayer()
        self.scene().addItem(self.calibration_layer)
        self._press: QPointF | None = None
        self._sized: tuple[int, int] | None = None

    def _show_pending(self) -> None:
        super()._show_pending()
        size = self._frame_size
        if size is not None and size != self._sized:
            self._sized = size
            self.calibration_layer.set_frame_size(*size)

    def mousePressEvent(self, event: QMouseEvent) -> None:
        if event.button() == Qt.MouseButton.LeftButton:
            self._press = event.position()
        super().mousePressEvent(event)

    def mouseReleaseEvent(self, event: QMouseEvent) -> None:
        press, self._press = self._press, None
        super().mouseReleaseEvent(event)
        if press is None or event.button() != Qt.MouseButton.LeftButton:
            return
        moved = event.position() - press
        if abs(moved.x()) + abs(moved.y()) <= CLICK_SLOP_PX and self._frame_size is not None:
            p = self.mapToScene(event.position().toPoint())
            w, h = self._frame_size
            if 0 <= p.x() < w and 0 <= p.y() < h:
                self.pixel_clicked.emit(float(p.x()), float(p.y()))

    def viewport_point(self, u: float, v: float):
        """Where frame pixel (u, v) is on the viewport (for tests and tooltips)."""
        return self.mapFromScene(QPointF(u, v))


class CalibrationDialog(QDialog):
    """See the module docstring."""

    def __init__(self, session_or_services: object, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.setWindowTitle("Camera-to-arm calibration")
        self.setModal(False)
        self.resize(1280, 760)
        if isinstance(session_or_services, CalibrationSession):
            self.session = session_or_services
            self._owns_session = False
        else:
            self.session = session_for_cell(session_or_services, self)
            self._owns_session = True
        self.last_message = ""
        self.last_error = ""
        self._build()
        self._wire()
        self._refresh_points()
        self._on_fit(self.session.fit)

    # --- layout -----------------------------------------------------------------------
    def _build(self) -> None:
        self.view = CalibrationView(self)
        side = QWidget(self)
        col = QVBoxLayout(side)

        mode_box = QGroupBox("Clicking in the view", side)
        mode_row = QHBoxLayout(mode_box)
        self.add_mode = QRadioButton("adds a point (tool tip)", mode_box)
        self.test_mode = QRadioButton("test: moves the arm there", mode_box)
        self.add_mode.setChecked(True)
        self.mode_group = QButtonGroup(self)
        for b in (self.add_mode, self.test_mode):
            self.mode_group.addButton(b)
            mode_row.addWidget(b)
        col.addWidget(mode_box)

        collect = QGroupBox("Points", side)
        grid = QGridLayout(collect)
        self.capture_button = QPushButton("Capture marker", collect)
        self.capture_button.setToolTip("Find the marker at the tool tip and pair it with the arm")
        self.grid_button = QPushButton("Visit grid 3 × 3", collect)
        self.cancel_button = QPushButton("Cancel", collect)
        self.remove_button = QPushButton("Remove selected", collect)
        self.clear_button = QPushButton("Clear", collect)
        self.estop_button = QPushButton("STOP", collect)
        self.estop_button.setStyleSheet("background: #c00; color: white; font-weight: bold;")
        for i, b in enumerate(
            (self.capture_button, self.grid_button, self.cancel_button,
             self.remove_button, self.clear_button, self.estop_button)
        ):  # fmt: skip
            grid.addWidget(b, i // 3, i % 3)
        col.addWidget(collect)

        jog = QGroupBox("Jog", side)
        jog_grid = QGridLayout(jog)
        self.jog_step = QDoubleSpinBox(jog)
        self.jog_step.setRange(0.1, 50.0)
        self.jog_step.setValue(5.0)
        self.jog_step.setSuffix(" mm")
        self.jog_buttons: dict[str, QPushButton] = {}
        for i, name in enumerate(("x+", "x-", "y+", "y-", "z+", "z-")):
            button = QPushButton(name, jog)
            self.jog_buttons[name] = button
            jog_grid.addWidget(button, i // 2, i % 2)
        jog_grid.addWidget(self.jog_step, 0, 2)
        col.addWidget(jog)

        fit_box = QGroupBox("Fit", side)
        form = QFormLayout(fit_box)
        self.model_combo = QComboBox(fit_box)
        self.model_combo.addItems(list(MODELS))
        self.model_combo.setCurrentText(self.session.model)
        self.threshold = QDoubleSpinBox(fit_box)
        self.threshold.setRange(0.1, 50.0)
        self.threshold.setDecimals(1)
        self.threshold.setValue(self.session.ransac_threshold_mm)
        self.threshold.setSuffix(" mm")
        self.summary = QLabel("no fit yet", fit_box)
        self.summary.setWordWrap(True)
        form.addRow("model", self.model_combo)
        form.addRow("outlier beyond", self.threshold)
        form.addRow(self.summary)
        col.addWidget(fit_box)

        self.table = QTableWidget(0, len(COLUMNS), side)
        self.table.setHorizontalHeaderLabels(list(COLUMNS))
        self.table.setSelectionBehavior(QAbstractItemView.SelectionBehavior.SelectRows)
        self.table.setSelectionMode(QAbstractItemView.SelectionMode.SingleSelection)
        self.table.setEditTriggers(QAbstractItemView.EditTrigger.NoEditTriggers)
        self.table.verticalHeader().setVisible(False)
        self.table.horizontalHeader().setSectionResizeMode(QHeaderView.ResizeMode.ResizeToContents)
        col.addWidget(self.table, 1)

        files = QHBoxLayout()
        self.lens_button = QPushButton("Lens…", side)
        self.lens_button.setToolTip("Lens-distortion model from `sorter-calibrate lens`")
        self.load_button = QPushButton("Load…", side)
        self.save_button = QPushButton("Save…", side)
        self.use_button = QPushButton("Use for sorting", side)
        self.close_button = QPushButton("Close", side)
        buttons = (self.lens_button, self.load_button, self.save_button, self.use_button)
        for b in (*buttons, self.close_button):
            files.addWidget(b)
        col.addLayout(files)
        self.status = QLabel("", side)
        self.status.setWordWrap(True)
        col.addWidget(self.status)
        self.legend = QLabel(
            f"arrows: residual × {ARROW_GAIN:g} (orange), outliers to scale (red); "
            "green cross: the marker last detected",
            side,
        )
        self.legend.setWordWrap(True)
        col.addWidget(self.legend)
        side.setMaximumWidth(480)

        splitter = QSplitter(Qt.Orientation.Horizontal, self)
        splitter.addWidget(self.view)
        splitter.addWidget(side)
        splitter.setStretchFactor(0, 3)
        splitter.setStretchFactor(1, 0)
        splitter.setSizes([self.width() - 460, 460])
        outer = QVBoxLayout(self)
        outer.addWidget(splitter)

    def _wire(self) -> None:
        s = self.session
        s.camera.preview_ready.connect(self.view.set_preview)
        s.points_changed.connect(self._refresh_points)
        s.fit_changed.connect(self._on_fit)
        s.marker_seen.connect(self._on_marker)
        s.test_done.connect(self._on_test)
        s.message.connect(self._on_message)
        s.error.connect(self._on_error)
        s.busy_changed.connect(self._on_busy)
        s.progress.connect(lambda done, total: self._on_message(f"grid: {done} of {total}"))
        self.view.pixel_clicked.connect(self.on_pixel_clicked)
        self.capture_button.clicked.connect(s.capture)
        self.grid_button.clicked.connect(lambda: s.visit_grid(3, 3))
        self.cancel_button.clicked.connect(s.cancel)
        self.estop_button.clicked.connect(s.emergency_stop)
        self.remove_button.clicked.connect(self.remove_selected)
        self.clear_button.clicked.connect(s.clear)
        self.model_combo.currentTextChanged.connect(self._model_changed)
        self.threshold.editingFinished.connect(self._model_changed)
        self.table.itemSelectionChanged.connect(self._refresh_layer)
        self.load_button.clicked.connect(self._ask_load)
        self.lens_button.clicked.connect(self._ask_lens)
        self.save_button.clicked.connect(self._ask_save)
        self.use_button.clicked.connect(s.use_for_sorting)
        self.close_button.clicked.connect(self.close)
        for name, button in self.jog_buttons.items():
            button.clicked.connect(lambda _=False, n=name: self._jog(n))

    # --- actions ----------------------------------------------------------------------
    @Slot(float, float)
    def on_pixel_clicked(self, u: float, v: float) -> None:
        if self.test_mode.isChecked():
            self.session.test_pixel(u, v)
        else:
            self.session.add_click(u, v)

    def _jog(self, name: str) -> None:
        step = self.jog_step.value() * (1 if name[1] == "+" else -1)
        axis = {"x": (step, 0, 0), "y": (0, step, 0), "z": (0, 0, step)}[name[0]]
        self.session.jog(*axis)

    def remove_selected(self) -> None:
        rows = self.table.selectionModel().selectedRows()
        if rows:
            self.session.remove_point(rows[0].row())

    def _model_changed(self, *_: object) -> None:
        self.session.set_model(self.model_combo.currentText(), self.threshold.value())

    def save_to(self, path: str | Path) -> bool:
        return self.session.save(path)

    def load_from(self, path: str | Path) -> bool:
        return self.session.load(path)

    def _ask_lens(self) -> None:
        path, _ = QFileDialog.getOpenFileName(self, "Lens model", "", "Lens model (*.json)")
        if path:
            self.session.load_lens(path)

    def _ask_save(self) -> None:
        folder = paths.calibration_dir()  # the user's data folder, not the working folder
        folder.mkdir(parents=True, exist_ok=True)
        path, _ = QFileDialog.getSaveFileName(
            self,
            "Save calibration",
            str(folder / "calibration.json"),
            "Calibration (*.json *.toml)",
        )
        if path:
            self.save_to(path)

    def _ask_load(self) -> None:
        path, _ = QFileDialog.getOpenFileName(
            self, "Load calibration", "", "Calibration (*.json *.toml)"
        )
        if path:
            self.load_from(path)

    # --- session → widgets --------------------------------------------------------------
    def _selected_row(self) -> int:
        rows = self.table.selectionModel().selectedRows()
        return rows[0].row() if rows else -1

    @Slot()
    def _refresh_points(self) -> None:
        points = self.session.points
        fit = self.session.fit
        self.table.setRowCount(len(points))
        for i, p in enumerate(points):
            cells = [str(i + 1), p.source, f"{p.pixel[0]:.2f}", f"{p.pixel[1]:.2f}",
                     f"{p.arm[0]:.2f}", f"{p.arm[1]:.2f}", "", "", ""]  # fmt: skip
            if fit is not None and len(fit.pixels) == len(points):
                cells[6] = f"{fit.residuals_mm[i]:.3f}"
                loo = fit.loo_mm[i]
                cells[7] = "" if not math.isfinite(loo) else f"{loo:.3f}"
                cells[8] = "outlier" if fit.outliers[i] else ""
            for j, text in enumerate(cells):
                item = QTableWidgetItem(text)
                if j == 8 and text:
                    item.setForeground(QColor(200, 0, 0))
                self.table.setItem(i, j, item)
        self._refresh_layer()

    def _refresh_layer(self) -> None:
        fit = self.session.fit
        self.view.calibration_layer.set_state(
            [p.pixel for p in self.session.points], fit, self._selected_row()
        )

    @Slot(object)
    def _on_fit(self, fit: PlanarFit | None) -> None:
        if fit is None:
            self.summary.setText(self.session.fit_problem or "no fit yet")
        else:
            text = (
                f"{fit.model}: {fit.n_inliers} of {len(fit.pixels)} points; "
                f"fit RMS {fit.rms_mm:.3f} mm, max {fit.max_mm:.3f} mm"
            )
            if fit.loo_rms_mm is not None:
                text += f"; held-out RMS {fit.loo_rms_mm:.3f} mm, max {fit.loo_max_mm:.3f} mm"
            if fit.outliers.any():
                text += f"; {int(fit.outliers.sum())} outlier(s)"
            self.summary.setText(text)
        for b in (self.save_button, self.use_button, self.test_mode):
            b.setEnabled(fit is not None)
        self._refresh_points()

    @Slot(object)
    def _on_marker(self, hit: MarkerHit | None) -> None:
        self.view.calibration_layer.marker = hit
        self.view.calibration_layer.update()

    @Slot(object)
    def _on_test(self, result: MoveCheck) -> None:
        self.view.calibration_layer.test = result
        self.view.calibration_layer.update()

    @Slot(str)
    def _on_message(self, text: str) -> None:
        self.last_message = text
        self.status.setStyleSheet("")
        self.status.setText(text)

    @Slot(str)
    def _on_error(self, text: str) -> None:
        self.last_error = text
        self.status.setStyleSheet("color: #c00;")
        self.status.setText(text)

    @Slot(bool)
    def _on_busy(self, busy: bool) -> None:
        for b in (self.capture_button, self.grid_button, self.load_button):
            b.setEnabled(not busy)
        self.cancel_button.setEnabled(busy)

    # --- closing ----------------------------------------------------------------------
    def done(self, result: int) -> None:
        self.view.stop()
        with contextlib.suppress(RuntimeError, TypeError):  # already disconnected
            self.session.camera.preview_ready.disconnect(self.view.set_preview)
        if self._owns_session:
            self.session.close()
        else:
            self.session.stop()
        super().done(result)

    def closeEvent(self, event) -> None:
        self.done(QDialog.DialogCode.Rejected)
        event.accept()
