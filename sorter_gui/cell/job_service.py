"""The GUI's sorting job: :class:`~sorter_gui.cell.job.SortJob` run in its own thread, its
camera / detector / arm calls routed through the services.

The service is the GUI's one adapter to the job's events: each of its Qt signals is connected
to the job's psygnal signal of the same name and emitted in the job's thread; the service lives
in the GUI thread, so Qt queues each to its receivers there, in the order the job emitted them.
A job event reaches a widget's slot in two hops: the job's signal, then the service's."""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from typing import Any

from PySide6.QtCore import QObject, QThread, Signal, Slot

from sorter_gui.cell.arm_service import ArmService
from sorter_gui.cell.camera_service import CameraService
from sorter_gui.cell.detector_service import DetectorService
from sorter_gui.cell.job import SortJob
from sorter_gui.cell.job_events import JobEvents
from sorter_gui.cell.job_settings import JobSettings, PlanFn
from sorter_gui.cell.records import JobRecords, RecordsError
from sorter_gui.cell.sim_table import keep_world_beside
from sorter_gui.cell.threads import start_worker, stop_thread
from sorter_gui.domain.states import RESUMABLE_STATES, JobState, RecordedState
from sorter_gui.hardware.backend import SimulatedTable

log = logging.getLogger(__name__)


class _JobRunner(QObject):
    """Lives in the job thread: runs one job per ``run`` call."""

    @Slot(object)
    def run(self, job: SortJob) -> None:
        try:
            job.run()
        except BaseException as exc:  # never leave the window waiting on a job that died
            log.exception("job thread failed")
            reason = f"{type(exc).__name__}: {exc}"
            job.fault(reason)
            job.events.finished.emit({"state": JobState.FAULTED.value, "reason": reason})


