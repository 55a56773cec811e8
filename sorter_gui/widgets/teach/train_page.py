"""Teach > Train: fine-tune the cell's model on the labelled captures, in a separate process.

The complete images are split (train / held out), written as datasets into a new run folder,
and ``sorter-train --init`` runs on them; the page shows progress with ETA, the loss and
validation curves as ``sorter-train`` writes them, and its log, and can cancel.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

import pyqtgraph as pg
from PySide6.QtCore import Qt, Signal, Slot
from PySide6.QtWidgets import (
    QDoubleSpinBox,
    QFormLayout,
    QHBoxLayout,
    QLabel,
    QPlainTextEdit,
    QProgressBar,
    QPushButton,
    QSpinBox,
    QSplitter,
    QVBoxLayout,
    QWidget,
)

from sorter_gui.cell.backends import model_file
from sorter_gui.cell.services import CellServices
from sorter_gui.cell.teach_training import TrainingProcess, TrainOutcome, TrainProgress
from sorter_gui.teach.build import BuildError, build_datasets
from sorter_gui.teach.captures import CaptureFolder
from sorter_gui.teach.labels import LabelStore
from sorter_gui.teach.project import TeachProject
from sorter_gui.teach.training import (
    TrainPlan,
    TrainSettings,
    new_run_dir,
    pick_device,
    prepare_run,
)
from sorter_gui.widgets.teach.catalogue_model import CatalogueModel

log = logging.getLogger(__name__)


def _clock(seconds: float | None) -> str:
    if seconds is None:
        return "—"
    s = round(seconds)
    return (
        f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60}:{s % 60:02d}"
    )


class TrainPage(QWidget):
    run_finished = Signal(object, object)  # TrainOutcome, TrainPlan

    def __init__(
        self,
        services: CellServices,
        project: TeachProject,
        folder: CaptureFolder,
        store: LabelStore,
        model: CatalogueModel,
        process: TrainingProcess,
    ) -> None:
        super().__init__()
        self.services, self.project, self.folder, self.store = services, project, folder, store
        self.model, self.process = model, process
        self.device: str | None = None
        d = TrainSettings()
        self.iterations = QSpinBox(minimum=1, maximum=1_000_000, value=d.iterations)
        self.minutes = QDoubleSpinBox(
            decimals=1, minimum=0.1, maximum=24 * 60, singleStep=1.0, value=d.minutes
        )
        self.batch = QSpinBox(minimum=1, maximum=64, value=d.batch_size)
        self.lr = QDoubleSpinBox(
            decimals=6, minimum=1e-6, maximum=1e-2, singleStep=1e-5, value=d.lr
        )
        self.val_every = QSpinBox(minimum=1, maximum=100_000, value=d.val_every)
        self.log_every = QSpinBox(minimum=1, maximum=1000, value=d.log_every)
        self.held_out = QDoubleSpinBox(
            minimum=0.05, maximum=0.5, singleStep=0.05, value=d.val_fraction
        )
        self.init_label = QLabel()
        self.init_label.setWordWrap(True)
        self.start_button = QPushButton("Start fine-tuning")
        self.cancel_button = QPushButton("Cancel")
        self.cancel_button.setEnabled(False)
        self.progress = QProgressBar()
        self.progress.setFormat("not started")
        self.eta = QLabel("ETA —")
        self.status = QLabel()
        self.status.setWordWrap(True)
        self.log_view = QPlainTextEdit(readOnly=True)
        self.log_view.setMaximumBlockCount(2000)
        self.loss_plot = pg.PlotWidget(background="w", title="training loss")
        self.loss_plot.setLabel("bottom", "iteration")
        self.loss_curve = self.loss_plot.plot([], [], pen=pg.mkPen("#1f77b4", width=2))
        self.val_plot = pg.PlotWidget(background="w", title="validation mAP50 (held-out images)")
        self.val_plot.setLabel("bottom", "iteration")
        self.val_curve = self.val_plot.plot(
            [], [], pen=pg.mkPen("#d62728", width=2), symbol="o", symbolSize=6
        )
        self.loss_xy: tuple[list[float], list[float]] = ([], [])
        self.val_xy: tuple[list[float], list[float]] = ([], [])

        form = QFormLayout()
        form.addRow("minutes (time budget)", self.minutes)
        form.addRow("iterations (at most)", self.iterations)
        form.addRow("batch size", self.batch)
        form.addRow("learning rate", self.lr)
        form.addRow("validate every", self.val_every)
        form.addRow("log every", self.log_every)
        form.addRow("held out", self.held_out)
        form.addRow("start from", self.init_label)
        buttons = QHBoxLayout()
        buttons.addWidget(self.start_button)
        buttons.addWidget(self.cancel_button)
        left = QWidget()
        lay = QVBoxLayout(left)
        lay.addLayout(form)
        lay.addLayout(buttons)
        lay.addWidget(self.progress)
        lay.addWidget(self.eta)
        lay.addWidget(self.status)
        lay.addStretch(1)
        plots = QSplitter()
        plots.addWidget(self.loss_plot)
        plots.addWidget(self.val_plot)
        right = QSplitter()
        right.setOrientation(Qt.Orientation.Vertical)
        right.addWidget(plots)
        right.addWidget(self.log_view)
        right.setSizes([500, 200])
        split = QSplitter()
        split.addWidget(left)
        split.addWidget(right)
        split.setSizes([320, 900])
        QVBoxLayout(self).addWidget(split)

        self.start_button.clicked.connect(self.start)
        self.cancel_button.clicked.connect(self.process.cancel)
        process.progress.connect(self._on_progress)
        process.losses.connect(self._on_losses)
        process.validation.connect(self._on_validation)
        process.log_line.connect(self.log_view.appendPlainText)
        process.finished.connect(self._on_finished)
        self.refresh()

    def init_model(self) -> Path:
        """The model fine-tuning starts from: the cell's own (its config's, else the shipped)."""
        return Path(model_file(self.services.parts.config))

    def refresh(self) -> None:
        self.init_label.setText(str(self.init_model()))

    def settings(self) -> TrainSettings:
        return TrainSettings(
            iterations=self.iterations.value(),
            minutes=self.minutes.value(),
            batch_size=self.batch.value(),
            lr=self.lr.value(),
            val_every=min(self.val_every.value(), self.iterations.value()),
            log_every=self.log_every.value(),
            threads=max(1, (os.cpu_count() or 2) - 1),  # a core stays with the camera and window
            val_fraction=self.held_out.value(),
        )

    @Slot()
    def start(self) -> TrainPlan | None:
        if self.process.running:
            return None
        settings = self.settings()
        run = new_run_dir(self.project.runs)
        try:
            built = build_datasets(
                self.folder, self.store, self.model.names, run / "data", settings.val_fraction
            )
        except (BuildError, ValueError, OSError) as exc:
            self.status.setText(f"cannot train yet: {str(exc).splitlines()[0]}")
            return None
        if self.device is None:
            self.device = pick_device()
        plan = prepare_run(run, built, self.init_model(), settings, self.device)
        self.loss_xy, self.val_xy = ([], []), ([], [])
        self.loss_curve.setData([], [])
        self.val_curve.setData([], [])
        self.log_view.clear()
        self.progress.setRange(0, settings.iterations)
        self.progress.setValue(0)
        self.progress.setFormat("%v / %m iterations")
        self.status.setText(
            f"training on {built.train_images} images, {built.val_images} to choose the model,"
            f" {built.test_images} kept apart to test it ({built.boxes} boxes), on the"
            f" {'GPU' if plan.device.startswith('cuda') else 'CPU'};"
            f" run folder {run}"
        )
        self.process.start(plan)
        self._busy(True)
        return plan

    def _busy(self, on: bool) -> None:
        self.start_button.setEnabled(not on)
        self.cancel_button.setEnabled(on)

    @Slot(object)
    def _on_progress(self, p: TrainProgress) -> None:
        self.progress.setRange(0, max(1, p.total))
        self.progress.setValue(p.iteration)
        self.eta.setText(f"elapsed {_clock(p.elapsed_s)} · ETA {_clock(p.eta_s)}")

    @Slot(object)
    def _on_losses(self, rows: list[dict]) -> None:
        for r in rows:
            if "total" in r:
                self.loss_xy[0].append(float(r["iteration"]))
                self.loss_xy[1].append(float(r["total"]))
        self.loss_curve.setData(*self.loss_xy)

    @Slot(object)
    def _on_validation(self, rows: list[dict]) -> None:
        for r in rows:
            self.val_xy[0].append(float(r["iteration"]))
            self.val_xy[1].append(float(r.get("score") or 0.0))
        self.val_curve.setData(*self.val_xy)

    @Slot(object)
    def _on_finished(self, outcome: TrainOutcome) -> None:
        self._busy(False)
        self.status.setText(f"training {outcome.message}")
        self.progress.setFormat("%v / %m iterations" + (" (done)" if outcome.ok else ""))
        if self.process.plan is not None:
            self.run_finished.emit(outcome, self.process.plan)

    def stop(self) -> None:
        self.process.shutdown()
