"""Job history (*File → Job history…*): the jobs in the records, the pick attempts of the
selected one, the frame each round was planned from with its detections and the picks' outcomes
drawn over it, and CSV export of the picks."""

from __future__ import annotations

import logging
from pathlib import Path

from PySide6.QtCore import QRectF, Qt, Slot
from PySide6.QtGui import QColor, QFont, QImage, QPainter, QPen, QPixmap
from PySide6.QtWidgets import (
    QAbstractItemView,
    QComboBox,
    QDialog,
    QFileDialog,
    QHBoxLayout,
    QLabel,
    QMessageBox,
    QPushButton,
    QSplitter,
    QTableWidget,
    QTableWidgetItem,
    QVBoxLayout,
    QWidget,
)

from sorter_gui.cell.history import counts_text, duration, picks_csv, when
from sorter_gui.cell.record_types import PickRecord, RoundRecord
from sorter_gui.cell.records import JobRecords, RecordsError
from sorter_gui.domain.catalogue import Catalogue
from sorter_gui.fileio import atomic_write_text
from sorter_gui.widgets.style import STATUS_COLORS, category_color

log = logging.getLogger(__name__)

JOB_HEADERS = ("job", "state", "started", "took", "runs", "picks", "reason")
PICK_HEADERS = ("run", "round", "seq", "part", "category", "dir", "x mm", "y mm", "r°", "status")


def _item(value: object) -> QTableWidgetItem:
    item = QTableWidgetItem(str(value))
    item.setFlags(item.flags() & ~Qt.ItemFlag.ItemIsEditable)
    return item


def _table(headers: tuple[str, ...]) -> QTableWidget:
    table = QTableWidget(0, len(headers))
    table.setHorizontalHeaderLabels(list(headers))
    table.setSelectionBehavior(QAbstractItemView.SelectionBehavior.SelectRows)
    table.setSelectionMode(QAbstractItemView.SelectionMode.SingleSelection)
    table.verticalHeader().setVisible(False)
    table.horizontalHeader().setStretchLastSection(True)
    return table


