"""Helpers shared by the whole test suite (and the soak benchmark's fault injectors).

Imported by name, ``from support import wait_until``: pytest puts ``tests/`` on ``sys.path``
for the rootdir ``conftest.py`` (the folders hold no ``__init__.py``), as it does each test
module's own folder for ``camera_fixtures`` and ``dobot_fixtures``.
"""

from __future__ import annotations

import math
import sqlite3
import sys
import threading
import time
import types
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

from sorter_gui.hardware.camera import Camera, CameraDisconnected, Frame

if TYPE_CHECKING:
    import numpy as np
    import pytest

    from sorter_gui.cell.backends import CellParts
    from sorter_gui.vision.detection import Detection


def wait_until(
    condition: Callable[[], bool], timeout_s: float, what: str, poll_s: float = 0.002
) -> None:
    """Poll ``condition`` until true; fail naming ``what`` after ``timeout_s`` (a hang guard:
    make it generous, the wait ends as soon as the condition holds)."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s:.2f} s waiting for {what}")
        time.sleep(poll_s)


def running_in(thread: threading.Thread, function: Callable[..., Any]) -> bool:
    """Whether ``thread`` is inside ``function`` right now (anywhere on its stack): the event
    "the worker has got into the blocking call" without guessing how long that takes."""
    code = getattr(function, "__code__", None) or function.__func__.__code__  # type: ignore[attr-defined]
    frame = sys._current_frames().get(thread.ident or -1)
    while frame is not None:
        if frame.f_code is code:
            return True
        frame = frame.f_back
    return False


class VirtualClock:
    """Time for the simulation's own code that only passes when the code waits: installed in a
    module (its ``time.monotonic``) and handed out as the events it waits on, so a test checks
    the simulated timing exactly (and at once), never against the machine's speed. For code
    running in the test's own thread only."""

    def __init__(self, start: float = 1000.0) -> None:
        self.now = start

    def monotonic(self) -> float:
        return self.now

    def advance(self, seconds: float) -> None:
        self.now += max(0.0, seconds)

    def install(self, monkeypatch: pytest.MonkeyPatch, module: types.ModuleType) -> None:
        """``module.time`` reads this clock (the rest of the time module as it is)."""
        fake = types.SimpleNamespace(**{n: getattr(time, n) for n in dir(time) if n[0] != "_"})
        fake.monotonic = self.monotonic
        monkeypatch.setattr(module, "time", fake)

    def event(self) -> VirtualEvent:
        return VirtualEvent(self)


class VirtualEvent:
    """A ``threading.Event`` on a :class:`VirtualClock`: a wait that runs out advances the clock
    by its timeout instead of sleeping."""

    def __init__(self, clock: VirtualClock) -> None:
        self._clock = clock
        self._flag = False

    def set(self) -> None:
        self._flag = True

    def clear(self) -> None:
        self._flag = False

    def is_set(self) -> bool:
        return self._flag

    def wait(self, timeout: float | None = None) -> bool:
        if not self._flag:
            if timeout is None:
                raise AssertionError("an endless wait on a virtual clock: nothing would end it")
            self._clock.advance(timeout)
        return self._flag


class UnpluggableCamera(Camera):
    """A real camera with a fault injector for tests and the soak benchmark: after
    :meth:`unplug`, grabs raise :class:`CameraDisconnected` (as a pulled cable does) for the
    given seconds, then frames come again. Everything else is the wrapped camera's."""

    def __init__(self, camera: Camera) -> None:
        self.camera = camera
        self.name = camera.name
        self._back_at = 0.0
        self._lock = threading.Lock()
        self.unplugs = 0

    def unplug(self, seconds: float) -> None:
        with self._lock:
            self._back_at = time.monotonic() + seconds
            self.unplugs += 1

    @property
    def unplugged(self) -> bool:
        with self._lock:
            return time.monotonic() < self._back_at

    def open(self) -> None:
        self.camera.open()

    def close(self) -> None:
        self.camera.close()

    @property
    def is_open(self) -> bool:
        return self.camera.is_open

    def grab(self, timeout_s: float = 1.0) -> Frame:
        if self.unplugged:
            time.sleep(min(timeout_s, 0.05))  # a grab on a gone device fails after a moment
            raise CameraDisconnected(f"{self.name} unplugged (fault injected)")
        return self.camera.grab(timeout_s)

    def info(self) -> dict[str, Any]:
        return self.camera.info()

    def __getattr__(self, name: str) -> Any:  # mapping(), geometry … of the simulated camera
        return getattr(self.camera, name)


@contextmanager
def records_locked(path: Path) -> Iterator[sqlite3.Connection]:
    """Hold the write lock of a records file from another connection while the block runs (as
    a database tool in the middle of a long write does)."""
    conn = sqlite3.connect(path, isolation_level=None)
    conn.execute("BEGIN IMMEDIATE")
    try:
        yield conn
    finally:
        conn.execute("ROLLBACK")
        conn.close()


def unlisted_parts(world: Any, summary: dict[str, Any]) -> list[Any]:
    """The catalogue parts still on the simulated table (``world``) that no place a job's
    summary points the operator to lies on (within a part's length of its centre): a part left
    (``left``), or an obstacle it drew and listed (``obstacles``: two parts of a heap seen as
    one thing of no part's size are one)."""
    places = [*summary.get("left", []), *summary.get("obstacles", [])]
    return [
        part
        for part in world.parts
        if not world.is_stranger(part)
        and not any(math.dist(part.center, (e["x_mm"], e["y_mm"])) < part.length_mm for e in places)
    ]


def run_sort_job(
    cell: CellParts, detect: Callable[[np.ndarray], list[Detection]]
) -> dict[str, Any]:
    """A sorting job on the built ``cell`` with ``detect``, its camera and arm opened and closed
    around it (the job's modules imported here: the sim and hardware tests need none of them)."""
    from sorter_gui.cell.job import SortJob
    from sorter_gui.cell.job_cli import DirectArm, direct_capture
    from sorter_gui.cell.planner_service import plan_function

    cell.camera.open()
    cell.arm.connect()
    try:
        return SortJob(
            cell.job_settings(),
            capture=direct_capture(cell.camera),
            detect=detect,
            plan_fn=plan_function(cell.config.planner),
            arm=DirectArm(cell.arm),
        ).run()
    finally:
        cell.arm.close()
        cell.camera.close()
