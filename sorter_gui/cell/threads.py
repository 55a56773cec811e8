"""Worker threads: QObject worker + ``moveToThread``, stopped cooperatively, never terminated.

Every thread started here is registered so tests can check that none is left running.
"""

from __future__ import annotations

import gc
import logging
import warnings
import weakref

from PySide6.QtCore import QObject, QThread, QTimer, Signal, Slot

log = logging.getLogger(__name__)

_threads: weakref.WeakSet[QThread] = weakref.WeakSet()


def start_worker(worker: QObject, name: str) -> QThread:
    """Move ``worker`` to a new thread named ``name`` and start its event loop."""
    thread = QThread()
    thread.setObjectName(name)
    worker.moveToThread(thread)
    _threads.add(thread)
    thread.start()
    return thread


def stop_thread(thread: QThread, timeout_s: float = 5.0) -> bool:
    """Ask the thread to stop (interruption flag + quit) and wait; True when it has ended."""
    if not thread.isRunning():
        return True
    thread.requestInterruption()
    thread.quit()
    ok = thread.wait(int(timeout_s * 1000))
    if not ok:
        log.error("thread %s did not stop within %.1f s", thread.objectName(), timeout_s)
    return ok


class OneRequestService(QObject):
    """A worker (with ``run(request)`` and ``progress``/``finished``/``error`` signals) in a
    thread of its own, one request at a time: ``start`` is refused while one runs; its signals
    arrive in the service's thread."""

    progress = Signal(int, int)
    finished = Signal(object)
    error = Signal(str)
    _run = Signal(object)

    def __init__(self, worker: QObject, name: str, parent: QObject | None = None) -> None:
        super().__init__(parent)
        self._worker = worker
        worker.progress.connect(self.progress)  # type: ignore[attr-defined]
        worker.finished.connect(self._on_done)  # type: ignore[attr-defined]
        worker.error.connect(self._on_error)  # type: ignore[attr-defined]
        self._run.connect(worker.run)  # type: ignore[attr-defined]
        self._thread = start_worker(worker, name)
        self.busy = False

    def start(self, request: object) -> bool:
        """Hand ``request`` to the worker; False while the last one is still running."""
        if self.busy:
            return False
        self.busy = True
        self._run.emit(request)
        return True

    @Slot(object)
    def _on_done(self, result: object) -> None:
        self.busy = False
        self.finished.emit(result)

    @Slot(str)
    def _on_error(self, message: str) -> None:
        self.busy = False
        self.error.emit(message)

    def stop(self) -> None:
        stop_thread(self._thread, 60.0)


def running_threads() -> list[str]:
    """Names of registered threads still running."""
    names = []
    for thread in list(_threads):
        try:
            if thread.isRunning():
                names.append(thread.objectName())
        except RuntimeError:  # the C++ object is already gone
            continue
    return names


def leaked_qt_objects() -> list[str]:
    """Registered threads still running and QTimers (made from Python) still active; what a
    test or a shut-down application must not leave behind."""
    found = [f"thread '{name}' still running" for name in running_threads()]
    with warnings.catch_warnings():
        # isinstance() on some library objects (torch's deprecated aliases) warns
        warnings.simplefilter("ignore")
        timers = [obj for obj in gc.get_objects() if isinstance(obj, QTimer)]
    for obj in timers:
        try:
            active = obj.isActive()
        except RuntimeError:  # deleted on the C++ side
            continue
        if active:
            parent = obj.parent()
            owner = type(parent).__name__ if parent is not None else "no parent"
            found.append(f"timer ({owner}, every {obj.interval()} ms) still active")
    return found