class HistoryView(QDialog):
    """Reads ``records`` in the GUI thread (short queries; the job writes in its own thread and
    the file's WAL journal keeps the two from blocking each other)."""

    def __init__(
        self,
        records: JobRecords,
        parent: QWidget | None = None,
        catalogue: Catalogue | None = None,
    ) -> None:
        """``catalogue``: the cell's parts, for their colours (recorded parts it does not hold
        keep the default colours)."""
        super().__init__(parent)
        self.catalogue = catalogue
        self.setWindowTitle(f"Job history — {records.path}")
        self.records = records
        self.job_id: int | None = None
        self.picks: list[PickRecord] = []
        self.rounds: list[RoundRecord] = []
        self.frame_image = QImage()  # the shown frame with its overlays, full size
        self.jobs_table = _table(JOB_HEADERS)
        self.picks_table = _table(PICK_HEADERS)
        self.round_box = QComboBox()
        self.frame_label = QLabel("no frame recorded")
        self.frame_label.setAlignment(Qt.AlignmentFlag.AlignCenter)
        self.frame_label.setMinimumSize(480, 384)
        self.message = QLabel()
        self.refresh_button = QPushButton("Refresh")
        self.export_button = QPushButton("Export picks as CSV…")
        close = QPushButton("Close")

        right = QWidget()
        right_layout = QVBoxLayout(right)
        right_layout.addWidget(self.round_box)
        right_layout.addWidget(self.frame_label, 1)
        lower = QSplitter(Qt.Orientation.Horizontal)
        lower.addWidget(self.picks_table)
        lower.addWidget(right)
        lower.setSizes([600, 600])
        split = QSplitter(Qt.Orientation.Vertical)
        split.addWidget(self.jobs_table)
        split.addWidget(lower)
        split.setSizes([250, 550])
        buttons = QHBoxLayout()
        buttons.addWidget(self.message, 1)
        for button in (self.refresh_button, self.export_button, close):
            buttons.addWidget(button)
        layout = QVBoxLayout(self)
        layout.addWidget(split, 1)
        layout.addLayout(buttons)
        self.resize(1200, 850)

        self.jobs_table.itemSelectionChanged.connect(self._on_job_selected)
        self.picks_table.itemSelectionChanged.connect(self._on_pick_selected)
        self.round_box.currentIndexChanged.connect(self.show_round)
        self.refresh_button.clicked.connect(self.refresh)
        self.export_button.clicked.connect(self._export_clicked)
        close.clicked.connect(self.close)
        self.refresh()

    # --- jobs ---------------------------------------------------------------------------

    @Slot()
    def refresh(self) -> None:
        """Re-read the jobs (keeping the selected one selected)."""
        keep = self.job_id
        try:
            jobs = self.records.jobs(500)
        except RecordsError as exc:
            self.message.setText(str(exc))
            return
        self.message.setText(f"{len(jobs)} job(s)")
        self.jobs_table.blockSignals(True)
        self.jobs_table.setRowCount(len(jobs))
        for row, job in enumerate(jobs):
            values = (
                job["id"],
                job["state"],
                when(job["started_at"]),
                duration(job),
                job["sessions"],
                counts_text(job["picks"]),
                job["reason"] or "",
            )
            for col, value in enumerate(values):
                self.jobs_table.setItem(row, col, _item(value))
        self.jobs_table.resizeColumnsToContents()
        self.jobs_table.blockSignals(False)
        if keep is not None:
            self.select_job(keep)
        elif jobs:
            self.jobs_table.selectRow(0)

    def select_job(self, job_id: int) -> bool:
        for row in range(self.jobs_table.rowCount()):
            if self.jobs_table.item(row, 0).text() == str(job_id):
                self.jobs_table.selectRow(row)
                self._load_job(job_id)
                return True
        return False

    @Slot()
    def _on_job_selected(self) -> None:
        rows = self.jobs_table.selectionModel().selectedRows()
        if rows:
            self._load_job(int(self.jobs_table.item(rows[0].row(), 0).text()))

    def _load_job(self, job_id: int) -> None:
        try:
            self.picks = self.records.picks(job_id)
            self.rounds = self.records.rounds(job_id)
        except RecordsError as exc:
            self.message.setText(str(exc))
            return
        self.job_id = job_id
        self.picks_table.blockSignals(True)
        self.picks_table.setRowCount(len(self.picks))
        for row, p in enumerate(self.picks):
            values = (
                p.session + 1,
                p.round,
                p.seq,
                p.part,
                p.category,
                p.direction,
                f"{p.x_mm:.1f}",
                f"{p.y_mm:.1f}",
                f"{p.r_deg:.1f}",
                p.status,
            )
            for col, value in enumerate(values):
                item = _item(value)
                if col == len(values) - 1:
                    item.setBackground(STATUS_COLORS.get(p.status, QColor(0, 0, 0, 0)))
                    if p.error:
                        item.setToolTip(p.error)
                self.picks_table.setItem(row, col, item)
        self.picks_table.resizeColumnsToContents()
        self.picks_table.blockSignals(False)
        self.round_box.blockSignals(True)
        self.round_box.clear()
        for r in self.rounds:
            what = "first frame" if r.kind == "detect" else f"verification of round {r.round - 1}"
            self.round_box.addItem(
                f"run {r.session + 1}, round {r.round}: {what}, {len(r.detections)} part(s)"
            )
        self.round_box.blockSignals(False)
        self.show_round(0)

    # --- the frame --------------------------------------------------------------------------

    @Slot(int)
    def show_round(self, index: int) -> None:
        if not 0 <= index < len(self.rounds) or self.job_id is None:
            self.frame_image = QImage()
            self.frame_label.setPixmap(QPixmap())
            self.frame_label.setText("no frame recorded")
            return
        if self.round_box.currentIndex() != index:
            self.round_box.setCurrentIndex(index)
            return  # the index change comes back here
        r = self.rounds[index]
        try:
            data = self.records.round_image(self.job_id, r.session, r.round)
        except RecordsError as exc:
            self.message.setText(str(exc))
            return
        image = QImage.fromData(data) if data else QImage()
        if image.isNull():
            image = QImage(max(1, r.width), max(1, r.height), QImage.Format.Format_RGB32)
            image.fill(QColor(40, 40, 40))
        else:
            image = image.convertToFormat(QImage.Format.Format_RGB32)
        key = (r.session, r.round)
        status = {p.part: p.status for p in self.picks if (p.session, p.round) == key}
        self._draw(image, r, status, self.catalogue)
        self.frame_image = image
        self.frame_label.setPixmap(
            QPixmap.fromImage(image).scaled(
                self.frame_label.size(),
                Qt.AspectRatioMode.KeepAspectRatio,
                Qt.TransformationMode.SmoothTransformation,
            )
        )

    @staticmethod
    def _draw(
        image: QImage, r: RoundRecord, status: dict[str, str], catalogue: Catalogue | None = None
    ) -> None:
        painter = QPainter(image)
        painter.setRenderHint(QPainter.RenderHint.Antialiasing)
        scale = max(1.0, image.width() / 640)
        font = QFont()
        font.setPixelSize(int(11 * scale))
        painter.setFont(font)
        for det in r.detections:
            x0, y0, x1, y1 = det["box"]
            color = category_color(det["category"], catalogue)
            painter.setPen(QPen(color, 2 * scale))
            painter.drawRect(QRectF(x0, y0, x1 - x0, y1 - y0))
            label = f"{det['task']} {det['category']} d{det['direction']}"
            if det["task"] in status:
                label += f": {status[det['task']]}"
            painter.drawText(int(x0), int(y0 - 3 * scale), label)
        painter.end()

    @Slot()
    def _on_pick_selected(self) -> None:
        rows = self.picks_table.selectionModel().selectedRows()
        if not rows:
            return
        pick = self.picks[rows[0].row()]
        for index, r in enumerate(self.rounds):
            if (r.session, r.round) == (pick.session, pick.round):
                self.show_round(index)
                return

    # --- export ---------------------------------------------------------------------------

    def export_csv(self, path: str | Path) -> Path:
        """The selected job's pick attempts as CSV (written atomically)."""
        if self.job_id is None:
            raise ValueError("no job selected")
        return atomic_write_text(path, picks_csv(self.records.picks(self.job_id)))

    @Slot()
    def _export_clicked(self) -> None:
        if self.job_id is None:
            return
        path, _ = QFileDialog.getSaveFileName(
            self, "Export picks", f"job-{self.job_id}-picks.csv", "CSV (*.csv)"
        )
        if not path:
            return
        try:
            written = self.export_csv(path)
        except (OSError, ValueError) as exc:
            QMessageBox.warning(self, "Export picks", f"Could not write {path}: {exc}")
            return
        self.message.setText(f"picks of job {self.job_id} written to {written}")
        log.info("picks of job %d exported to %s", self.job_id, written)
