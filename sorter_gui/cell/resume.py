"""Resuming a job: what the record left open, settled against what the camera sees now.

An attempt whose outcome was not known when the job ended (``picking``, ``picked`` or
``interrupted``) is matched against the parts detected at the resume: a part of the same
category still within ``radius_mm`` of where the attempt was aimed means the attempt did not
move it (``aborted``, or ``missed`` when the arm had finished); none means the part is gone, in
its bin (``done``). Each detected part explains at most one attempt (nearest first), so two
attempts at neighbouring parts cannot both be explained by one of them. Every part detected is
picked, whatever the record says: the table, not the record, says what is left.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from sorter_gui.cell.record_types import PickRecord
from sorter_gui.cell.tasks import PickTask
from sorter_gui.domain.states import PENDING_STATUSES, PickStatus


def pending_attempts(picks: Sequence[PickRecord]) -> list[PickRecord]:
    return [p for p in picks if p.status in PENDING_STATUSES]


def settle_pending(
    pending: Sequence[PickRecord], tasks: Sequence[PickTask], radius_mm: float
) -> list[tuple[PickRecord, PickStatus]]:
    """Each pending attempt with its settled status: done, missed or aborted."""
    pairs = sorted(
        (d, i, j)
        for i, rec in enumerate(pending)
        for j, task in enumerate(tasks)
        if task.category_name == rec.category
        and (d := math.dist((rec.x_mm, rec.y_mm), task.pick[:2])) <= radius_mm
    )
    matched: dict[int, int] = {}
    used: set[int] = set()
    for _d, i, j in pairs:
        if i not in matched and j not in used:
            matched[i] = j
            used.add(j)
    still_there = {PickStatus.PICKED: PickStatus.MISSED}  # else aborted: it never reached it
    return [
        (rec, still_there.get(rec.status, PickStatus.ABORTED) if i in matched else PickStatus.DONE)
        for i, rec in enumerate(pending)
    ]
