"""Job controls: Start, Pause/Resume, Stop, the always-visible E-STOP, progress and times;
Accept shift while the job is paused for a camera that moved since calibration."""

from __future__ import annotations

import time

from PySide6.QtCore import Qt, QTimer, Slot
from PySide6.QtGui import QKeySequence, QShortcut
from PySide6.QtWidgets import QHBoxLayout, QLabel, QProgressBar, QPushButton, QWidget

from sorter_gui.cell.job_events import JobCounts
from sorter_gui.cell.job_service import JobService
from sorter_gui.domain.states import JobState


class JobPanel(QWidget):
    def __init__(self, job: JobService, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.job = job
        self.start_button = QPushButton("Start")
        self.pause_button = QPushButton("Pause")
        self.pause_button.setCheckable(True)
        self.stop_button = QPushButton("Stop")
        self.accept_shift_button = QPushButton("Accept shift")
        self.accept_shift_button.setToolTip(
            "The camera moved since calibration (the reason in the status bar says how far): "
            "go on with the mapping corrected by the measured shift. To recalibrate instead: "
            "Stop, calibrate, then resume the job. Resume looks again (a camera put back passes)."
        )
        self.estop_button = QPushButton("E-STOP")
        self.estop_button.setObjectName("estop")
        self.estop_button.setMinimumSize(120, 48)
        self.estop_button.setStyleSheet(
            "QPushButton#estop { background: #d00000; color: white; font-weight: bold;"
            " font-size: 18px; border: 3px solid #700000; border-radius: 6px; }"
        )
        self.estop_button.setToolTip("Emergency stop (Esc): stops the arm at once")
        self.progress = QProgressBar()
        self.progress.setFormat("no job yet")
        self.progress.setRange(0, 1)
        self.progress.setValue(0)
        self.counts = QLabel("found 0 · done 0 · failed 0 · retried 0")
        self.times = QLabel("elapsed 0:00 · remaining —")
        self.state_label = QLabel(JobState.IDLE)
        self.state_label.setMinimumWidth(90)

        layout = QHBoxLayout(self)
        for w in (self.start_button, self.pause_button, self.stop_button, self.accept_shift_button):
            layout.addWidget(w)
        layout.addWidget(self.state_label)
        layout.addWidget(self.progress, 1)
        layout.addWidget(self.counts)
        layout.addWidget(self.times)
        layout.addWidget(self.estop_button)

        self.start_button.clicked.connect(self._start)
        self.pause_button.toggled.connect(self._pause_toggled)
        self.stop_button.clicked.connect(job.stop)
        self.accept_shift_button.clicked.connect(self._accept_shift)
        self.estop_button.clicked.connect(job.estop)
        self.estop_shortcut = QShortcut(QKeySequence(Qt.Key.Key_Escape), self)
        self.estop_shortcut.setContext(Qt.ShortcutContext.ApplicationShortcut)
        self.estop_shortcut.activated.connect(job.estop)
        job.state_changed.connect(self.on_state)
        job.counts_changed.connect(self.on_counts)
        self._counts = JobCounts()  # the job's, as last reported (it holds them)
        self._state = JobState.IDLE  # as last reported
        self._clock = QTimer(self)
        self._clock.timeout.connect(self._tick)
        self._clock.start(500)
        self._update_buttons()

    def stop(self) -> None:
        self._clock.stop()

    def _start(self) -> None:
        self._counts = JobCounts()
        self.progress.setRange(0, 1)
        self.progress.setValue(0)
        self.pause_button.setChecked(False)
        self.job.start()
        self._update_buttons()

    def _pause_toggled(self, checked: bool) -> None:
        if checked:
            self.job.pause()
            self.pause_button.setText("Resume")
        else:
            self.job.resume()
            self.pause_button.setText("Pause")

    def _accept_shift(self) -> None:
        self.job.accept_drift()
        self._update_buttons()

    @Slot(object, str)
    def on_state(self, state: JobState, reason: str) -> None:
        self._state = state
        self.state_label.setText(state)
        self.state_label.setToolTip(reason)
        if state.finished:
            self.pause_button.setChecked(False)
        self._update_buttons()

    @Slot(object)
    def on_counts(self, counts: JobCounts) -> None:
        self._counts = counts
        if counts.planned:
            self.progress.setFormat("%v / %m picks")
            self.progress.setRange(0, max(1, counts.planned))
            self.progress.setValue(min(self.progress.maximum(), counts.made))
        self.counts.setText(
            f"found {counts.found} · done {counts.done} · failed {counts.failed} · "
            f"retried {counts.retried}"
        )

    @Slot()
    def _tick(self) -> None:
        started = self.job.started_at
        if started is None:
            return
        if self.job.running:
            elapsed = time.monotonic() - started
            per_pick = self._counts.seconds_per_pick
            remaining = "—" if per_pick is None else _clock(per_pick * self._counts.left)
            self.times.setText(f"elapsed {_clock(elapsed)} · remaining {remaining}")
        elif self.job.summary is not None:
            self.times.setText(f"took {_clock(self.job.summary['wall_seconds'])}")

    def _update_buttons(self) -> None:
        running = self.job.running
        self.start_button.setEnabled(not running)
        self.pause_button.setEnabled(running)
        self.stop_button.setEnabled(running)
        # the shift is set before the pause is shown: offered once the pause has arrived here
        drifted = running and self._state is JobState.PAUSED and self.job.drift_pending
        self.accept_shift_button.setVisible(drifted)
        self.accept_shift_button.setEnabled(drifted)
        self.estop_button.setEnabled(True)  # always


def _clock(seconds: float) -> str:
    s = round(seconds)
    return f"{s // 60}:{s % 60:02d}"
