"""A job's tallies, held once: pick outcomes, counts, phase and arm times, and the summary built
from them at the end (what ``sorter-job --json`` prints and the records keep)."""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from dataclasses import replace
from typing import Any

from sorter_gui.cell.job_events import JobCounts, JobEvents, PickOutcome
from sorter_gui.cell.record_types import PickRecord
from sorter_gui.cell.tasks import PickTask
from sorter_gui.domain.states import PHASES, JobState, PickStatus
from sorter_gui.vision.detection import NUM_DIRECTIONS


class JobTally:
    def __init__(self, events: JobEvents) -> None:
        self.events = events
        self.counts = JobCounts()
        self.outcomes: list[PickOutcome] = []  # the final ones: failed, then done or missed
        self.phase_seconds: dict[JobState, float] = dict.fromkeys(PHASES, 0.0)
        self.arm_seconds = 0.0

    def _update(self, **changes: Any) -> None:
        self.counts = replace(self.counts, **changes)
        self.events.counts_changed.emit(self.counts)

    def found(self, n: int) -> None:
        self._update(found=n)

    def planned(self, n: int) -> None:
        """A round of ``n`` attempts planned (a retry re-plans what is left)."""
        self._update(planned=self.counts.made + n, left=n)

    def made(self, outcome: PickOutcome) -> None:
        """The arm finished an attempt (picked, or refused it)."""
        c = self.counts
        self._update(
            made=c.made + 1, left=max(0, c.left - 1), pick_seconds=c.pick_seconds + outcome.seconds
        )

    def final(self, outcome: PickOutcome) -> None:
        """An attempt's final outcome: failed, done or missed."""
        self.outcomes.append(outcome)
        c = self.counts
        done = outcome.status == PickStatus.DONE
        self._update(
            done=c.done + done,
            failed=c.failed + outcome.status.unsuccessful,
            retried=c.retried + (outcome.round > 0),
            rejected=c.rejected + (done and outcome.task.rejected),
        )

    def summary(
        self,
        part_names: Sequence[str],
        found: Sequence[PickTask],
        remaining: Sequence[PickTask],
        path: dict[str, float],
        rounds: int,
        wall_s: float,
    ) -> dict[str, Any]:
        """The counts by category and the times (the caller adds the state and the records')."""
        done = [o for o in self.outcomes if o.status == PickStatus.DONE]
        per_category: dict[str, Any] = {}
        for index, name in enumerate(part_names):
            of_cat = [t for t in found if t.category == index]
            per_category[name] = {
                "found": len(of_cat),
                "by_direction": {
                    str(d): sum(1 for t in of_cat if t.direction == d)
                    for d in range(NUM_DIRECTIONS)
                },
                "done": sum(1 for o in done if o.task.category == index),
                "left": sum(1 for t in remaining if t.category == index),
                "rejected": sum(1 for o in done if o.task.rejected and o.task.category == index),
            }
        c = self.counts
        return {
            "parts_found": len(found),
            "parts_left": len(remaining),
            "picks": {"done": c.done, "failed": c.failed, "retried": c.retried},
            "rejected": c.rejected,
            "per_category": per_category,
            "path_mm": {k: round(v, 1) for k, v in path.items()},
            "phase_seconds": {k.value: round(v, 3) for k, v in self.phase_seconds.items()},
            "arm_seconds": round(self.arm_seconds, 3),
            "wall_seconds": round(wall_s, 3),
            "retry_rounds": rounds,
        }


def settled_counts(settled: Sequence[tuple[PickRecord, str]]) -> dict[str, int]:
    return {str(s): n for s, n in Counter(status for _, status in settled).items()}


def status_counts(statuses: dict[tuple[int, int, int], str]) -> dict[str, int]:
    return {str(s): n for s, n in Counter(statuses.values()).items()}
