"""The planner: the GA as a cancellable worker streaming generations as signals.

``plan_function`` adapts the planner config to the job's ``PlanFn``; :class:`PlannerService`
runs one or more methods (e.g. plain GA and NN-seeded GA, the paper's Fig. 8) for the plan panel.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable, Sequence

from PySide6.QtCore import QObject, QThread, Signal, Slot

from sorter_gui.cell.job_settings import PlanFn
from sorter_gui.cell.threads import start_worker, stop_thread
from sorter_gui.config import PlannerConfig
from sorter_gui.planning import GenerationStats, PlanProblem, PlanResult, plan

log = logging.getLogger(__name__)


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
    generation = Signal(int, str, object)  # run id, method, GenerationStats
    finished = Signal(int, str, object)  # run id, method, PlanResult
    failed = Signal(int, str, str)  # run id, method, message
    all_done = Signal(int)  # run id

    @Slot(int, object, object, object, object)
    def run(
        self,
        run_id: int,
        problem: PlanProblem,
        methods: Sequence[str],
        config: PlannerConfig,
        cancel: threading.Event,
    ) -> None:
        thread = QThread.currentThread()

        def should_stop() -> bool:
            return cancel.is_set() or thread.isInterruptionRequested()

        for method in methods:
            if should_stop():
                break
            try:
                result = plan_function(config, method)(
                    problem, lambda s, m=method: self.generation.emit(run_id, m, s), should_stop
                )
            except Exception as exc:  # a planner error ends this run, not the thread
                log.exception("planner %s failed", method)
                self.failed.emit(run_id, method, str(exc))
                continue
            self.finished.emit(run_id, method, result)
        self.all_done.emit(run_id)


class PlannerService(QObject):
    """Plans in its own thread, one run (a problem and the methods to plan it with) at a time.
    Each run has an id, returned by :meth:`run` and carried by every signal of that run, so a
    listener tells a cancelled run's last generations from the next run's."""

    generation = Signal(int, str, object)
    finished = Signal(int, str, object)
    failed = Signal(int, str, str)
    all_done = Signal(int)
    _run = Signal(int, object, object, object, object)

    def __init__(self, config: PlannerConfig, parent: QObject | None = None) -> None:
        super().__init__(parent)
        self.config = config
        self._cancel = threading.Event()  # the latest run's
        self._last_run = 0
        self._done_run = 0
        self._worker: PlanWorker | None = None
        self._thread: QThread | None = None

    @property
    def running(self) -> bool:
        return self._thread is not None

    @property
    def busy(self) -> bool:
        """A run was asked for and has not ended yet."""
        return self._done_run < self._last_run

    def start(self) -> None:
        if self._thread is not None:
            return
        self._done_run = self._last_run  # runs asked for before a restart never end
        self._worker = PlanWorker()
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

    def run(self, problem: PlanProblem, methods: Sequence[str] = ("ga", "ga-nn")) -> int:
        """Plan ``problem`` with each method in turn (signals stream the generations); a run
        still going is cancelled first. Returns the new run's id."""
        if self._thread is None:
            raise RuntimeError("the planner service is not running")
        self._cancel.set()
        self._cancel = threading.Event()
        self._last_run += 1
        self._run.emit(self._last_run, problem, tuple(methods), self.config, self._cancel)
        return self._last_run

    def cancel(self) -> None:
        """Cancel the latest run (between generations: it ends with its best so far)."""
        self._cancel.set()

    @Slot(int)
    def _on_done(self, run_id: int) -> None:
        self._done_run = max(self._done_run, run_id)
        self.all_done.emit(run_id)
