"""pylon's process-wide hazards, guarded: the removal callback, closing cameras still grabbing
at interpreter exit, and a Python SIGALRM handler over pylon's own."""

from __future__ import annotations

import atexit
import logging
import signal
import weakref
from collections.abc import Callable
from typing import Any

from pypylon import pylon

from sorter_gui.hardware.camera import Camera

log = logging.getLogger(__name__)


class RemovalHandler(pylon.ConfigurationEventHandler):
    """Sets a flag when pylon reports the device removed. Never raises: an exception escaping
    a pylon handler would stop grabbing."""

    def __init__(self, on_removed: Callable[[], None]) -> None:
        super().__init__()
        self._on_removed = on_removed

    def OnCameraDeviceRemoved(self, camera: Any) -> None:
        try:
            self._on_removed()
        except Exception:
            log.exception("removal handler failed")


#: Cameras open now (BaslerCamera adds itself in open() and leaves in close()).
open_cameras: weakref.WeakSet[Camera] = weakref.WeakSet()


@atexit.register
def _close_all_at_exit() -> None:
    # Interpreter exit while pylon is still grabbing aborts the process (exit 134); a
    # forgotten close() must not turn into a crash.
    for camera in list(open_cameras):
        try:
            camera.close()
        except Exception:
            log.exception("closing %s at exit failed", camera)


def check_sigalrm() -> None:
    # Seen with pypylon 26.10 (strace): pylon times its internal waits with SIGALRM timers and
    # its own handler. With a Python SIGALRM handler installed over it (signal.alarm,
    # pytest-timeout's default method) those signals reached Python instead: a grab failed with
    # that handler's exception, or never returned.
    handler = signal.getsignal(signal.SIGALRM)
    if callable(handler):
        log.warning(
            "a Python SIGALRM handler is installed (%r); pylon times its waits with SIGALRM, "
            "so grabs may fail or hang: use timers that do not rely on signals",
            handler,
        )
