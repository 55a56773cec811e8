"""The job's state and its operator controls: the one place a job's state is held.

The control methods (pause, resume, stop, estop, interrupt) are thread-safe; the rest runs in the
job's thread. Every state change is emitted as ``events.state_changed``.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from typing import TypeVar

from sorter_gui.cell.job_events import JobEvents
from sorter_gui.cell.job_settings import JobCancelled
from sorter_gui.domain.states import JobState, RecordedState

log = logging.getLogger(__name__)

T = TypeVar("T")
NoteState = Callable[[RecordedState, str], None]  # a pause or its end, for the records


class JobControl:
    def __init__(self, events: JobEvents, retry_interval_s: float) -> None:
        self.events = events
        self.retry_interval_s = retry_interval_s
        self.state = JobState.IDLE
        self.reason = ""
        self.external_stop = ""  # the arm was stopped from elsewhere (the arm panel, a pendant)
        self.interrupted = ""
        self._lock = threading.Lock()
        self._resume = threading.Event()
        self._resume.set()
        self._stop = threading.Event()
        self._estop = threading.Event()

    # --- any thread ------------------------------------------------------------------

    def pause(self) -> None:
        self._resume.clear()

    def resume(self) -> None:
        self._resume.set()

    def stop(self) -> None:
        self._stop.set()
        self._resume.set()

    def estop(self) -> None:
        self._estop.set()
        self.stop()

    def interrupt(self, reason: str) -> None:
        self.interrupted = reason
        self.estop()

    @property
    def paused_requested(self) -> bool:
        return not self._resume.is_set()

    @property
    def stopping(self) -> bool:
        return self._stop.is_set()

    # --- the job's thread ---------------------------------------------------------------

    def check(self) -> None:
        if self._stop.is_set():
            raise JobCancelled

    def set_state(self, state: JobState, reason: str = "") -> None:
        with self._lock:
            self.state = state
            self.reason = reason
        log.info("job %s%s", state.value, f": {reason}" if reason else "")
        self.events.state_changed.emit(state, reason)

    def ended(self) -> tuple[JobState, str]:
        """The state and reason a cancelled job ends with."""
        if self.interrupted:
            return JobState.INTERRUPTED, self.interrupted
        if self._estop.is_set():
            return JobState.STOPPED, "emergency stop"
        if self.external_stop:
            return JobState.STOPPED, f"arm stopped: {self.external_stop}"
        return JobState.STOPPED, "stopped by operator"

    def wait_if_paused(self, note: NoteState) -> None:
        """Between picks: paused by the operator until resumed."""
        if self._resume.is_set():
            return
        previous = self.state
        self.set_state(JobState.PAUSED, "paused by operator")
        note(RecordedState.PAUSED, "paused by operator")
        self._resume.wait()
        self.check()
        note(RecordedState.RUNNING, "resumed by operator")
        self.set_state(previous)

    def pause_until_resumed(self, reason: str) -> None:
        """Paused with ``reason`` until the operator (or the CLI's retry) resumes."""
        self._resume.clear()
        self.set_state(JobState.PAUSED, reason)
        self._resume.wait()
        self.check()

    def wait_out(
        self,
        attempt: Callable[[], T],
        retryable: tuple[type[BaseException], ...],
        what: str,
        limit_s: float | None = None,
        failing: BaseException | None = None,
        note: NoteState | None = None,
    ) -> T:
        """``attempt()`` until it succeeds. While it fails with a ``retryable`` error the job is
        paused with the reason (retried every ``retry_interval_s``); stop and e-stop end the
        wait; after ``limit_s`` of failures the error is raised (a fault). ``failing``: an error
        already seen, so the job shows the pause before the first (possibly slow) attempt.
        ``note``: where the pause and its end are recorded."""
        previous: JobState | None = None
        first_failure: float | None = None

        def pause_for(exc: BaseException) -> None:
            nonlocal previous
            reason = f"{what}: {exc} (waiting for it to come back)"
            if previous is None:
                previous = self.state
            if (self.state, self.reason) != (JobState.PAUSED, reason):
                self.set_state(JobState.PAUSED, reason)
                if note is not None:
                    note(RecordedState.PAUSED, reason)

        if failing is not None:
            first_failure = time.monotonic()
            pause_for(failing)
        while True:
            try:
                result = attempt()
            except retryable as exc:
                now = time.monotonic()
                first_failure = first_failure or now
                if limit_s is not None and now - first_failure > limit_s:
                    raise
                pause_for(exc)
                if self._stop.wait(self.retry_interval_s):
                    raise JobCancelled from None
                continue
            if previous is not None:
                log.info("%s back after %.1f s", what, time.monotonic() - (first_failure or 0))
                if note is not None:
                    note(RecordedState.RUNNING, f"{what} is back")
                self.set_state(previous)
            return result