class JobService(QObject):
    """Start / pause / resume / stop / e-stop sorting jobs, or continue an unfinished one
    (``start(resume=job_id)``). One job at a time. ``world``: the simulated table, kept beside
    the records so that a job on it can be resumed after the process was killed."""

    # the job's events (:class:`~sorter_gui.cell.job_events.JobEvents`), on the GUI thread
    state_changed = Signal(object, str)  # JobState, reason
    detected = Signal(int, object, object)  # round, Frame, tuple[PickTask, ...]
    generation = Signal(int, object)  # round, GenerationStats of the job's own planner
    planned = Signal(object)  # PlannedRound
    pick_changed = Signal(object)  # PickOutcome
    counts_changed = Signal(object)  # JobCounts
    verified = Signal(int, object, object)  # round, Frame, remaining tasks
    looked = Signal(int, object, object)  # round, Frame, TableLook (room, strangers)
    needs_operator = Signal(object, object)  # the last Frame, each part left (dicts)
    resumed = Signal(int, int, object)  # job id, session, settled earlier attempts
    drift_checked = Signal(object, object)  # Frame, DriftReading (the camera against fiducials)
    finished = Signal(object)  # summary dict
    _run = Signal(object)

    def __init__(
        self,
        settings: JobSettings,
        camera: CameraService,
        detector: DetectorService,
        arm: ArmService,
        plan_fn: PlanFn,
        records: JobRecords | None = None,
        capture_timeout_s: float = 10.0,
        parent: QObject | None = None,
        world: SimulatedTable | None = None,
    ) -> None:
        super().__init__(parent)
        self.settings = settings
        self.camera = camera
        self.detector = detector
        self.arm = arm
        self.plan_fn = plan_fn
        self.records = records
        self.capture_timeout_s = capture_timeout_s
        self.job: SortJob | None = None
        self.started_at: float | None = None
        self.summary: dict[str, Any] | None = None
        self.world = world
        self.last_error = ""
        self._runner: _JobRunner | None = None
        self._thread: QThread | None = None
        # called with each new job before it runs (any thread may then listen to its events)
        self.new_job_hooks: list[Callable[[SortJob], None]] = []
        # connected first, so the summary is here when any other receiver of it runs
        self.finished.connect(self._on_finished)

    def start_thread(self) -> None:
        if self._thread is not None:
            return
        runner = _JobRunner()
        self._run.connect(runner.run)
        self._runner = runner
        self._thread = start_worker(runner, "job")

    def shutdown(self, timeout_s: float = 15.0) -> None:
        if self.running and self.job is not None:
            self.job.stop()
        if self._thread is not None:
            stop_thread(self._thread, timeout_s)
            self._thread = None

    @property
    def state(self) -> JobState:
        """The job's state, as the job holds it (idle before the first job)."""
        return JobState.IDLE if self.job is None else self.job.state

    @property
    def reason(self) -> str:
        return "" if self.job is None else self.job.reason

    @property
    def running(self) -> bool:
        """A job was started and has not ended (it may not have left ``idle`` yet)."""
        return self.job is not None and not self.job.state.finished

    def _relay(self, events: JobEvents) -> None:
        """Each of the job's signals emits the service's Qt signal of the same name."""
        for name in events:
            qt_signal = getattr(self, name)
            # a closure, not ``qt_signal.emit``: psygnal holds a bound method only weakly
            getattr(events, name).connect(lambda *args, emit=qt_signal.emit: emit(*args))

    def interrupted_job(self) -> dict[str, Any] | None:
        """Mark jobs whose process is gone ``interrupted``; the latest job when it is one (to
        offer resuming it), else None. A records problem is logged, not raised."""
        if self.records is None:
            return None
        try:
            self.records.mark_interrupted()
            latest = self.records.latest_job()
        except RecordsError as exc:
            log.error("job records: %s", exc)
            return None
        return (
            latest if latest is not None and latest["state"] == RecordedState.INTERRUPTED else None
        )

    def _refuse(self, why: str) -> bool:
        self.last_error = why
        log.error("cannot start: %s", why)
        return False

    def _prepare_records(self, resume: int | None) -> bool:
        if self.records is None:
            return resume is None or self._refuse("resuming a job needs the job records")
        try:
            if resume is not None:
                state = self.records.job(resume)["state"]
                if state not in RESUMABLE_STATES:
                    return self._refuse(f"job {resume} is {state}; it cannot be resumed")
            if self.world is not None:
                keep_world_beside(self.world, self.records, resume)
        except KeyError:
            return self._refuse(f"no job {resume} in {self.records.path}")
        except RecordsError as exc:
            return self._refuse(str(exc))
        return True

    def not_ready(self) -> str | None:
        """Why a job cannot start now, or None."""
        if self.running:
            return "a job is already running"
        if self.arm.estopped:
            return "the emergency stop is active (reset it first)"
        if not self.camera.running or self.camera.latest.latest() is None:
            return "no frames from the camera yet"
        if not self.arm.connected:
            return "the arm is not connected"
        return None

    def start(self, resume: int | None = None) -> bool:
        """Start a job (``resume``: continue that unfinished job); False (with the reason in
        ``last_error`` and the log) when one runs or the cell is not ready."""
        self.last_error = ""
        if (why := self.not_ready()) is not None:
            return self._refuse(why)
        if not self._prepare_records(resume):
            return False
        self.start_thread()
        self.job = SortJob(
            self.settings,
            capture=lambda after: self.camera.capture_after(after, self.capture_timeout_s),
            detect=self.detector.detect_now,
            plan_fn=self.plan_fn,
            arm=self.arm.lane(),
            records=self.records,
            resume=resume,
        )
        self._relay(self.job.events)
        for hook in self.new_job_hooks:
            hook(self.job)
        self.summary = None
        self.started_at = time.monotonic()
        self._run.emit(self.job)
        return True

    def pause(self) -> None:
        if self.job is not None:
            self.job.pause()

    def resume(self) -> None:
        if self.job is not None:
            self.job.resume()

    def stop(self) -> None:
        if self.job is not None:
            self.job.stop()

    @property
    def drift_pending(self) -> bool:
        """The job is paused for a camera that moved: the shift can be accepted."""
        return self.job is not None and self.job.drift.pending is not None

    def accept_drift(self) -> None:
        """Accept the camera's measured shift: the job corrects its mapping and goes on."""
        if self.job is not None:
            self.job.drift.accept()

    def estop(self) -> None:
        """E-stop: mark the job (so it reads the aborted motion as an e-stop), then stop the
        arm through its own lane, in this thread, ahead of anything queued."""
        if self.job is not None:
            self.job.estop()
        self.arm.emergency_stop()

    def interrupt(self, reason: str) -> None:
        """The process is going away (a signal): the running job ends ``interrupted`` so it
        can be resumed, and the arm is stopped first, as by :meth:`estop`."""
        if self.job is not None:
            self.job.interrupt(reason)
        self.arm.emergency_stop()

    @Slot(object)
    def _on_finished(self, summary: dict[str, Any]) -> None:
        self.summary = summary
