"""Remote control of the cell, Qt-free: the cell's state as the line sees it, its Local / Remote
mode, who may do what, and the :class:`RemoteCell` surface a server drives.

The line's state machine (:class:`CellState`) is coarser than the job's: every working phase is
``running``; an emergency stop makes the cell ``faulted`` until ResetFault. Commands that start or
move anything are refused unless the cell is in Remote mode and the caller's role has the right;
Stop and EmergencyStop are always accepted from a signed-in user. Every command is thread-safe and
is answered with a text (or :class:`Refused`, carrying why)."""

from __future__ import annotations

import enum
import logging
import threading
from dataclasses import dataclass
from typing import Protocol

from psygnal import Signal, SignalGroup

from sorter_gui.domain.states import JobState

log = logging.getLogger(__name__)


class CellState(enum.StrEnum):
    IDLE = "Idle"
    RUNNING = "Running"
    PAUSED = "Paused"
    STOPPED = "Stopped"
    FAULTED = "Faulted"
    INTERRUPTED = "Interrupted"


CELL_STATES = tuple(CellState)  # the order of the published state number


class ControlMode(enum.StrEnum):
    LOCAL = "Local"
    REMOTE = "Remote"


class RemoteRole(enum.StrEnum):
    """A remote user's role (the users file): what its commands may do."""

    VIEWER = "viewer"
    OPERATOR = "operator"
    ENGINEER = "engineer"


class Command(enum.StrEnum):
    START = "Start"
    PAUSE = "Pause"
    RESUME = "Resume"
    STOP = "Stop"
    EMERGENCY_STOP = "EmergencyStop"
    RESET_FAULT = "ResetFault"
    SELECT_RECIPE = "SelectRecipe"


ALWAYS = frozenset((Command.STOP, Command.EMERGENCY_STOP))  # any signed-in user, any mode
RIGHTS: dict[RemoteRole, frozenset[Command]] = {
    RemoteRole.VIEWER: ALWAYS,
    RemoteRole.OPERATOR: ALWAYS
    | {Command.START, Command.PAUSE, Command.RESUME, Command.RESET_FAULT},
    RemoteRole.ENGINEER: frozenset(Command),
}


class Refused(Exception):
    """A command refused: ``access`` when the mode or the caller's role forbids it, else the
    cell cannot do it now (the message says why)."""

    def __init__(self, text: str, access: bool = False) -> None:
        super().__init__(text)
        self.access = access


@dataclass(frozen=True)
class Caller:
    """Who sent a command: a user of the users file, or ``None`` (anonymous)."""

    name: str | None
    role: RemoteRole | None

    def __str__(self) -> str:
        return f"{self.name} ({self.role})" if self.name else "anonymous"


def check_access(command: Command, caller: Caller, mode: ControlMode) -> None:
    """Raise :class:`Refused` (access) unless ``caller`` may send ``command`` in ``mode``."""
    if caller.role is None:
        raise Refused(f"{command}: anonymous sessions are read only; sign in", access=True)
    if command not in RIGHTS[caller.role]:
        raise Refused(f"{command}: user {caller} has no right to it", access=True)
    if command not in ALWAYS and mode is not ControlMode.REMOTE:
        raise Refused(
            f"{command}: the cell is in Local mode (switch it to Remote at the window)",
            access=True,
        )


def cell_state_of(job: JobState) -> CellState:
    if job is JobState.PAUSED:
        return CellState.PAUSED
    if job is JobState.DONE or job is JobState.IDLE or job is JobState.NEEDS_OPERATOR:
        return CellState.IDLE
    if job is JobState.STOPPED:
        return CellState.STOPPED
    if job is JobState.FAULTED:
        return CellState.FAULTED
    if job is JobState.INTERRUPTED:
        return CellState.INTERRUPTED
    return CellState.RUNNING


class CellFeed(SignalGroup):
    """What a remote cell reports (any thread): its state, its mode, each new job."""

    state_changed = Signal(str, str)  # CellState, reason
    mode_changed = Signal(str, str)  # ControlMode, who switched it
    job_started = Signal(object)  # the new job (a SortJob: its events, its id)
    recipe_changed = Signal(str)


@dataclass(frozen=True)
class CellStatus:
    """The slowly changing part of the cell, read by a poll."""

    arm_connected: bool
    estopped: bool
    alarms: tuple[int, ...]
    camera_fps: float
    detector: str
    model: str
    catalogue: tuple[str, ...]
    recipe: str


@dataclass(frozen=True)
class StartOptions:
    resume: int | None = None  # continue this unfinished job instead of a new one
    max_retries: int | None = None  # the config's unless given


class CellTracker:
    """The cell's state and mode, held once, thread-safe; changes go out on ``feed``."""

    def __init__(self, mode: ControlMode = ControlMode.LOCAL) -> None:
        self.feed = CellFeed()
        self._lock = threading.Lock()
        self._state = CellState.IDLE
        self._reason = ""
        self._mode = mode
        self._estop_latched = False

    @property
    def state(self) -> tuple[CellState, str]:
        with self._lock:
            return self._state, self._reason

    @property
    def mode(self) -> ControlMode:
        return self._mode

    def set_mode(self, mode: ControlMode, who: str) -> None:
        with self._lock:
            changed = mode is not self._mode
            self._mode = ControlMode(mode)
        if changed:
            log.info("control mode %s (switched by %s)", mode, who)
            self.feed.mode_changed.emit(str(mode), who)

    def _set(self, state: CellState, reason: str) -> None:
        with self._lock:
            if (state, reason) == (self._state, self._reason):
                return
            self._state, self._reason = state, reason
        self.feed.state_changed.emit(str(state), reason)

    def on_job_state(self, job: JobState, reason: str) -> None:
        """A job's state change (the job's thread)."""
        state = cell_state_of(job)
        with self._lock:
            latched = self._estop_latched
        if latched:  # the cell stays faulted until ResetFault, whatever the job says
            return
        if job is JobState.DONE or job is JobState.NEEDS_OPERATOR:
            reason = reason or f"job {job.value}"
        self._set(state, reason)

    def on_estop(self, who: str) -> None:
        with self._lock:
            self._estop_latched = True
        self._set(CellState.FAULTED, f"emergency stop ({who})")

    def on_fault(self, reason: str) -> None:
        self._set(CellState.FAULTED, reason)

    def reset(self) -> None:
        with self._lock:
            self._estop_latched = False
        self._set(CellState.IDLE, "fault reset")


class RemoteCell(Protocol):
    """What a server drives: the headless cell (:mod:`sorter_gui.cell.remote_headless`) or the
    window's (:mod:`sorter_gui.cell.remote_gui`). Every method is safe from any thread; a command
    returns the text for the operator or raises :class:`Refused`."""

    tracker: CellTracker

    def start(self, options: StartOptions, caller: Caller) -> str: ...

    def pause(self, caller: Caller) -> str: ...

    def resume(self, caller: Caller) -> str: ...

    def stop(self, caller: Caller) -> str: ...

    def emergency_stop(self, caller: Caller) -> str: ...

    def reset_fault(self, caller: Caller) -> str: ...

    def select_recipe(self, name: str, caller: Caller) -> str: ...

    def status(self) -> CellStatus: ...
