"""The headless cell a server drives (``sorter-job --serve``): the camera and the arm opened
once, one :class:`~sorter_gui.cell.job.SortJob` at a time in its own thread, no Qt.

Losing the server never touches the arm: nothing here runs when a client or the server goes;
only a command or :meth:`close` does."""

from __future__ import annotations

import dataclasses
import logging
import threading
import time
from pathlib import Path
from typing import Any

from sorter_gui.cell.backends import CellParts, describe_detector, make_detector, make_parts
from sorter_gui.cell.job import SortJob
from sorter_gui.cell.job_cli import DirectArm, direct_capture
from sorter_gui.cell.planner_service import plan_function
from sorter_gui.cell.recipes import load_recipe
from sorter_gui.cell.records import JobRecords, RecordsError
from sorter_gui.cell.remote import (
    Caller,
    CellStatus,
    CellTracker,
    Command,
    ControlMode,
    Refused,
    StartOptions,
    check_access,
)
from sorter_gui.cell.sim_table import keep_world_beside
from sorter_gui.domain.states import RESUMABLE_STATES, JobState

log = logging.getLogger(__name__)


class HeadlessCell:
    """``parts`` opened by :meth:`open`; jobs recorded in ``records`` (None: not recorded)."""

    def __init__(
        self,
        parts: CellParts,
        records: JobRecords | None,
        recipes: Path | None = None,
        mode: ControlMode = ControlMode.LOCAL,
    ) -> None:
        self.parts = parts
        self.records = records
        self.recipes = recipes
        self.tracker = CellTracker(mode)
        self.job: SortJob | None = None
        self.summary: dict[str, Any] | None = None
        self.recipe = ""
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()
        self._estopped = False
        self._frames: list[float] = []
        self._alarms: tuple[int, ...] = ()

    # --- life -----------------------------------------------------------------------------

    def open(self) -> None:
        self.parts.camera.open()
        try:
            self.parts.arm.connect()
        except BaseException:
            self.parts.camera.close()
            raise

    def close(self) -> None:
        """Stop a running job and wait for it; then close the arm and the camera."""
        job, thread = self.job, self._thread
        if job is not None and thread is not None and thread.is_alive():
            job.stop()
            thread.join(30.0)
        self.parts.arm.close()
        self.parts.camera.close()

    @property
    def running(self) -> bool:
        return self.job is not None and not self.job.state.finished

    def wait(self, timeout_s: float | None = None) -> bool:
        """Wait for the running job's thread to end; True when none runs."""
        thread = self._thread
        if thread is not None:
            thread.join(timeout_s)
            return not thread.is_alive()
        return True

    # --- commands -------------------------------------------------------------------------

    def start(self, options: StartOptions, caller: Caller) -> str:
        check_access(Command.START, caller, self.tracker.mode)
        with self._lock:
            if self.running:
                raise Refused("Start: a job is already running")
            if self._thread is not None:  # an ended job's thread closes its records first
                self._thread.join(10.0)
                if self._thread.is_alive():
                    raise Refused("Start: the last job is still closing its records")
            if self._estopped:
                raise Refused("Start: the emergency stop is active (ResetFault first)")
            settings = self.parts.job_settings()
            if options.max_retries is not None:
                settings = dataclasses.replace(settings, max_retries=options.max_retries)
            self._check_resume(options.resume)
            job = SortJob(
                settings,
                capture=self._capture(),
                detect=self.parts.detector.detect,
                plan_fn=plan_function(self.parts.config.planner),
                arm=DirectArm(self.parts.arm),
                records=self.records,
                resume=options.resume,
            )
            job.events.state_changed.connect(self.tracker.on_job_state)
            self.tracker.feed.job_started.emit(job)
            self.job, self.summary = job, None
            self._thread = threading.Thread(target=self._run, args=(job,), name="remote-job")
            self._thread.start()
        what = "a new job" if options.resume is None else f"job {options.resume} again"
        log.warning("remote start by %s: %s", caller, what)
        return f"started {what} (asked by {caller})"

    def _check_resume(self, resume: int | None) -> None:
        if resume is None:
            if self.records is not None and self.parts.world is not None:
                keep_world_beside(self.parts.world, self.records, None)
            return
        if self.records is None:
            raise Refused("Start: resuming a job needs the job records")
        try:
            self.records.mark_interrupted()
            state = self.records.job(resume)["state"]
        except KeyError:
            raise Refused(f"Start: no job {resume} in the records") from None
        except RecordsError as exc:
            raise Refused(f"Start: {exc}") from None
        if state not in RESUMABLE_STATES:
            raise Refused(f"Start: job {resume} is {state}; it cannot be resumed")
        if self.parts.world is not None:
            keep_world_beside(self.parts.world, self.records, resume)

    def _capture(self):
        capture = direct_capture(self.parts.camera)

        def timed(after_s: float):
            frame = capture(after_s)
            self._frames = [*self._frames[-9:], time.monotonic()]
            return frame

        return timed

    def _run(self, job: SortJob) -> None:
        try:
            self.summary = job.run()
        except BaseException as exc:  # never leave the line waiting on a job that died
            log.exception("remote job failed")
            job.fault(f"{type(exc).__name__}: {exc}")
            self.summary = {"state": JobState.FAULTED.value, "reason": str(exc)}
            job.events.finished.emit(self.summary)

    def _job_or_refuse(self, command: Command) -> SortJob:
        if not self.running or self.job is None:
            raise Refused(f"{command}: no job is running")
        return self.job

    def pause(self, caller: Caller) -> str:
        check_access(Command.PAUSE, caller, self.tracker.mode)
        self._job_or_refuse(Command.PAUSE).pause()
        return f"pausing after the current pick (asked by {caller})"

    def resume(self, caller: Caller) -> str:
        check_access(Command.RESUME, caller, self.tracker.mode)
        self._job_or_refuse(Command.RESUME).resume()
        return f"resumed (asked by {caller})"

    def stop(self, caller: Caller) -> str:
        check_access(Command.STOP, caller, self.tracker.mode)
        log.warning("remote stop by %s", caller)
        if not self.running or self.job is None:
            return "no job is running (nothing to stop)"
        self.job.stop()
        return f"stopping after the current pick (asked by {caller})"

    def emergency_stop(self, caller: Caller) -> str:
        check_access(Command.EMERGENCY_STOP, caller, self.tracker.mode)
        if self.job is not None:
            self.job.estop()
        self._estopped = True
        try:
            self.parts.arm.emergency_stop()
        except Exception as exc:  # the e-stop must be answered whatever the driver does
            log.error("emergency stop: the driver failed: %s", exc)
        log.warning("EMERGENCY STOP by %s", caller)
        self.tracker.on_estop(str(caller))
        return f"emergency stop: the arm is stopped (asked by {caller}); ResetFault to go on"

    def reset_fault(self, caller: Caller) -> str:
        check_access(Command.RESET_FAULT, caller, self.tracker.mode)
        if self.running:
            raise Refused("ResetFault: a job is running (stop it first)")
        with self._lock:
            self._estopped = False
            try:
                self.parts.arm.clear_alarms()
            except Exception as exc:
                raise Refused(f"ResetFault: the arm's alarms could not be cleared: {exc}") from None
        self.tracker.reset()
        log.warning("fault reset by %s", caller)
        return f"fault reset (asked by {caller}); the cell is idle"

    def select_recipe(self, name: str, caller: Caller) -> str:
        check_access(Command.SELECT_RECIPE, caller, self.tracker.mode)
        with self._lock:
            if self.running:
                raise Refused("SelectRecipe: a job is running (wait for it to end)")
            config = load_recipe(self.recipes, name, self.parts.config)
            detector = self.parts.detector
            if (config.detector, config.part_names) != (
                self.parts.config.detector,
                self.parts.config.part_names,
            ):
                detector = make_detector(config)
            catalogue = make_parts(config, detector)
            self.parts.config, self.parts.detector = config, detector
            self.parts.parts, self.parts.bins = catalogue, catalogue.bins
            self.recipe = name
        log.warning("recipe %s selected by %s", name, caller)
        self.tracker.feed.recipe_changed.emit(name)
        return f"recipe {name} selected (asked by {caller})"

    # --- reading ----------------------------------------------------------------------------

    def status(self) -> CellStatus:
        frames = self._frames
        fps = 0.0
        if len(frames) >= 2 and time.monotonic() - frames[-1] < 5.0:
            fps = (len(frames) - 1) / max(frames[-1] - frames[0], 1e-6)
        short, full = describe_detector(self.parts.detector, self.parts.config)
        try:
            connected = self.parts.arm.is_connected()
            with self._lock:  # the arm is read only between jobs (a job owns its link)
                if connected and not self.running:
                    self._alarms = tuple(self.parts.arm.alarms())
        except Exception:
            connected = False
        return CellStatus(
            arm_connected=connected,
            estopped=self._estopped,
            alarms=self._alarms,
            camera_fps=fps,
            detector=short,
            model=full,
            catalogue=tuple(self.parts.catalogue.names),
            recipe=self.recipe,
        )
