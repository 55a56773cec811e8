"""The planner: the GA as a cancellable worker streaming generations as signals.

``plan_function`` adapts the planner config to the job's ``PlanFn``; :class:`PlannerService`
runs one or more methods (e.g. plain GA and NN-seeded GA, the paper's Fig. 8) for the plan panel.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable, Sequence

from PySide6.QtCore import QObject, QThread, Signal, Slot

from sorter_gui.cell.threads import start_worker, stop_thread
from sorter_gui.config import PlannerConfig
from sorter_gui.planning import GenerationStats, PlanProblem, PlanResult, plan

log = logging.getLogger(__name__)

PlanFn = Callable[[PlanProblem, Callable[[GenerationStats], None], Callable[[], bool]], PlanResult]


def plan_function(config: PlannerConfig, method: str | None = None) -> PlanFn:
    def run(
        problem: PlanProblem,
        on_generation: Callable[[GenerationStats], None],
        should_stop: Callable[[], bool],
    ) -> PlanResult:
        return plan(
            problem,
            method or config.method,
            generations=config.generations,
            population=config.population,
            seed=0 if config.seed is None else config.seed,
            patience=config.patience,
            crossover_probability=config.crossover_probability,
            mutation_probability=config.mutation_probability,
            on_generation=on_generation,
            should_stop=should_stop,
        )

    return run


class PlanWorker(QObject):
    generation = Signal(str, object)  # method, GenerationStats
    finished = Signal(str, object)  # method, PlanResult
    failed = Signal(str, str)  # method, message
    all_done = Signal()

    def __init__(self, cancel: threading.Event) -> None:
        super().__init__()
        self._cancel = cancel

    @Slot(object, object, object)
    def run(self, problem: PlanProblem, methods: Sequence[str], config: PlannerConfig) -> None:
        thread = QThread.currentThread()

        def should_stop() -> bool:
            return self._cancel.is_set() or thread.isInterruptionRequested()

        for method in methods:
            if should_stop():
                break
            try:
                result = plan_function(config, method)(
                    problem, lambda s, m=method: self.generation.emit(m, s), should_stop
                )
            except Exception as exc:  # a planner error ends this run, not the thread
                log.exception("planner %s failed", method)
                self.failed.emit(method, str(exc))
                continue
            self.finished.emit(method, result)
        self.all_done.emit()


class PlannerService(QObject):
    generation = Signal(str, object)
    finished = Signal(str, object)
    failed = Signal(str, str)
    all_done = Signal()
    _run = Signal(object, object, object)

    def __init__(self, config: PlannerConfig, parent: QObject | None = None) -> None:
        super().__init__(parent)
        self.config = config
        self._cancel = threading.Event()
        self._worker: PlanWorker | None = None
        self._thread: QThread | None = None
        self.busy = False

    def start(self) -> None:
        if self._thread is not None:
            return
        self._worker = PlanWorker(self._cancel)
        self._worker.generation.connect(self.generation)
        self._worker.finished.connect(self.finished)
        self._worker.failed.connect(self.failed)
        self._worker.all_done.connect(self._on_done)
        self._run.connect(self._worker.run)
        self._thread = start_worker(self._worker, "planner")

    def stop(self, timeout_s: float = 10.0) -> None:
        self._cancel.set()
        if self._thread is not None:
            stop_thread(self._thread, timeout_s)
            self._thread = None

    def run(self, problem: PlanProblem, methods: Sequence[str] = ("ga", "ga-nn")) -> None:
        """Plan ``problem`` with each method in turn (signals stream the generations)."""
        if self._thread is None:
            raise RuntimeError("the planner service is not running")
        self._cancel.clear()
        self.busy = True
        self._run.emit(problem, tuple(methods), self.config)

    def cancel(self) -> None:
        self._cancel.set()

    @Slot()
    def _on_done(self) -> None:
        self.busy = False
        self.all_done.emit()
