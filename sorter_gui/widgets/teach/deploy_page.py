"""Teach > Deploy: make a trained model the cell's detector (saved in the cell's config), or
roll back to the one it replaced."""

from __future__ import annotations

import logging
from pathlib import Path

from PySide6.QtCore import Signal, Slot
from PySide6.QtWidgets import (
    QComboBox,
    QHBoxLayout,
    QLabel,
    QListWidget,
    QPushButton,
    QVBoxLayout,
    QWidget,
)

from sorter_gui.cell.services import CellServices
from sorter_gui.config import AppConfig, ConfigError
from sorter_gui.teach.catalogue import TeachCatalogue
from sorter_gui.teach.compare import Comparison
from sorter_gui.teach.deploy import (
    DeployError,
    DeployHistory,
    DeployTarget,
    check_deployable,
    deploy,
    rollback,
)
from sorter_gui.teach.models import model_parts, recorded_operating_point, recorded_validation
from sorter_gui.teach.project import TeachProject
from sorter_gui.widgets.teach.catalogue_model import CatalogueModel

log = logging.getLogger(__name__)


class DeployPage(QWidget):
    applied = Signal(object)  # AppConfig the cell now runs

    def __init__(
        self, services: CellServices, project: TeachProject, model: CatalogueModel
    ) -> None:
        super().__init__()
        self.services, self.project, self.model = services, project, model
        self.history = DeployHistory(project.deployments_file)
        self.evaluations: dict[str, Comparison] = {}
        self.run_box = QComboBox()
        self.info = QLabel()
        self.info.setWordWrap(True)
        self.deploy_button = QPushButton("Deploy: make it the cell's detector")
        self.rollback_button = QPushButton("Roll back to the previous detector")
        self.status = QLabel()
        self.status.setWordWrap(True)
        self.history_list = QListWidget()

        top = QHBoxLayout()
        top.addWidget(QLabel("model of run"))
        top.addWidget(self.run_box, 1)
        buttons = QHBoxLayout()
        buttons.addWidget(self.deploy_button)
        buttons.addWidget(self.rollback_button)
        lay = QVBoxLayout(self)
        lay.addLayout(top)
        lay.addWidget(self.info)
        lay.addLayout(buttons)
        lay.addWidget(self.status)
        lay.addWidget(QLabel("Deployed from this project (newest last)"))
        lay.addWidget(self.history_list, 1)

        self.run_box.currentIndexChanged.connect(lambda _i: self.describe())
        self.deploy_button.clicked.connect(self.deploy_selected)
        self.rollback_button.clicked.connect(self.roll_back)
        model.changed.connect(lambda _c: self.describe())
        self.refresh_runs()

    def refresh_runs(self, select: Path | None = None) -> None:
        self.run_box.blockSignals(True)
        self.run_box.clear()
        runs = self.project.runs
        found = (
            sorted((p for p in runs.iterdir() if (p / "best.pt").is_file()), reverse=True)
            if runs.is_dir()
            else []
        )
        for run in found:
            self.run_box.addItem(run.name, str(run))
        if select is not None:
            self.run_box.setCurrentIndex(max(0, self.run_box.findData(str(select))))
        self.run_box.blockSignals(False)
        self.describe()
        self._show_history()

    def note_evaluation(self, result: Comparison, run: Path) -> None:
        self.evaluations[str(run)] = result
        self.refresh_runs(run)

    def selected_model(self) -> Path | None:
        data = self.run_box.currentData()
        return None if data is None else Path(data) / "best.pt"

    def _target(self) -> DeployTarget:
        s = self.services
        return DeployTarget(s.parts.config, s.config_path, s.config_source)

    def describe(self) -> None:
        best = self.selected_model()
        if best is None:
            self.info.setText("no trained model yet")
            self.deploy_button.setEnabled(False)
            return
        try:
            parts = model_parts(best)
            score = recorded_validation(best)
            point = recorded_operating_point(best)
        except ValueError as exc:
            self.info.setText(str(exc).splitlines()[0])
            self.deploy_button.setEnabled(False)
            return
        cat = self.model.catalogue
        bins = ", ".join(f"{n} → {_bin_text(cat, n)}" for n in parts)
        lines = [f"{best}", f"parts: {bins}"]
        lines.append(
            "recorded validation mAP50: " + ("none" if score is None else f"{100 * score:.1f} %")
        )
        lines.append(
            "operating point: " + ("none recorded (runs at 0.5)" if point is None else point)
        )
        result = self.evaluations.get(str(best.parent))
        if result is not None and result.new.map50 is not None:
            current = result.current.map50
            lines.append(
                f"held-out mAP50 {100 * result.new.map50:.1f} % (current model"
                f" {'—' if current is None else f'{100 * current:.1f} %'})"
            )
        try:
            check_deployable(parts, cat, score, self.services.parts.config)
            lines.append("ready to deploy")
            ok = True
        except DeployError as exc:
            lines.append(f"cannot deploy: {exc}")
            ok = False
        self.info.setText("\n".join(lines))
        self.deploy_button.setEnabled(ok)

    @Slot()
    def deploy_selected(self) -> bool:
        best = self.selected_model()
        if best is None:
            return False
        try:
            new = deploy(
                best,
                model_parts(best),
                self.model.catalogue,
                self._target(),
                self.project.models,
                self.history,
                recorded_validation(best),
            )
        except (DeployError, ConfigError, OSError, ValueError) as exc:
            self.status.setText(f"not deployed: {str(exc).splitlines()[0]}")
            return False
        self._apply(
            new, f"deployed {best.parent.name}: the cell's detector is now {new.detector.model}"
        )
        return True

    @Slot()
    def roll_back(self) -> bool:
        try:
            new = rollback(self._target(), self.history)
        except (DeployError, ConfigError, OSError) as exc:
            self.status.setText(f"no roll-back: {str(exc).splitlines()[0]}")
            return False
        model = new.detector.model or "the shipped model"
        self._apply(new, f"rolled back: the cell's detector is {new.detector.kind} ({model})")
        return True

    def _apply(self, config: AppConfig, message: str) -> None:
        try:
            later = self.services.apply_config(config)
        except ConfigError as exc:
            self.status.setText(f"saved, but the cell cannot use it until the next start: {exc}")
            return
        log.info("%s", message)
        self.status.setText(message + (f" ({', '.join(later)} at the next start)" if later else ""))
        self._show_history()
        self.describe()
        self.applied.emit(config)

    def _show_history(self) -> None:
        self.history_list.clear()
        try:
            entries = self.history.entries()
        except DeployError as exc:
            self.history_list.addItem(str(exc))
            return
        for e in entries:
            self.history_list.addItem(
                f"{e['at']}  {Path(e['model']).name}  ({', '.join(e['parts'])})"
            )
        self.rollback_button.setEnabled(bool(entries))


def _bin_text(catalogue: TeachCatalogue, name: str) -> str:
    if name not in catalogue or catalogue.part(name).bin_mm is None:
        return "no bin"
    x, y, _ = catalogue.part(name).bin_mm  # type: ignore[misc]
    return f"bin ({x:.0f}, {y:.0f}) mm"
