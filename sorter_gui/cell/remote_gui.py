"""The window's cell as a server drives it: each command is run in the GUI thread (where the
cell's services live) and waited for; the e-stop goes straight to the arm's own lane. The
window switches Local / Remote on :attr:`GuiCell.tracker`."""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Callable
from concurrent.futures import Future
from pathlib import Path
from typing import Any, TypeVar

from PySide6.QtCore import QObject, Signal, Slot

from sorter_gui.cell.job import SortJob
from sorter_gui.cell.recipes import load_recipe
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
from sorter_gui.cell.services import CellServices
from sorter_gui.config import ConfigError

log = logging.getLogger(__name__)
T = TypeVar("T")
GUI_TIMEOUT_S = 10.0


class _GuiThread(QObject):
    """Runs callables in the thread it lives in (the GUI's)."""

    _call = Signal(object, object)

    def __init__(self) -> None:
        super().__init__()
        self._call.connect(self._run)

    @Slot(object, object)
    def _run(self, fn: Callable[[], Any], future: Future[Any]) -> None:
        try:
            future.set_result(fn())
        except BaseException as exc:
            future.set_exception(exc)

    def run(self, fn: Callable[[], T]) -> T:
        future: Future[T] = Future()
        self._call.emit(fn, future)
        try:
            return future.result(GUI_TIMEOUT_S)
        except TimeoutError:
            raise Refused(f"the window did not answer within {GUI_TIMEOUT_S:.0f} s") from None


class GuiCell:
    def __init__(
        self, services: CellServices, recipes: Path | None, mode: ControlMode = ControlMode.LOCAL
    ) -> None:
        self.services = services
        self.recipes = recipes
        self.tracker = CellTracker(mode)
        self.recipe = ""
        self._gui = _GuiThread()
        self._estop_by: str | None = None
        services.job.new_job_hooks.append(self._on_new_job)
        # the window's own E-STOP button and its reset reach the line's state too
        services.arm.estop_changed.connect(self._on_estop)

    def _on_estop(self, active: bool) -> None:
        if active:
            who, self._estop_by = self._estop_by or "the window", None
            self.tracker.on_estop(who)
        else:
            self.tracker.reset()

    def _on_new_job(self, job: SortJob) -> None:
        job.events.state_changed.connect(self.tracker.on_job_state)
        self.tracker.feed.job_started.emit(job)

    def start(self, options: StartOptions, caller: Caller) -> str:
        check_access(Command.START, caller, self.tracker.mode)
        if self.services.arm.estopped:
            raise Refused("Start: the emergency stop is active (ResetFault first)")

        def start() -> bool:
            job = self.services.job
            settings = job.settings
            if options.max_retries is not None:
                job.settings = dataclasses.replace(settings, max_retries=options.max_retries)
            try:
                return job.start(options.resume)
            finally:
                job.settings = settings

        if not self._gui.run(start):
            raise Refused(f"Start: {self.services.job.last_error}")
        what = "a new job" if options.resume is None else f"job {options.resume} again"
        log.warning("remote start by %s: %s", caller, what)
        return f"started {what} (asked by {caller})"

    def _job(self, command: Command) -> Any:
        if not self.services.job.running:
            raise Refused(f"{command}: no job is running")
        return self.services.job

    def pause(self, caller: Caller) -> str:
        check_access(Command.PAUSE, caller, self.tracker.mode)
        self._job(Command.PAUSE).pause()
        log.warning("remote pause by %s", caller)
        return f"pausing after the current pick (asked by {caller})"

    def resume(self, caller: Caller) -> str:
        check_access(Command.RESUME, caller, self.tracker.mode)
        self._job(Command.RESUME).resume()
        log.warning("remote resume by %s", caller)
        return f"resumed (asked by {caller})"

    def stop(self, caller: Caller) -> str:
        check_access(Command.STOP, caller, self.tracker.mode)
        log.warning("remote stop by %s", caller)
        if not self.services.job.running:
            return "no job is running (nothing to stop)"
        self.services.job.stop()
        return f"stopping after the current pick (asked by {caller})"

    def emergency_stop(self, caller: Caller) -> str:
        check_access(Command.EMERGENCY_STOP, caller, self.tracker.mode)
        self._estop_by = str(caller)
        self.services.job.estop()  # the arm's e-stop lane, from this thread, nothing waited for
        log.warning("EMERGENCY STOP by %s", caller)
        self.tracker.on_estop(str(caller))
        return f"emergency stop: the arm is stopped (asked by {caller}); ResetFault to go on"

    def reset_fault(self, caller: Caller) -> str:
        check_access(Command.RESET_FAULT, caller, self.tracker.mode)
        if self.services.job.running:
            raise Refused("ResetFault: a job is running (stop it first)")
        self._gui.run(self.services.arm.reset_estop)  # (the tracker is reset through it)
        log.warning("fault reset by %s", caller)
        return f"fault reset (asked by {caller}); the cell is idle"

    def select_recipe(self, name: str, caller: Caller) -> str:
        check_access(Command.SELECT_RECIPE, caller, self.tracker.mode)
        if self.services.job.running:
            raise Refused("SelectRecipe: a job is running (wait for it to end)")
        config = load_recipe(self.recipes, name, self.services.parts.config)
        try:
            self._gui.run(lambda: self.services.apply_config(config))
        except ConfigError as exc:
            raise Refused(f"SelectRecipe: {exc}") from None
        self.recipe = name
        log.warning("recipe %s selected by %s", name, caller)
        self.tracker.feed.recipe_changed.emit(name)
        return f"recipe {name} selected (asked by {caller})"

    def status(self) -> CellStatus:
        s = self.services
        short, full = s.detector_description()
        return CellStatus(
            arm_connected=s.arm.connected,
            estopped=s.arm.estopped,
            alarms=tuple(s.arm.last_alarms),
            camera_fps=float(s.camera.fps),
            detector=short,
            model=full,
            catalogue=tuple(s.parts.catalogue.names),
            recipe=self.recipe,
        )
