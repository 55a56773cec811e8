"""The camera service: a grab loop in its own thread, frames out as signals and a latest slot."""

from __future__ import annotations

import logging
import time
from collections.abc import Callable

from PySide6.QtCore import QObject, Qt, QThread, Signal, Slot

from sorter_gui.cell.frames import LatestFrame, RateMeter, make_preview
from sorter_gui.cell.threads import start_worker, stop_thread
from sorter_gui.hardware.camera import Camera, CameraDisconnected, CameraError, Frame

log = logging.getLogger(__name__)


class GrabWorker(QObject):
    """Lives in the grab thread. ``run`` loops until the thread's interruption is requested."""

    frame_grabbed = Signal(object)  # Frame, emitted in the grab thread
    preview_ready = Signal(object)  # Preview
    error = Signal(str)
    stopped = Signal()

    def __init__(self, camera: Camera, latest: LatestFrame, preview_width: int) -> None:
        super().__init__()
        self._camera = camera
        self._latest = latest
        self._preview_width = preview_width
        self.meter = RateMeter()

    @Slot()
    def run(self) -> None:
        thread = QThread.currentThread()
        backoff = 0.2
        lost = False
        try:
            while not thread.isInterruptionRequested():
                try:
                    if not self._camera.is_open:
                        self._camera.open()
                        log.info("camera %s open", self._camera.name)
                        backoff = 0.2
                    frame = self._camera.grab(timeout_s=0.5)
                except TimeoutError:
                    continue
                except CameraDisconnected as exc:
                    # The backend reconnects on later grabs, with its own back-off: keep
                    # calling grab, report the loss once.
                    if thread.isInterruptionRequested():
                        break
                    if not lost:
                        log.error("camera: %s (waiting for it to come back)", exc)
                        self.error.emit(f"camera: {exc}")
                        lost = True
                    self._sleep_interruptible(thread, 0.1)
                    continue
                except CameraError as exc:
                    if thread.isInterruptionRequested():
                        break
                    log.error("camera: %s (retrying in %.1f s)", exc, backoff)
                    self.error.emit(f"camera: {exc}")
                    self._camera.close()
                    self._sleep_interruptible(thread, backoff)
                    backoff = min(backoff * 2, 5.0)
                    continue
                if lost:
                    log.info("camera %s is back", self._camera.name)
                    lost = False
                self.meter.tick(frame.timestamp_s)
                self._latest.put(frame)
                self.frame_grabbed.emit(frame)
                self.preview_ready.emit(make_preview(frame, self._preview_width))
        finally:
            self._camera.close()
            self.stopped.emit()

    @staticmethod
    def _sleep_interruptible(thread: QThread, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline and not thread.isInterruptionRequested():
            QThread.msleep(20)


class CameraService(QObject):
    """Owns the camera and its grab thread. Signals are delivered to receivers' threads."""

    preview_ready = Signal(object)  # Preview, queued to the receiver's thread
    error = Signal(str)
    running_changed = Signal(bool)
    _start_signal = Signal()

    def __init__(self, camera: Camera, preview_width: int = 1280, parent: QObject | None = None):
        super().__init__(parent)
        self.camera = camera
        self.latest = LatestFrame()
        self._preview_width = preview_width
        self._worker: GrabWorker | None = None
        self._thread: QThread | None = None
        self._listeners: list[Callable[[Frame], None]] = []

    def add_frame_listener(self, listener: Callable[[Frame], None]) -> None:
        """Call ``listener(frame)`` in the grab thread for every frame (it must be quick and
        thread-safe, e.g. :meth:`DetectorService.submit`)."""
        self._listeners.append(listener)

    def _forward(self, frame: Frame) -> None:
        for listener in self._listeners:
            listener(frame)

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.isRunning()

    @property
    def fps(self) -> float:
        return self._worker.meter.rate() if self._worker else 0.0

    def start(self) -> None:
        if self.running:
            return
        worker = GrabWorker(self.camera, self.latest, self._preview_width)
        worker.preview_ready.connect(self.preview_ready)
        worker.frame_grabbed.connect(self._forward, Qt.ConnectionType.DirectConnection)
        worker.error.connect(self.error)
        self._worker = worker
        self._thread = start_worker(worker, "camera-grab")
        # queued into the grab thread: run() starts once the thread's event loop is up
        self._start_signal.connect(worker.run)
        self._start_signal.emit()
        self._start_signal.disconnect(worker.run)
        self.running_changed.emit(True)

    def stop(self, timeout_s: float = 5.0) -> None:
        if self._thread is None:
            return
        self._thread.requestInterruption()
        self.camera.close()  # wakes a blocked grab
        stop_thread(self._thread, timeout_s)
        self._thread = None
        self.running_changed.emit(False)

    def capture_after(self, after_s: float, timeout_s: float = 5.0) -> Frame:
        """A frame taken at or after ``after_s`` (time.monotonic()); for the job thread."""
        if not self.running:
            raise RuntimeError("the camera is not running")
        return self.latest.wait_after(after_s, timeout_s)
