"""Proposing the next photos to label: every unlabelled capture scored by the cell's current
detector for how unsure it is (:mod:`sorter_gui.vision.uncertainty`), in a thread of its own
(each photo is a detection pass), most uncertain first. Cancelled by stopping the thread."""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence

from PySide6.QtCore import QObject, QThread, Signal, Slot

from sorter_gui.cell.detector_service import DetectorService
from sorter_gui.cell.threads import OneRequestService
from sorter_gui.teach.captures import CapturedFrame, CaptureFolder
from sorter_gui.teach.proposals import proposals
from sorter_gui.vision.uncertainty import Uncertainty, photo_uncertainty

log = logging.getLogger(__name__)


class ProposalWorker(QObject):
    progress = Signal(int, int)  # photos scored, of
    finished = Signal(object)  # list[Proposal]
    error = Signal(str)

    def __init__(self, detector: DetectorService, folder: CaptureFolder) -> None:
        super().__init__()
        self._detector = detector
        self._folder = folder

    @Slot(object)
    def run(self, request: tuple[Sequence[CapturedFrame], float]) -> None:
        frames, min_angle_confidence = request
        scored: list[tuple[CapturedFrame, Uncertainty]] = []
        try:
            for i, frame in enumerate(frames):
                if QThread.currentThread().isInterruptionRequested():
                    self.error.emit("proposing cancelled")
                    return
                found, threshold = self._detector.candidates_now(self._folder.read(frame))
                scored.append((frame, photo_uncertainty(found, threshold, min_angle_confidence)))
                self.progress.emit(i + 1, len(frames))
        except Exception as exc:  # an unreadable photo, a broken detector: one line for the page
            log.exception("proposing failed")
            self.error.emit(f"propose: {str(exc).splitlines()[0] if str(exc) else exc!r}")
            return
        self.finished.emit(proposals(scored))


class ProposalService(OneRequestService):
    def __init__(
        self,
        detector: DetectorService,
        folder: CaptureFolder,
        min_angle_confidence: Callable[[], float],
        parent: QObject | None = None,
    ) -> None:
        """``min_angle_confidence``: the job's, read at each request (the config may change)."""
        super().__init__(ProposalWorker(detector, folder), "teach-propose", parent)
        self._min_angle_confidence = min_angle_confidence

    def start(self, frames: Sequence[CapturedFrame]) -> bool:  # type: ignore[override]
        """Score ``frames``; False while a ranking is still running."""
        return super().start((list(frames), self._min_angle_confidence()))
