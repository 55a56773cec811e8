"""Scoring a newly trained model against the cell's current detector on the held-out images,
in a thread of its own (loading and running a model takes seconds).

The new model runs with the cell's detector settings (steps, score threshold, device); the
current one is the live detector itself, through :meth:`DetectorService.detect_now` (never at
the same time as a live detection).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from pathlib import Path

from PySide6.QtCore import QObject, QThread, Signal, Slot

from sorter_gui.cell.detector_service import DetectorService
from sorter_gui.cell.threads import OneRequestService
from sorter_gui.config import DetectorConfig
from sorter_gui.teach.compare import Comparison, score_model
from sorter_gui.teach.models import detector_parts, model_parts
from sorter_gui.vision.dataset import CocoDataset

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class EvaluationJob:
    model: Path  # the new checkpoint
    val: Path  # the held-out dataset folder
    settings: DetectorConfig


class _Cancelled(Exception):
    pass


class EvaluationWorker(QObject):
    progress = Signal(int, int)  # images done, of
    finished = Signal(object)  # Comparison
    error = Signal(str)

    def __init__(self, current: DetectorService) -> None:
        super().__init__()
        self._current = current

    def _check(self) -> None:
        if QThread.currentThread().isInterruptionRequested():
            raise _Cancelled

    @Slot(object)
    def run(self, job: EvaluationJob) -> None:
        try:
            # deferred: torch loads only when a model is scored
            from sorter_gui.vision.diffddet import load_detector

            dataset = CocoDataset.load(job.val)
            s = job.settings
            new = load_detector(job.model, s.device, s.steps, s.score_threshold)
            new_parts = model_parts(job.model)
            current_parts = detector_parts(self._current.detector)
            total = 2 * len(dataset.images)
            found_new, found_cur = {}, {}
            t_new = t_cur = 0.0
            for i, entry in enumerate(dataset.images):
                self._check()
                image = dataset.read_image(entry)
                t0 = time.perf_counter()
                found_new[entry.id] = new.detect(image)
                t1 = time.perf_counter()
                self.progress.emit(2 * i + 1, total)
                found_cur[entry.id] = self._current.detect_now(image)
                t_new += t1 - t0
                t_cur += time.perf_counter() - t1
                self.progress.emit(2 * i + 2, total)
            n = max(1, len(dataset.images))
            result = Comparison(
                images=len(dataset.images),
                ground_truth=len(dataset.annotations),
                parts=dataset.categories,
                new=score_model("new", dataset, found_new, new_parts, t_new / n),
                current=score_model("current", dataset, found_cur, current_parts, t_cur / n),
            )
        except _Cancelled:
            self.error.emit("evaluation cancelled")
            return
        except Exception as exc:  # a bad model or dataset: one line for the window
            log.exception("evaluation failed")
            self.error.emit(f"evaluation: {str(exc).splitlines()[0] if str(exc) else exc!r}")
            return
        self.finished.emit(result)


class EvaluationService(OneRequestService):
    """Scores in a thread of its own; ``start(job)`` takes an :class:`EvaluationJob`."""

    def __init__(self, current: DetectorService, parent: QObject | None = None) -> None:
        super().__init__(EvaluationWorker(current), "teach-evaluate", parent)
