"""The Teach workspace: its pages, the services they share, and its start and stop."""

from __future__ import annotations

import weakref
from functools import partial
from typing import Any

from PySide6.QtCore import Signal
from PySide6.QtWidgets import QLabel, QTabWidget, QVBoxLayout, QWidget

from sorter_gui.cell.services import CellServices
from sorter_gui.cell.teach_capture import CaptureService
from sorter_gui.cell.teach_evaluation import EvaluationService
from sorter_gui.cell.teach_proposals import ProposalService
from sorter_gui.cell.teach_training import TrainingProcess
from sorter_gui.teach.captures import CaptureFolder
from sorter_gui.teach.catalogue import TeachCatalogue, TeachPart
from sorter_gui.teach.catalogue_source import CellSide, catalogue_source
from sorter_gui.teach.labels import LabelStore
from sorter_gui.teach.project import TeachProject, default_project_dir
from sorter_gui.widgets.teach.capture_page import CapturePage
from sorter_gui.widgets.teach.catalogue_model import CatalogueModel
from sorter_gui.widgets.teach.catalogue_page import CataloguePage
from sorter_gui.widgets.teach.deploy_page import DeployPage
from sorter_gui.widgets.teach.evaluate_page import EvaluatePage
from sorter_gui.widgets.teach.label_page import LabelPage
from sorter_gui.widgets.teach.proposals_panel import ProposalsPanel
from sorter_gui.widgets.teach.train_page import TrainPage


class TeachWorkspace(QWidget):
    config_applied = Signal(object)  # AppConfig, after a deployment or a roll-back

    def __init__(self, services: CellServices, project: TeachProject | None = None) -> None:
        super().__init__()
        self.services = services
        self.project = project = project or TeachProject(default_project_dir())
        self.folder = CaptureFolder(project)
        self.store = LabelStore(project.captures)
        # the source holds no reference to the workspace (it lives as long as its model)
        ref = weakref.ref(self)
        source = catalogue_source(
            project.catalogue_file,
            partial(cell_side, services),
            lambda config: (w := ref()) is not None and w._cell_edited(config),
        )
        self.catalogue = CatalogueModel(source, self.folder, self.store)
        self.capture = CaptureService(
            services.parts, services.camera, services.detector, self.folder, self.store, self
        )
        self.training = TrainingProcess(self)
        self.evaluation = EvaluationService(services.detector, self)
        self.proposing = ProposalService(
            services.detector,
            self.folder,
            lambda: services.parts.config.job.min_angle_confidence,
            self,
        )

        self.catalogue_page = CataloguePage(services, self.catalogue)
        self.capture_page = CapturePage(services, self.capture)
        self.label_page = LabelPage(self.folder, self.store, self.catalogue)
        self.proposals_panel = ProposalsPanel(self.proposing, self.folder, self.store)
        self.label_page.add_side(self.proposals_panel)
        self.proposals_panel.open_image.connect(self.label_page.open_image)
        self.train_page = TrainPage(
            services, project, self.folder, self.store, self.catalogue, self.training
        )
        self.evaluate_page = EvaluatePage(services, project, self.evaluation)
        self.deploy_page = DeployPage(services, project, self.catalogue)
        self.tabs = QTabWidget()
        for page, name in (
            (self.catalogue_page, "Catalogue"),
            (self.capture_page, "Capture"),
            (self.label_page, "Label"),
            (self.train_page, "Train"),
            (self.evaluate_page, "Evaluate"),
            (self.deploy_page, "Deploy"),
        ):
            self.tabs.addTab(page, name)
        header = QLabel(f"teach project {project.root}  ·  catalogue {source.describe()}")
        layout = QVBoxLayout(self)
        layout.setContentsMargins(0, 0, 0, 0)
        layout.addWidget(header)
        layout.addWidget(self.tabs, 1)

        self.capture_page.captured.connect(self.label_page.add_frame)
        self.train_page.run_finished.connect(self._trained)
        self.evaluate_page.evaluated.connect(self.deploy_page.note_evaluation)
        self.deploy_page.applied.connect(self._applied)

    def _cell_edited(self, config: Any) -> None:
        """A colour or bin of a part the cell sorts was edited: the cell uses it now."""
        self.services.apply_config(config)
        self.config_applied.emit(config)

    def _trained(self, outcome: Any, plan: Any) -> None:
        if outcome.best is not None:
            self.evaluate_page.refresh_runs(plan.run_dir)
            self.deploy_page.refresh_runs(plan.run_dir)

    def _applied(self, config: Any) -> None:
        self.train_page.refresh()
        self.config_applied.emit(config)

    def page(self, name: str) -> QWidget:
        for i in range(self.tabs.count()):
            if self.tabs.tabText(i) == name:
                self.tabs.setCurrentIndex(i)
                return self.tabs.widget(i)
        raise KeyError(name)

    def stop(self) -> None:
        """Timers, the capture and evaluation threads, a training run (killed if it must)."""
        self.capture_page.stop()
        self.capture.stop()
        self.train_page.stop()
        self.evaluation.stop()
        self.proposing.stop()
        self.catalogue_page.stop()
        self.label_page.stop()


def cell_side(s: CellServices) -> CellSide:
    """The running cell's parts (colours, bins), config and settings file."""
    cat, bins = s.parts.catalogue, s.parts.bins
    parts = TeachCatalogue(tuple(TeachPart(n, cat.rgb(n), bins.get(n)) for n in cat.names))
    return CellSide(parts, s.parts.config, s.config_path, s.config_source)


def teach_workspace(window: Any) -> TeachWorkspace:
    """The main window's Teach mode (built the first time it is opened). While it is open, the
    Run mode's live view, out of sight, stops taking frames (each costs the window's thread a
    conversion); it takes them again when Run comes back."""
    workspace = TeachWorkspace(window.services)
    workspace.config_applied.connect(lambda _c: window._show_bins())
    camera, view = window.services.camera, window.view
    paused = [False]

    def follow(mode: str) -> None:
        if mode == "Run" and paused[0]:
            camera.preview_ready.connect(view.set_preview)
            paused[0] = False
        elif mode != "Run" and not paused[0]:
            camera.preview_ready.disconnect(view.set_preview)
            paused[0] = True

    window.modes.mode_changed.connect(follow)
    return workspace
