"""Teach > Evaluate: the new model beside the cell's current one on the run's test images, per
part (AP, direction accuracy, angle error), with the misses and false positives of each."""

from __future__ import annotations

from pathlib import Path

from PySide6.QtCore import Signal, Slot
from PySide6.QtWidgets import (
    QComboBox,
    QHBoxLayout,
    QLabel,
    QProgressBar,
    QPushButton,
    QSplitter,
    QTableWidget,
    QTableWidgetItem,
    QVBoxLayout,
    QWidget,
)

from sorter_gui.cell.services import CellServices
from sorter_gui.cell.teach_evaluation import EvaluationJob, EvaluationService
from sorter_gui.teach.compare import Comparison, PartScore
from sorter_gui.teach.models import scoring_split
from sorter_gui.teach.project import TeachProject
from sorter_gui.widgets.teach.gallery import ErrorGallery

COLUMNS = (
    "Part",
    "labelled",
    "AP50 new",
    "AP50 current",
    "AP50:95 new",
    "AP50:95 current",
    "direction new",
    "direction current",
    "angle err new",
    "angle err current",
)


def _pct(v: float | None) -> str:
    return "—" if v is None else f"{100 * v:.1f} %"


def _deg(v: float | None) -> str:
    return "—" if v is None else f"{v:.1f}°"


class EvaluatePage(QWidget):
    evaluated = Signal(object, object)  # Comparison, run folder

    def __init__(
        self, services: CellServices, project: TeachProject, service: EvaluationService
    ) -> None:
        super().__init__()
        self.services, self.project, self.service = services, project, service
        self.result: Comparison | None = None
        self.run_box = QComboBox()
        self.evaluate_button = QPushButton("Evaluate on the test images")
        self.progress = QProgressBar()
        self.status = QLabel()
        self.table = QTableWidget(0, len(COLUMNS))
        self.table.setHorizontalHeaderLabels(COLUMNS)
        self.new_gallery = ErrorGallery()
        self.current_gallery = ErrorGallery()
        self.new_title = QLabel("New model: misses and false positives")
        self.current_title = QLabel("Current model: misses and false positives")

        top = QHBoxLayout()
        top.addWidget(QLabel("run"))
        top.addWidget(self.run_box, 1)
        top.addWidget(self.evaluate_button)
        top.addWidget(self.progress)
        galleries = QSplitter()
        for title, gallery in (
            (self.new_title, self.new_gallery),
            (self.current_title, self.current_gallery),
        ):
            box = QWidget()
            lay = QVBoxLayout(box)
            lay.addWidget(title)
            lay.addWidget(gallery)
            galleries.addWidget(box)
        lay = QVBoxLayout(self)
        lay.addLayout(top)
        lay.addWidget(self.status)
        lay.addWidget(self.table)
        lay.addWidget(galleries, 1)

        self.evaluate_button.clicked.connect(self.evaluate)
        service.progress.connect(self._on_progress)
        service.finished.connect(self._on_finished)
        service.error.connect(self._on_error)
        self.refresh_runs()

    def runs(self) -> list[Path]:
        if not self.project.runs.is_dir():
            return []
        found = [p for p in self.project.runs.iterdir() if (p / "best.pt").is_file()]
        return sorted(found, reverse=True)

    def refresh_runs(self, select: Path | None = None) -> None:
        self.run_box.clear()
        for run in self.runs():
            self.run_box.addItem(run.name, str(run))
        if select is not None:
            self.run_box.setCurrentIndex(max(0, self.run_box.findData(str(select))))

    def selected_run(self) -> Path | None:
        data = self.run_box.currentData()
        return None if data is None else Path(data)

    @Slot()
    def evaluate(self) -> bool:
        run = self.selected_run()
        if run is None:
            self.status.setText("no trained run yet: train one first")
            return False
        job = EvaluationJob(
            run / "best.pt", scoring_split(run), self.services.parts.config.detector
        )
        if not self.service.start(job):
            return False
        self._run = run
        self.evaluate_button.setEnabled(False)
        self.status.setText(f"evaluating {run.name} and the current model …")
        return True

    @Slot(int, int)
    def _on_progress(self, done: int, total: int) -> None:
        self.progress.setRange(0, max(1, total))
        self.progress.setValue(done)

    @Slot(str)
    def _on_error(self, message: str) -> None:
        self.evaluate_button.setEnabled(True)
        self.status.setText(message)

    @Slot(object)
    def _on_finished(self, result: Comparison) -> None:
        self.evaluate_button.setEnabled(True)
        self.result = result
        new, cur = result.new, result.current
        self.status.setText(
            f"{result.images} test images, {result.ground_truth} labelled parts: mAP50 new"
            f" {_pct(new.map50)}, current {_pct(cur.map50)}; per image new"
            f" {1000 * (new.seconds_per_image or 0):.0f} ms, current"
            f" {1000 * (cur.seconds_per_image or 0):.0f} ms"
        )
        self.table.setRowCount(len(result.parts))
        for row, part in enumerate(result.parts):
            a, b = new.parts[part], cur.parts[part]
            self._row(row, part, a, b)
        root = self._run / "data" / "val"
        self.new_gallery.show_cases(root, new.misses + new.false_positives)
        self.current_gallery.show_cases(root, cur.misses + cur.false_positives)
        self.new_title.setText(
            f"New model: {len(new.misses)} misses, {len(new.false_positives)} false positives"
        )
        self.current_title.setText(
            f"Current model: {len(cur.misses)} misses, {len(cur.false_positives)} false positives"
        )
        self.evaluated.emit(result, self._run)

    def _row(self, row: int, part: str, a: PartScore, b: PartScore) -> None:
        cells = (
            part,
            str(a.labelled),
            _pct(a.ap50),
            _pct(b.ap50),
            _pct(a.ap50_95),
            _pct(b.ap50_95),
            _pct(a.direction_accuracy),
            _pct(b.direction_accuracy),
            _deg(a.angle_median_deg),
            _deg(b.angle_median_deg),
        )
        for col, text in enumerate(cells):
            self.table.setItem(row, col, QTableWidgetItem(text))

    def stop(self) -> None:
        self.service.stop()
