"""Helpers shared by the whole test suite (and the soak benchmark's fault injectors).

Imported by name, ``from support import wait_until``: pytest puts ``tests/`` on ``sys.path``
for the rootdir ``conftest.py`` (the folders hold no ``__init__.py``), as it does each test
module's own folder for ``camera_fixtures`` and ``dobot_fixtures``.
"""

from __future__ import annotations

import sqlite3
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from sorter_gui.hardware.camera import Camera, CameraDisconnected, Frame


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
