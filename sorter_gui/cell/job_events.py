"""What a running job reports, as typed psygnal signals (no Qt). The CLI, the benchmarks and the
tests connect to them directly; the GUI through one adapter
(:class:`sorter_gui.cell.job_service.JobService`, whose Qt signals are queued to the GUI
thread). Every signal is emitted in the job's thread."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from psygnal import Signal, SignalGroup

from sorter_gui.cell.record_types import PickRecord
from sorter_gui.cell.tasks import PickTask
from sorter_gui.domain.states import JobState, PickStatus
from sorter_gui.hardware.camera import Frame
from sorter_gui.planning import GenerationStats, PlanProblem, PlanResult

Pixel = tuple[float, float]


@dataclass(frozen=True)
class PickOutcome:
    """One pick attempt, as it stands (:class:`~sorter_gui.domain.states.PickStatus`)."""

    task: PickTask
    round: int
    seq: int
    status: PickStatus
    error: str | None = None
    seconds: float = 0.0


@dataclass(frozen=True)
class PlannedRound:
    """One round's plan, whole, as the job made it: what a listener needs to show it without
    rebuilding the problem, reading an order out of task ids or converting millimetres back to
    pixels."""

    round: int
    problem: PlanProblem  # start: where the arm was; items: the tasks in detection order
    tasks: tuple[PickTask, ...]  # in detection order: ``problem.items[i]`` is ``tasks[i]``
    result: PlanResult  # ``result.order`` indexes ``tasks``; its lower bound and GA history
    detection_order_mm: float  # the path length when picking in detection order
    start_px: Pixel | None = None  # the arm's start in the image
    drops_px: tuple[Pixel, ...] = ()  # each task's bin in the image, in detection order

    @property
    def ordered(self) -> tuple[PickTask, ...]:
        """The tasks in the order they are picked."""
        return tuple(self.tasks[i] for i in self.result.order)

    @property
    def ordered_drops_px(self) -> tuple[Pixel, ...]:
        return tuple(self.drops_px[i] for i in self.result.order) if self.drops_px else ()

    @property
    def length_mm(self) -> float:
        return float(self.result.length)

    @property
    def lower_bound_mm(self) -> float:
        """No order of these picks is shorter than this (the assignment relaxation)."""
        return float(self.result.lower_bound)


@dataclass(frozen=True)
class JobCounts:
    """The job's tallies as they stand: what the panels show and the summary reports."""

    found: int = 0  # parts seen by the first detection
    done: int = 0  # picks verified gone
    failed: int = 0  # refused by the arm, or still there at verification
    retried: int = 0  # outcomes of retry rounds
    rejected: int = 0  # parts done into the reject bin
    planned: int = 0  # pick attempts planned so far, every round
    made: int = 0  # pick attempts the arm finished (picked or failed)
    left: int = 0  # attempts of the current round not made yet
    pick_seconds: float = 0.0  # the made attempts' arm time

    @property
    def seconds_per_pick(self) -> float | None:
        return self.pick_seconds / self.made if self.made else None


class JobEvents(SignalGroup):
    state_changed = Signal(JobState, str)  # state, reason
    detected = Signal(int, Frame, tuple)  # round, frame, the tasks (pixel boxes and mm)
    generation = Signal(int, GenerationStats)  # round, one generation of the job's planner
    planned = Signal(PlannedRound)
    pick_changed = Signal(PickOutcome)
    counts_changed = Signal(JobCounts)
    verified = Signal(int, Frame, tuple)  # round, frame, the tasks still on the table
    # round, frame, the look sorted out (grasp_room.TableLook: parts' room, strangers)
    looked = Signal(int, Frame, object)
    needs_operator = Signal(Frame, tuple)  # the last frame, each part left (a dict) and why
    resumed = Signal(int, int, tuple)  # job id, session, the earlier attempts settled
    drift_checked = Signal(Frame, object)  # a look, its calibration.drift.DriftReading
    finished = Signal(dict)  # the summary


def subscribe(events: JobEvents, listener: object) -> None:
    """Connect each of ``events``' signals to ``listener``'s method of the same name, where it
    has one (a listener object for the CLI, the benchmarks and the tests)."""
    for name in events:
        slot = getattr(listener, name, None)
        if callable(slot):
            getattr(events, name).connect(slot)


def settled_text(settled: Sequence[tuple[PickRecord, str]]) -> str:
    """``"2 done, 1 aborted"``: how many earlier attempts a resume settled, by status."""
    counts: dict[str, int] = {}
    for _rec, status in settled:
        counts[status] = counts.get(status, 0) + 1
    return ", ".join(f"{n} {s}" for s, n in counts.items())
