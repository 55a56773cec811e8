"""The detector service: runs on the latest frame only, in its own thread.

Every camera frame is offered (``submit``, from any thread: the camera's grab thread); it
replaces the pending one, and at most one wake-up is queued. So the detector runs back to back
on the newest frame, as fast as it goes and never faster than the camera: a detector quicker
than the camera detects every frame, a slower one skips the frames that came while it worked
instead of building a backlog. The job's own detections go through ``detect_now`` in the job
thread, serialised with the live ones by one lock.
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass

import numpy as np
from PySide6.QtCore import QObject, QThread, Signal, Slot

from sorter_gui.calibration.fiducial_mask import FiducialMask
from sorter_gui.cell.threads import start_worker, stop_thread
from sorter_gui.hardware.camera import Frame
from sorter_gui.vision.detection import Detection, Detector
from sorter_gui.vision.uncertainty import candidate_detector, threshold_in_use

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class DetectionResult:
    frame_id: int
    timestamp_s: float
    detections: tuple[Detection, ...]
    latency_s: float


def detect_off_marks(
    detector: Detector, image: np.ndarray, mask: FiducialMask | None
) -> list[Detection]:
    """``detector``'s detections in ``image``, none of them a fiducial of ``mask``."""
    if mask is None:
        return detector.detect(image)
    return mask.off_marks(detector.detect(mask.paint(image)))


class DetectWorker(QObject):
    result_ready = Signal(object)  # DetectionResult
    error = Signal(str)
    _wake = Signal()

    def __init__(
        self, detector: Detector, lock: threading.Lock, mask: FiducialMask | None = None
    ) -> None:
        super().__init__()
        self._detector = detector
        self._mask = mask
        self._detector_lock = lock
        self._pending: Frame | None = None
        self._scheduled = False
        self._lock = threading.Lock()
        self._wake.connect(self._process)
        self.skipped = 0  # frames replaced before the detector got to them
        self.detected = 0  # frames detected

    def submit(self, frame: Frame) -> None:
        with self._lock:
            if self._pending is not None:
                self.skipped += 1
            self._pending = frame
            wake = not self._scheduled
            self._scheduled = True
        if wake:
            self._wake.emit()

    @Slot()
    def _process(self) -> None:
        with self._lock:
            frame, self._pending = self._pending, None
            self._scheduled = False
        if frame is None or QThread.currentThread().isInterruptionRequested():
            return
        t0 = time.monotonic()
        try:
            with self._detector_lock:
                detections = detect_off_marks(self._detector, frame.image, self._mask)
        except Exception as exc:  # a broken detector must not kill the thread
            log.exception("live detection failed")
            self.error.emit(f"detector: {exc}")
            return
        self.detected += 1
        self.result_ready.emit(
            DetectionResult(
                frame.frame_id, frame.timestamp_s, tuple(detections), time.monotonic() - t0
            )
        )


class DetectorService(QObject):
    result_ready = Signal(object)
    error = Signal(str)

    def __init__(
        self,
        detector: Detector,
        parent: QObject | None = None,
        mask: FiducialMask | None = None,
    ) -> None:
        """``mask``: the table's fiducials, kept out of every detection."""
        super().__init__(parent)
        self.detector = detector
        self.mask = mask
        self._lock = threading.Lock()
        self._worker: DetectWorker | None = None
        self._thread: QThread | None = None
        self.live = True
        self.last_latency_s = 0.0

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.isRunning()

    def start(self) -> None:
        if self.running:
            return
        self._worker = DetectWorker(self.detector, self._lock, self.mask)
        self._worker.result_ready.connect(self._on_result)
        self._worker.error.connect(self.error)
        self._thread = start_worker(self._worker, "detector")

    def stop(self, timeout_s: float = 30.0) -> None:
        if self._thread is not None:
            stop_thread(self._thread, timeout_s)
            self._thread = None

    @Slot(object)
    def submit(self, frame: Frame) -> None:
        """Offer a frame for live detection (thread-safe; stale pending frames are dropped)."""
        if self.live and self._worker is not None:
            self._worker.submit(frame)

    @Slot(object)
    def _on_result(self, result: DetectionResult) -> None:
        self.last_latency_s = result.latency_s
        self.result_ready.emit(result)

    def set_detector(self, detector: Detector) -> None:
        """Use another detector from the next detection on (never during one)."""
        with self._lock:
            self.detector = detector
            if self._worker is not None:
                self._worker._detector = detector

    def detect_now(self, image: np.ndarray) -> list[Detection]:
        """Detect in the calling thread (the job's), never concurrently with live detection."""
        t0 = time.monotonic()
        with self._lock:
            detections = detect_off_marks(self.detector, image, self.mask)
        self.last_latency_s = time.monotonic() - t0
        return detections

    def candidates_now(self, image: np.ndarray) -> tuple[list[Detection], float]:
        """The detector's candidates down to a low score (Teach's uncertainty) and the
        threshold it reports parts at, in the calling thread, never concurrently with live
        detection; the detector itself is unchanged."""
        with self._lock:
            probe = candidate_detector(self.detector)
            found = detect_off_marks(probe, image, self.mask)
            return found, threshold_in_use(self.detector)
