"""The operator window (the paper's Fig. 4): live view, plan, arm, job controls, log, status.

It only wires cell services to panels; the services are built and owned by ``app.py``.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from PySide6.QtCore import Qt, QTimer, Slot
from PySide6.QtGui import QAction, QCloseEvent
from PySide6.QtWidgets import (
    QLabel,
    QMainWindow,
    QSplitter,
    QTabWidget,
    QVBoxLayout,
    QWidget,
)

from sorter_gui.calibration.mapping import PlanarMapping
from sorter_gui.cell.detector_service import DetectionResult
from sorter_gui.cell.job_events import PlannedRound
from sorter_gui.cell.services import CellServices
from sorter_gui.config import AppConfig, ConfigError
from sorter_gui.domain.states import JobState
from sorter_gui.hardware.camera import Frame
from sorter_gui.planning import GenerationStats, PlanProblem, PlanResult
from sorter_gui.widgets.arm_panel import ArmPanel
from sorter_gui.widgets.calibration_dialog import CalibrationDialog
from sorter_gui.widgets.history_view import HistoryView
from sorter_gui.widgets.job_panel import JobPanel
from sorter_gui.widgets.live_view import LiveView
from sorter_gui.widgets.log_panel import LogPanel
from sorter_gui.widgets.modeless import show_modeless
from sorter_gui.widgets.modes import ModeStack
from sorter_gui.widgets.needs_operator import NeedsOperatorDialog
from sorter_gui.widgets.plan_panel import REFERENCE_RUNS, PlanPanel
from sorter_gui.widgets.settings_dialog import SettingsDialog
from sorter_gui.widgets.teach.workspace import teach_workspace

log = logging.getLogger(__name__)

BIN_HALF_MM = 20.0


class MainWindow(QMainWindow):
    def __init__(self, services: CellServices, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.services = s = services
        self.setWindowTitle("sorter — vision-guided sorting cell")
        self.last_plan: PlannedRound | None = None
        self._reference_runs: dict[int, int] = {}  # planner run id → the round it plots
        self._latest_reference = 0
        self.live_detections = True

        self.view = LiveView()
        self.plan_panel = PlanPanel()
        self.arm_panel = ArmPanel(s.arm, s.list_ports, s.parts.config.arm.speed_mm_s)
        self.job_panel = JobPanel(s.job)
        self.log_panel = LogPanel()
        tabs = QTabWidget()
        tabs.addTab(self.plan_panel, "Plan")
        tabs.addTab(self.arm_panel, "Arm")
        self.tabs = tabs
        right = QSplitter(Qt.Orientation.Vertical)
        right.addWidget(tabs)
        right.addWidget(self.log_panel)
        right.setSizes([600, 200])
        split = QSplitter(Qt.Orientation.Horizontal)
        split.addWidget(self.view)
        split.addWidget(right)
        split.setStretchFactor(0, 3)
        split.setStretchFactor(1, 2)
        split.setSizes([900, 600])
        central = QWidget()
        layout = QVBoxLayout(central)
        layout.addWidget(self.job_panel)
        self.modes = ModeStack(split)  # Run; Teach is built when first opened
        self.modes.add_mode("Teach", lambda: teach_workspace(self))
        layout.addWidget(self.modes, 1)
        self.setCentralWidget(central)

        self.status_labels = {k: QLabel() for k in ("camera", "view", "detector", "arm", "job")}
        for label in self.status_labels.values():
            label.setContentsMargins(6, 0, 6, 0)
            self.statusBar().addPermanentWidget(label)
        self._status_timer = QTimer(self)
        self._status_timer.timeout.connect(self.update_status)
        self._status_timer.start(500)
        self._build_menu()
        self._wire()
        self._show_bins()
        self.update_status()

    # --- set-up -------------------------------------------------------------------------

    def _build_menu(self) -> None:
        file_menu = self.menuBar().addMenu("&File")
        self.settings_action = QAction("&Settings…", self)
        self.settings_action.triggered.connect(self.open_settings)
        file_menu.addAction(self.settings_action)
        self.history_action = QAction("Job &history…", self)
        self.history_action.triggered.connect(self.open_history)
        self.history_action.setEnabled(self.services.records is not None)
        file_menu.addAction(self.history_action)
        quit_action = QAction("&Quit", self)
        quit_action.triggered.connect(self.close)
        file_menu.addAction(quit_action)
        tools = self.menuBar().addMenu("&Tools")
        self.calibrate_action = QAction("&Calibrate camera to arm…", self)
        self.calibrate_action.triggered.connect(self.open_calibration)
        tools.addAction(self.calibrate_action)
        self.compare_action = QAction("Run the &GAs again on the shown round", self)
        self.compare_action.triggered.connect(self.compare_planners)
        tools.addAction(self.compare_action)
        view_menu = self.menuBar().addMenu("&View")
        fit = QAction("&Fit image", self)
        fit.triggered.connect(self.view.fit)
        view_menu.addAction(fit)
        live = QAction("&Live detections", self, checkable=True, checked=True)
        live.toggled.connect(self._set_live)
        view_menu.addAction(live)

    def _wire(self) -> None:
        s = self.services
        s.camera.preview_ready.connect(self.view.set_preview)
        s.camera.error.connect(self.on_device_error)
        s.arm.error.connect(self.on_device_error)
        s.detector.result_ready.connect(self.on_live_detections)
        s.log_bridge.record.connect(self.log_panel.append_record)
        # the job's events straight to the widgets that show them
        s.job.detected.connect(self.view.on_job_detected)
        s.job.detected.connect(self.plan_panel.on_job_detected)
        s.job.generation.connect(self.plan_panel.on_job_generation)
        s.job.planned.connect(self.plan_panel.show_plan)
        s.job.planned.connect(self.view.on_job_planned)
        s.job.planned.connect(self.on_job_planned)
        s.job.pick_changed.connect(self.plan_panel.table.on_pick)
        s.job.pick_changed.connect(self.view.on_pick)
        s.job.looked.connect(self.view.on_job_looked)
        s.job.needs_operator.connect(self.on_needs_operator)
        s.job.state_changed.connect(self.on_job_state)
        s.job.finished.connect(self.on_job_finished)
        s.planner.generation.connect(self.on_compare_generation)
        s.planner.finished.connect(self.on_compare_finished)
        s.planner.all_done.connect(self.on_compare_done)
        self.plan_panel.compare_requested.connect(self.compare_planners)

    @property
    def mapping(self) -> PlanarMapping:
        """The calibration in use (the calibration dialog may replace it)."""
        return self.services.parts.mapping

    def _pixels(self, xy: Any) -> np.ndarray:
        return self.mapping.table_to_pixel(np.asarray(xy, dtype=float).reshape(-1, 2))

    def _show_bins(self) -> None:
        """The cell's bins in the view, and its parts' names and colours in the overlays."""
        parts = self.services.parts
        self.view.detection_layer.set_catalogue(parts.catalogue)
        self.view.plan_layer.set_catalogue(parts.catalogue)
        bins = parts.parts.bin_points() if parts.parts is not None else parts.bins
        names = list(bins)
        pixels = self._pixels([bins[n][:2] for n in names])
        first = next(iter(bins.values()))
        a, b = self._pixels([first[:2], (first[0] + BIN_HALF_MM, first[1])])
        self.view.plan_layer.set_bins(
            {n: (float(p[0]), float(p[1])) for n, p in zip(names, pixels, strict=True)},
            math.dist(a, b),
        )

    # --- live ---------------------------------------------------------------------------

    @Slot(str)
    def on_device_error(self, message: str) -> None:
        """Camera and arm errors (already in the log) flash in the status bar too."""
        self.statusBar().showMessage(message, 8000)

    def _set_live(self, on: bool) -> None:
        self.live_detections = on
        self.services.detector.live = on
        if not on:
            self.view.detection_layer.set_detections(())

    @Slot(object)
    def on_live_detections(self, result: DetectionResult) -> None:
        if self.live_detections:
            self.view.show_live_detections(result.detections)

    # --- job ----------------------------------------------------------------------------

    @Slot(object)
    def on_job_planned(self, plan: PlannedRound) -> None:
        """The round's parts to the reference GAs (the panels show the plan themselves)."""
        self.last_plan = plan
        self._run_reference_gas(plan)

    @property
    def last_problem(self) -> PlanProblem | None:
        return None if self.last_plan is None else self.last_plan.problem

    @Slot(object, str)
    def on_job_state(self, state: JobState, reason: str) -> None:
        self.statusBar().showMessage(f"job {state.value}" + (f": {reason}" if reason else ""))
        self.settings_action.setEnabled(state.finished or state == JobState.IDLE)

    @Slot(object, object)
    def on_needs_operator(self, frame: Frame, left: Sequence[dict[str, Any]]) -> None:
        """The job did what it could: the frame with each part left marked, and why."""
        dialog = NeedsOperatorDialog(frame, left, self)
        dialog.setAttribute(Qt.WidgetAttribute.WA_DeleteOnClose)
        self.needs_operator_dialog = dialog
        dialog.show()

    @Slot(object)
    def on_job_finished(self, summary: dict[str, Any]) -> None:
        world = self.services.parts.world
        if world is not None and len(world.parts) > summary["parts_left"]:
            log.warning(
                "the simulated table still holds %d part(s); the detector saw %d",
                len(world.parts),
                summary["parts_left"],
            )
        picks = summary["picks"]
        log.info(
            "job %s: %d found, %d left; picks done %d, failed %d, retried %d; %.1f s",
            summary["state"],
            summary["parts_found"],
            summary["parts_left"],
            picks["done"],
            picks["failed"],
            picks["retried"],
            summary["wall_seconds"],
        )

    # --- the paper's GA and the NN-seeded GA on the job's parts (Fig. 8) ---------------------

    def _run_reference_gas(self, plan: PlannedRound) -> None:
        """Both GAs on ``plan``'s parts in the planner thread, streaming into the round's plot
        while the job picks (a run still going for an earlier round is cancelled)."""
        if not plan.tasks or not self.services.planner.running:
            return
        for name in REFERENCE_RUNS.values():
            self.plan_panel.plot.remove_run(plan.round, name)
        run_id = self.services.planner.run(plan.problem, tuple(REFERENCE_RUNS))
        self._reference_runs[run_id] = plan.round
        self._latest_reference = run_id
        self.plan_panel.compare_button.setEnabled(False)

    @Slot()
    def compare_planners(self) -> None:
        plan = self.plan_panel.shown_plan or self.last_plan
        if plan is None or not plan.tasks:
            log.warning("no parts planned yet: run a job first")
            return
        if self.services.planner.busy:
            log.warning("the GAs are still running on these parts")
            return
        self._run_reference_gas(plan)

    @Slot(int)
    def on_compare_done(self, run_id: int) -> None:
        self._reference_runs.pop(run_id, None)
        if run_id == self._latest_reference:
            self.plan_panel.compare_button.setEnabled(True)

    @Slot(int, str, object)
    def on_compare_generation(self, run_id: int, method: str, stats: GenerationStats) -> None:
        round = self._reference_runs.get(run_id)
        if round is not None:
            self.plan_panel.plot.add_generation(round, REFERENCE_RUNS.get(method, method), stats)

    @Slot(int, str, object)
    def on_compare_finished(self, run_id: int, method: str, result: PlanResult) -> None:
        if run_id in self._reference_runs:
            log.info(
                "%s on these parts: %.0f mm after %d generations%s",
                REFERENCE_RUNS.get(method, method),
                result.length,
                result.generations,
                " (cancelled)" if result.cancelled else "",
            )

    # --- dialogs ------------------------------------------------------------------------

    @Slot()
    def open_settings(self) -> SettingsDialog:
        dialog = SettingsDialog(
            self.services.parts.config,
            self.services.config_path,
            self,
            template=self.services.config_source,
            parts=self.services.parts.catalogue.names,
        )
        dialog.finished.connect(lambda _: self._settings_closed(dialog))
        show_modeless(dialog)
        return dialog

    def _settings_closed(self, dialog: SettingsDialog) -> None:
        if dialog.saved_config is not None:
            self._apply_config(dialog.saved_config)
        dialog.deleteLater()

    def _apply_config(self, config: AppConfig) -> None:
        """Saved settings: the running cell uses them now, backends at the next start."""
        try:
            later = self.services.apply_config(config)
        except ConfigError as exc:
            log.error("settings saved, but not usable until the next start: %s", exc)
            return
        self.arm_panel.speed.setValue(config.arm.speed_mm_s)
        self._show_bins()
        if later:
            log.warning("settings of %s apply at the next start", ", ".join(later))

    @Slot()
    def open_history(self) -> HistoryView | None:
        if self.services.records is None:
            return None
        view = HistoryView(self.services.records, self, self.services.parts.catalogue)
        self.services.job.finished.connect(view.refresh)
        view.finished.connect(view.deleteLater)
        view.show()
        return view

    @Slot()
    def open_calibration(self) -> None:
        dialog = CalibrationDialog(self.services, self)
        dialog.finished.connect(self._show_bins)  # bins move with a new calibration
        dialog.finished.connect(dialog.deleteLater)
        show_modeless(dialog)

    # --- status ---------------------------------------------------------------------------

    @Slot()
    def update_status(self) -> None:
        s = self.services
        arm = s.arm
        arm_state = (
            "E-STOP"
            if arm.estopped
            else ("alarm " + ",".join(map(str, arm.last_alarms)))
            if arm.last_alarms
            else "connected"
            if arm.connected
            else "disconnected"
        )
        lab = self.status_labels
        size = self.view.frame_size
        frame = f"{size[0]}x{size[1]}" if size else "no frames yet"
        lab["camera"].setText(f"camera {frame} {s.camera.fps:4.1f} fps")
        lab["view"].setText(f"shown {self.view.display_fps:4.1f} fps")
        name, full = s.detector_description()
        lab["detector"].setText(f"detector {name} {1000 * s.detector.last_latency_s:4.0f} ms")
        lab["detector"].setToolTip(full)
        lab["arm"].setText(f"arm {arm_state}")
        lab["arm"].setStyleSheet("color: red; font-weight: bold;" if arm.estopped else "")
        lab["job"].setText(f"job {s.job.state.value}")

    def stop_timers(self) -> None:
        self._status_timer.stop()
        self.view.stop()
        self.plan_panel.plot.stop()
        self.job_panel.stop()
        self.modes.stop()

    def closeEvent(self, event: QCloseEvent) -> None:
        if self.services.job.running or self.services.arm.busy:
            log.warning("window closed with the arm at work: emergency stop, job resumable")
            self.services.job.interrupt("the window was closed during the job")
        self.stop_timers()
        super().closeEvent(event)
